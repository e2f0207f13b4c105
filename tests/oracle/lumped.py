r"""The oracle's lumped-mass chain: nodal accelerations and energies in plain numpy, written from
the physics (not from the kernels) for tts_petsc/explicit.

Element k joins nodes a, b with material length l; d = x_b - x_a, r = |d|, n = d / r.
Strain and tension (tension only):  Green eps = (r^2 - l^2) / (2 l^2), T = E A eps r / l;
engineering eps = r / l - 1, T = E A eps.  Force on a: +T n (toward b), on b: -T n (0 when eps <= 0).
Kelvin-Voigt (eta > 0): the strain rate's work-conjugate force, Green epsdot = d . ddot / l^2 with
force eta E A epsdot d / l on a (-on b); engineering epsdot = n . ddot / l, force
eta E A epsdot n.  Lumped mass: m_i = point mass + rho A l / 2 of each adjacent element.
Gravity at the node: uniform g (0, 0, -g); central -mu X / |X|^3, X = X0 + x.
"""
import numpy as np


def lumped_masses(n, cells, l0, mu_l, point_mass):
    m = np.array(point_mass, dtype=float)
    np.add.at(m, cells[:, 0], 0.5 * mu_l * l0)
    np.add.at(m, cells[:, 1], 0.5 * mu_l * l0)
    return m


def element_forces(x, u, cells, l0, EA, eta, law):
    """(nc, 3): the force on each element's node a (node b gets minus it), N."""
    d = x[cells[:, 1]] - x[cells[:, 0]]
    dv = u[cells[:, 1]] - u[cells[:, 0]]
    r = np.linalg.norm(d, axis=1)
    n = d / r[:, None]
    if law == "green":
        eps = (r ** 2 - l0 ** 2) / (2 * l0 ** 2)
        T = EA * eps * r / l0
        epsdot = np.sum(d * dv, axis=1) / l0 ** 2
        fd = (eta * EA * epsdot / l0)[:, None] * d
    else:
        eps = r / l0 - 1
        T = EA * eps
        epsdot = np.sum(n * dv, axis=1) / l0
        fd = (eta * EA * epsdot)[:, None] * n
    T = np.where(eps > 0, T, 0.0)
    return T[:, None] * n + fd


def gravity_acceleration(x, origin, model, g=9.81, mu=3.986004418e14):
    X = origin + x
    if model == "uniform":
        return np.tile([0.0, 0.0, -g], (len(x), 1))
    return -mu * X / np.linalg.norm(X, axis=1)[:, None] ** 3


def accelerations(x, u, cells, l0, mass, fixed, EA, eta, law, origin, gravity, **field):
    F = np.zeros_like(x)
    fe = element_forces(x, u, cells, l0, EA, eta, law)
    np.add.at(F, cells[:, 0], fe)
    np.add.at(F, cells[:, 1], -fe)
    a = F / mass[:, None] + gravity_acceleration(x, origin, gravity, **field)
    a[np.asarray(fixed, bool)] = 0.0
    return a
