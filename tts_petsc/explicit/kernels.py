r"""The compiled side of the lumped-mass model: the nodal forces of all elements in one pass, the
lumped masses, the energies, and the sub-cycling loop that takes many explicit steps in one call.

The lumped model (``tether.mass = "lumped"``) is a Lagrangian chain: away from climbers every
element keeps its material length l0 (the mass flow through a climber's moving node and its
step: :mod:`.ale`), node i carries m_i = sum over its elements of
rho A l0 / 2 plus its point mass, and obeys, in the rotating frame of the implicit model
(:mod:`tts_petsc.physics.frame`; positions x relative to its origin X0, X = X0 + x, velocities u
relative to the frame, c = omega x X0)

    m_i (du_i/dt + 2 omega x u_i + omega x (omega x X_i)) = F_i - m_i grad phi(X_i),

F_i the elastic and Kelvin-Voigt forces of the scene's strain law, from the very functions of the
consistent model (:func:`tts_petsc.physics.kernels.element._elastic`, ``_damping_green``, ``_damping_engineering``, at p = (0, l0)
and w = 0), and the gravity of each node's mass at the node (:func:`~tts_petsc.physics.kernels.
gravity.gravity_at`).  Fixed nodes (a prescribed body at rest in the frame) do not move.

The step (:func:`advance`) is kick-drift-kick: half a kick with the stored forces, the exact
inertial free flight of the drift seen in the rotating frame (the split H = |p|^2 / 2m - omega .
(x x p) + V of the rotating-frame Hamiltonian; both flows exact, so the map is symplectic and the
Jacobi integral :func:`energies` is kept to a bounded error), the forces at the new positions,
the second half kick.  With R the rotation by -omega h about z and w = u + omega x x the drift is

    x <- R (x + h w) + A,   w <- R w + B,   A = (R - I) X0 + h R c,   B = (R - I) c,

(A, B small, built once per step length by :func:`drift_constants`); omega = 0 gives the
velocity-Verlet drift x <- x + h u.  Damping is evaluated at the half-step velocity (the stored
force of the next first half kick is the same one).

Arrays: ``x, u, acc`` (n, 3) float64 (acc the stored (F_i - m_i grad phi) / m_i, m/s^2);
``cells`` (nc, 2) int64; ``l0`` (nc,) m; ``mass`` (n,) kg; ``fixed`` (n,) int8 (1: does not
move); ``params`` from :func:`tts_petsc.physics.kernels.element.element_params` (its quadrature
is not used: the gravity is nodal).
"""
from __future__ import annotations

import numpy as np

from ..physics.kernels.element import (EA, ETA, GREEN, GRAVITY, MU_L, OMEGA, ORIGIN, STRAIN, _damping_engineering,
                                       _damping_green, _elastic,
                                       green_strain)
from ..physics.kernels.gravity import gravity_at
from ..physics.kernels.jit import jit


@jit
def lumped_masses(n, cells, l0, mu_l, point_mass, out):
    """out[i] = point_mass[i] + sum of rho A l0 / 2 over the elements of node i, kg."""
    for i in range(n):
        out[i] = point_mass[i]
    for k in range(cells.shape[0]):
        half = 0.5 * mu_l * l0[k]
        out[cells[k, 0]] += half
        out[cells[k, 1]] += half


@jit
def force_pass(x, u, cells, l0, mass, fixed, params, acc):
    """acc[i] = (F_i - m_i grad phi(X_i)) / m_i of every free node (0 on a fixed one), m/s^2, in one
    pass over the elements and one over the nodes; returns max(eps, 0) over the elements (the
    strain law's own strain, for the Green stable step)."""
    n, nc = x.shape[0], cells.shape[0]
    if u.shape[0] != n or acc.shape[0] != n or mass.shape[0] != n or fixed.shape[0] != n or l0.shape[0] != nc:
        raise ValueError("lumped force pass: arrays of mismatched lengths")
    EA_, eta, law = params[EA], params[ETA], params[STRAIN]
    f = np.zeros((1, 8))
    dummy = np.zeros((1, 8, 8))
    H4 = np.empty((4, 4))
    for i in range(n):
        acc[i, 0] = acc[i, 1] = acc[i, 2] = 0.0
    eps_max = 0.0
    for k in range(nc):
        a, b = cells[k, 0], cells[k, 1]
        qk = (x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2], 0.0, l0[k])
        for j in range(8):
            f[0, j] = 0.0
        _elastic(EA_, law, qk, f, 0, False, dummy, H4)
        if eta > 0.0:
            vk = (u[a, 0], u[a, 1], u[a, 2], u[b, 0], u[b, 1], u[b, 2], 0.0, 0.0)
            if law == GREEN:
                _damping_green(EA_, eta, qk, vk, f, 0, False, dummy, dummy, H4)
            else:
                _damping_engineering(EA_, eta, qk, vk, f, 0, False, dummy, dummy, H4)
        for j in range(3):                       # f is the gradient: the force is -f
            acc[a, j] -= f[0, j]
            acc[b, j] -= f[0, 3 + j]
        if law == GREEN:
            d0, d1, d2 = qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2]
            eps_max = max(eps_max, green_strain(d0 * d0 + d1 * d1 + d2 * d2, l0[k]))
    o0, o1, o2 = params[ORIGIN], params[ORIGIN + 1], params[ORIGIN + 2]
    for i in range(n):
        if fixed[i]:
            acc[i, 0] = acc[i, 1] = acc[i, 2] = 0.0
            continue
        _, g0, g1, g2, _, _ = gravity_at(params, GRAVITY, o0 + x[i, 0], o1 + x[i, 1], o2 + x[i, 2], False)
        im = 1.0 / mass[i]
        acc[i, 0] = acc[i, 0] * im - g0
        acc[i, 1] = acc[i, 1] * im - g1
        acc[i, 2] = acc[i, 2] * im - g2
    return eps_max


@jit
def green_eps_range(x, cells, l0, e_lo, e_hi):
    """The largest max(eps, 0) of the Green law over the elements [e_lo, e_hi) (a rank's own)."""
    eps_max = 0.0
    for k in range(e_lo, e_hi):
        a, b = cells[k, 0], cells[k, 1]
        d0, d1, d2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        eps_max = max(eps_max, green_strain(d0 * d0 + d1 * d1 + d2 * d2, l0[k]))
    return eps_max


@jit
def _drift(x, u, fixed, h, wz, rot, A, B):
    """The drift of every free node over h: exact free flight in inertial space, seen in the frame
    rotating at wz about z (module docstring); rot = (cos, sin) of -wz h."""
    cs, sn = rot[0], rot[1]
    for i in range(x.shape[0]):
        if fixed[i]:
            continue
        w0 = u[i, 0] - wz * x[i, 1]               # w = u + omega x x
        w1 = u[i, 1] + wz * x[i, 0]
        y0, y1 = x[i, 0] + h * w0, x[i, 1] + h * w1
        x0n = cs * y0 - sn * y1 + A[0]
        x1n = sn * y0 + cs * y1 + A[1]
        x[i, 0], x[i, 1] = x0n, x1n
        x[i, 2] += h * u[i, 2] + A[2]
        w0n = cs * w0 - sn * w1 + B[0]
        w1n = sn * w0 + cs * w1 + B[1]
        u[i, 0] = w0n + wz * x1n                  # u = w - omega x x
        u[i, 1] = w1n - wz * x0n
        u[i, 2] += B[2]


@jit
def _kick(u, acc, fixed, hh):
    for i in range(u.shape[0]):
        if not fixed[i]:
            u[i, 0] += hh * acc[i, 0]
            u[i, 1] += hh * acc[i, 1]
            u[i, 2] += hh * acc[i, 2]


@jit
def advance(x, u, acc, steps, h, cells, l0, mass, fixed, params, rot, A, B):
    """``steps`` kick-drift-kick steps of length h (s) in place on x, u, acc (acc must hold the
    stored accelerations of the current x, u: :func:`force_pass`); rot, A, B from
    :func:`drift_constants`.  Returns the largest max(eps, 0) met (the stable step's input)."""
    wz = params[OMEGA + 2]
    if params[OMEGA] != 0.0 or params[OMEGA + 1] != 0.0:
        raise ValueError("lumped steps: the frame must rotate about z")
    eps_max = 0.0
    for _ in range(steps):
        _kick(u, acc, fixed, 0.5 * h)
        _drift(x, u, fixed, h, wz, rot, A, B)
        eps_max = max(eps_max, force_pass(x, u, cells, l0, mass, fixed, params, acc))
        _kick(u, acc, fixed, 0.5 * h)
    return eps_max


@jit
def energies(x, u, cells, l0, mass, fixed, params):
    """(kinetic relative to the frame, strain, gravity sum m_i phi(X_i), centrifugal
    -sum m_i (c . (omega x x_i) + |omega x x_i|^2 / 2)), J; their sum is the Jacobi integral the
    steps keep (constant |c|^2 terms left out).  Fixed nodes count in none of them."""
    EA_, law = params[EA], params[STRAIN]
    wz = params[OMEGA + 2]
    o0, o1, o2 = params[ORIGIN], params[ORIGIN + 1], params[ORIGIN + 2]
    c0, c1 = -wz * o1, wz * o0
    kin = strain = grav = cent = 0.0
    for k in range(cells.shape[0]):
        a, b = cells[k, 0], cells[k, 1]
        d0, d1, d2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        l = l0[k]
        eps = green_strain(dd, l) if law == GREEN else (dd - l * l) / (l * (np.sqrt(dd) + l))
        if eps > 0.0:
            strain += 0.5 * EA_ * l * eps * eps
    for i in range(x.shape[0]):
        if fixed[i]:
            continue
        m = mass[i]
        kin += 0.5 * m * (u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1] + u[i, 2] * u[i, 2])
        phi = gravity_at(params, GRAVITY, o0 + x[i, 0], o1 + x[i, 1], o2 + x[i, 2], False)[0]
        grav += m * phi
        wx0, wx1 = -wz * x[i, 1], wz * x[i, 0]
        cent -= m * (c0 * wx0 + c1 * wx1 + 0.5 * (wx0 * wx0 + wx1 * wx1))
    return kin, strain, grav, cent


def drift_constants(params, h):
    """(rot, A, B) of the drift over h (module docstring): rot = (cos, sin) of -omega h, A and B
    the frame origin's own free flight seen in the frame, computed without cancellation."""
    wz = float(params[OMEGA + 2])
    X0 = np.array(params[ORIGIN:ORIGIN + 3], dtype=float)
    theta = -wz * h
    cs, sn = np.cos(theta), np.sin(theta)
    cm1 = -2.0 * np.sin(0.5 * theta) ** 2                 # cos - 1
    c = np.array([-wz * X0[1], wz * X0[0], 0.0])

    def rot_minus_identity(v):
        return np.array([cm1 * v[0] - sn * v[1], sn * v[0] + cm1 * v[1], 0.0])

    hc = h * c
    A = rot_minus_identity(X0) + np.array([cs * hc[0] - sn * hc[1], sn * hc[0] + cs * hc[1], 0.0])
    B = rot_minus_identity(c)
    return np.array([cs, sn]), A, B
