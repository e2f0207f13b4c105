"""The oracle's element terms (tests/oracle/element.py) against finite differences and exact
identities: the oracle the compiled kernels are held to is itself checked here."""
import numpy as np
import pytest

from oracle import element as el
from oracle.gravity import CentralField, UniformField

MU_L, EA = 2.88e-3, 1.44e5


def random_elements(rng, ne=6, slack=False):
    """Elements ~5 km long near a 6.6e6 m orbit, stretched by ~1e-3 (or compressed if slack)."""
    Xa = np.array([6.6e6, 0.0, 0.0]) + rng.normal(scale=3e3, size=(ne, 3))
    pa = rng.uniform(0, 5e3, ne)
    l = rng.uniform(200.0, 5e3, ne)
    direction = rng.normal(size=(ne, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    stretch = 1.0 + (rng.uniform(-3e-3, -1e-4, ne) if slack else rng.uniform(1e-4, 3e-3, ne))
    Xb = Xa + (l * stretch)[:, None] * direction
    q = np.concatenate([Xa, Xb, pa[:, None], (pa + l)[:, None]], axis=1)
    v = np.concatenate([rng.normal(scale=7e3, size=(ne, 6)), rng.normal(scale=5.0, size=(ne, 2))], axis=1)
    a = rng.normal(scale=10.0, size=(ne, 8))
    return q, v, a


def fd_jacobian(f, x, rel=1e-7):
    """Central finite differences of a row-wise function, (ne, m, n)."""
    cols = []
    for j in range(x.shape[1]):
        h = rel * max(1.0, np.abs(x[:, j]).max())
        xp, xm = x.copy(), x.copy()
        xp[:, j] += h
        xm[:, j] -= h
        cols.append((f(xp) - f(xm)) / (2 * h))
    return np.stack(cols, axis=-1)


def assert_close_rel(A, B, tol=1e-6):
    scale = np.abs(B).max()
    assert np.abs(A - B).max() <= tol * scale, np.abs(A - B).max() / scale


@pytest.mark.parametrize("law", ["green", "engineering"])
@pytest.mark.parametrize("slack", [False, True])
def test_elastic_gradient_and_hessian_match_fd(slack, law):
    q, _, _ = random_elements(np.random.default_rng(1), slack=slack)
    # Shift to element-local coordinates for well-conditioned differences.
    q[:, 3:6] -= q[:, 0:3]
    q[:, 0:3] = 0.0
    grad, hess = el.elastic(EA, q, law=law)
    energy = lambda x: el.strain_energy(EA, x, law)[:, None]
    assert_close_rel(grad, fd_jacobian(energy, q, 1e-6)[:, 0, :]) if not slack else None
    if slack:
        assert np.all(grad == 0.0) and np.all(hess == 0.0)
    else:
        assert_close_rel(hess, fd_jacobian(lambda x: el.elastic(EA, x, law=law)[0], q, 1e-6))


def test_strain_laws_tension_and_energy():
    """Engineering eps = |d|/l - 1 with tension E A eps; Green eps = (|d|^2 - l^2) / (2 l^2) with
    tension E A eps |d| / l; each tension is dE_s/d|d| (E_s = E A l eps^2 / 2); the laws differ by
    E A eps_e^2 (3/2 + eps_e / 2) at the same stretch; slack elements carry nothing in either."""
    q, _, _ = random_elements(np.random.default_rng(9))
    d, l = q[:, 3:6] - q[:, 0:3], q[:, 7] - q[:, 6]
    stretch = np.linalg.norm(d, axis=1) / l
    eps_e = el.strain(q, "engineering")
    np.testing.assert_allclose(eps_e, stretch - 1.0, rtol=1e-9)
    np.testing.assert_allclose(el.strain(q), (stretch ** 2 - 1.0) / 2.0, rtol=1e-9)
    np.testing.assert_allclose(el.tension(EA, q, "engineering"), EA * eps_e, rtol=1e-15)
    np.testing.assert_allclose(el.tension(EA, q) - el.tension(EA, q, "engineering"),
                               EA * eps_e ** 2 * (1.5 + eps_e / 2), rtol=1e-6)
    for law in ("green", "engineering"):
        # dE_s/d|d| along the element: scale d by (1 +- h)
        h = 1e-6
        scaled = [q.copy(), q.copy()]
        for x, sign in zip(scaled, (1, -1)):
            x[:, 3:6] = x[:, 0:3] + (1 + sign * h) * d
        dE = (el.strain_energy(EA, scaled[0], law) - el.strain_energy(EA, scaled[1], law)) / (2 * h * l * stretch)
        np.testing.assert_allclose(dE, el.tension(EA, q, law), rtol=1e-6)
        slack, _, _ = random_elements(np.random.default_rng(9), slack=True)
        assert np.all(el.tension(EA, slack, law) == 0) and np.all(el.strain_energy(EA, slack, law) == 0)
        assert np.all(el.strain(slack, law) < 0)


@pytest.mark.parametrize("law", ["green", "engineering"])
@pytest.mark.parametrize("slack", [False, True])
def test_damping_is_the_gradient_of_its_rayleigh_function(slack, law):
    """damping_force = dD/dv with D = eta E A l epsdot^2 / 2, epsdot the time derivative of the
    law's strain along q + t v (complex step in t, differences in v), taut or slack."""
    q, v, _ = random_elements(np.random.default_rng(10), slack=slack)
    q[:, 3:6] -= q[:, 0:3]
    q[:, 0:3] = 0.0
    v = v * 1e-3                                     # m/s relative velocities, not orbital ones
    eta = 0.5
    l = q[:, 7] - q[:, 6]

    def rayleigh(vv):
        epsdot = el.strain(q + 1e-30j * vv, law).imag / 1e-30
        return (0.5 * eta * EA * l * epsdot ** 2)[:, None]

    f = el.damping_force(EA, eta, q, v, law)
    assert_close_rel(f, fd_jacobian(rayleigh, v, 1e-6)[:, 0, :], 1e-7)
    assert np.abs(f).max() > 0


def test_gravity_gradient_and_hessian_match_fd():
    q, _, _ = random_elements(np.random.default_rng(2))
    field = CentralField(3.986004418e14)
    V, grad, hess = el.gravity(MU_L, field, q, 4)
    assert_close_rel(grad, fd_jacobian(lambda x: el.gravity(MU_L, field, x, 4)[0][:, None], q, 1e-9)[:, 0, :], 1e-5)
    fd = fd_jacobian(lambda x: el.gravity(MU_L, field, x, 4)[1], q, 1e-8)
    # X-X and X-p blocks against differences; V_g/l does not depend on p, so the p-p block is 0
    # (differences of the 1e5 N p-components are noise at that level).
    assert_close_rel(hess[:, :6, :], fd[:, :6, :], 1e-5)
    assert np.all(hess[:, 6:, 6:] == 0.0)


def test_uniform_gravity_is_exact():
    q, _, _ = random_elements(np.random.default_rng(3))
    V, grad, _ = el.gravity(MU_L, UniformField(9.81), q, 1)
    l = q[:, 7] - q[:, 6]
    z_mid = 0.5 * (q[:, 2] + q[:, 5])
    np.testing.assert_allclose(V, MU_L * l * 9.81 * z_mid, rtol=1e-13)


def test_mass_matrix_is_hessian_of_kinetic_energy_and_rank_six():
    q, v, _ = random_elements(np.random.default_rng(4))
    M = el.mass_matrix(MU_L, q)
    np.testing.assert_allclose(np.einsum("ki,kij,kj->k", v, M, v) / 2, el.kinetic_energy(MU_L, q, v), rtol=1e-12)
    sv = np.linalg.svd(M, compute_uv=False)
    assert np.all(sv[:, 5] > 1e-8 * sv[:, 0]) and np.all(sv[:, 6:] < 1e-12 * sv[:, :1])
    # Inertia is linear in the accelerations with exactly this matrix.
    a1 = np.random.default_rng(5).normal(size=v.shape)
    zero = np.zeros_like(v)
    np.testing.assert_allclose(el.inertia(MU_L, q, v, a1) - el.inertia(MU_L, q, v, zero),
                               np.einsum("kij,kj->ki", M, a1), rtol=1e-9, atol=1e-9)


def test_inertia_is_lagrange_of_kinetic_energy():
    """d/dt dT/dv - dT/dq along a trajectory q(t) = q0 + v t + a t^2/2, by finite differences in t."""
    q0, v0, a0 = random_elements(np.random.default_rng(6))
    q0[:, 3:6] -= q0[:, 0:3]
    q0[:, 0:3] = 1.0
    f = el.inertia(MU_L, q0, v0, a0)

    def dT_dv(q, v):
        return el.complex_step_jacobian(lambda vv, qq: el.kinetic_energy(MU_L, qq, vv)[:, None], v, q)[:, 0, :]

    h = 1e-4
    traj = lambda t: (q0 + v0 * t + 0.5 * a0 * t * t, v0 + a0 * t)
    ddt = (dT_dv(*traj(h)) - dT_dv(*traj(-h))) / (2 * h)
    dT_dq = el.complex_step_jacobian(lambda qq, vv: el.kinetic_energy(MU_L, qq, vv)[:, None], q0, v0)[:, 0, :]
    assert_close_rel(f, ddt - dT_dq, 1e-5)


def test_complex_step_inertia_jacobian_matches_fd():
    q, v, a = random_elements(np.random.default_rng(7))
    x = np.concatenate([q, v], axis=1)
    f = lambda y, aa: el.inertia(MU_L, y[:, :8], y[:, 8:], aa)
    assert_close_rel(el.complex_step_jacobian(f, x, a), fd_jacobian(lambda y: f(y, a), x, 1e-7), 1e-5)


@pytest.mark.parametrize("law", ["green", "engineering"])
def test_divide_by_linear_interpolation_keeps_strain_and_kinetic_energy(law):
    """A straight element split at p* with the material-point state (incl. the convective velocity
    term) keeps strain and kinetic energy (NOTES: divide is exact), and the tension, in either
    strain law (both are functions of the stretch, which the split keeps)."""
    q, v, _ = random_elements(np.random.default_rng(8), ne=1)
    s = 0.37
    Xa, Xb, pa, pb = q[0, 0:3], q[0, 3:6], q[0, 6], q[0, 7]
    Va, Vb, wa, wb = v[0, 0:3], v[0, 3:6], v[0, 6], v[0, 7]
    e = (Xb - Xa) / (pb - pa)
    Xs, ps = (1 - s) * Xa + s * Xb, (1 - s) * pa + s * pb
    Us = (1 - s) * (Va - wa * e) + s * (Vb - wb * e)     # material velocity at p*
    q2 = np.array([np.r_[Xa, Xs, pa, ps], np.r_[Xs, Xb, ps, pb]])
    v2 = np.array([np.r_[Va, Us, wa, 0.0], np.r_[Us, Vb, 0.0, wb]])
    np.testing.assert_allclose(el.strain_energy(EA, q2, law).sum(), el.strain_energy(EA, q, law).sum(), rtol=1e-9)
    np.testing.assert_allclose(el.tension(EA, q2, law), el.tension(EA, q, law)[0], rtol=1e-9)
    np.testing.assert_allclose(el.kinetic_energy(MU_L, q2, v2).sum(), el.kinetic_energy(MU_L, q, v).sum(), rtol=1e-12)
