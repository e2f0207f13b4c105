"""Unit tests of the independent two-piece massive-tether dumbbell (tests/reference/dumbbell.py).

Each test states what it would catch. The model is the check the finite-element solver is compared
against on the paper's Case 1, so it is itself checked here against exact identities: equilibrium,
the classical libration period, step convergence, the Jacobi integral, and Lagrange's equations by
finite differences of a Lagrangian written directly from the material positions.
"""

import numpy as np
import pytest

from reference.dumbbell import DumbbellModel, libration_angles, simulate_dumbbell  # noqa: E402 (tests/reference)

MU, R0 = 3.986004418e14, 6.6e6
OMEGA = np.sqrt(MU / R0 ** 3)
T_CLASSICAL = 2 * np.pi / (np.sqrt(3) * OMEGA)      # rigid dumbbell, linearised gravity gradient


def zero_crossings(t, x):
    i = np.nonzero(np.sign(x[1:]) != np.sign(x[:-1]))[0]
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


def measured_period(L, amp_deg, t_end, dt=4.0):
    t = np.arange(0.0, t_end, dt)
    r = simulate_dumbbell(t, L=L, l1_0=L / 2, speed_signed=0.0, dt=dt,
                          tilt=(np.radians(amp_deg), np.radians(amp_deg), 0.0, 0.0))
    periods = []
    for k in range(2):
        tc = zero_crossings(t, r["alpha"][:, k])
        periods.append((tc[-1] - tc[0]) / ((tc.size - 1) / 2))   # mean over full half-cycles
    return np.array(periods), r["model"]


def exact_gravity_frequency(model):
    """Small-amplitude in-plane frequency of the straight rigid tether in EXACT central gravity.

    Expanding -mu/|R0 + r| in Legendre polynomials, the P_n term of a straight line at angle alpha
    from the local vertical contributes -omega^2 I_n P_n(cos alpha) / r0^(n-2) (I_n = int rho^n dm)
    to the effective potential, i.e. a stiffness omega^2 I_n n(n+1)/2 / r0^(n-2); with the inertia
    I_2: Omega_lib^2 = omega^2 sum_n n(n+1)/2 I_n / (I_2 r0^(n-2)) = 3 omega^2 (1 + 2 I3/(r0 I2) + ...).
    """
    a1, a2, _, _, m = model.mass_points(0.0)
    rho = a1 + a2                     # distance from the main satellite along the straight line
    I = [m @ rho ** n for n in range(2, 14)]
    return OMEGA * np.sqrt(sum(n * (n + 1) / 2 * I[n - 2] / (I[0] * model.r0 ** (n - 2))
                               for n in range(2, 14)))


def test_eq25_angles_invert_the_unit_vector():
    """libration_angles is the paper's Eq. 25 and inverts e = (sin a cos b, -sin b, cos a cos b)."""
    rng = np.random.default_rng(1)
    a, b = rng.uniform(-1.2, 1.2, 50), rng.uniform(-1.2, 1.2, 50)
    e = np.stack([np.sin(a) * np.cos(b), -np.sin(b), np.cos(a) * np.cos(b)], axis=1) * 7.5e4
    a_out, b_out = libration_angles(e)
    np.testing.assert_allclose(a_out, a, atol=1e-14)
    np.testing.assert_allclose(b_out, b, atol=1e-14)
    # direct check of Eq. 25 on one vector
    R = np.array([3.0, -2.0, 40.0])
    al = np.arctan(R[0] / R[2])
    assert libration_angles(R)[1] == pytest.approx(np.arctan(-R[1] / (R[2] * np.cos(al) + R[0] * np.sin(al))))


@pytest.mark.parametrize("l1_0", [1e4, 5e4, 9e4])
def test_local_vertical_is_an_equilibrium_at_rest(l1_0):
    """(1) Speed 0, alpha = beta = 0, zero rates: nothing moves (|angles| < 1e-12 over 1000 s).

    Fails if the centrifugal and gravity terms do not balance along the local vertical or if
    any spurious along-track/cross-track force exists. The same start with the climber moving is
    NOT an equilibrium (Coriolis): checked too, so the test discriminates.
    """
    t = np.linspace(0.0, 1000.0, 11)
    r = simulate_dumbbell(t, l1_0=l1_0, speed_signed=0.0, dt=5.0)
    assert np.abs(r["alpha"]).max() < 1e-12
    assert np.abs(r["beta"]).max() < 1e-12
    assert np.abs(r["state"][:, 4:]).max() < 1e-15
    moving = simulate_dumbbell([1000.0], l1_0=l1_0, speed_signed=np.sign(5e4 - l1_0 + 1) * 14.99, dt=5.0)
    assert np.abs(moving["alpha"]).max() > 1e-3


@pytest.mark.slow
def test_libration_period_classical_short_tether():
    """(2) Speed 0, both pieces tilted 2 deg, climber at mid-length: in-plane period within 1 % of
    the classical rigid-dumbbell value 2 pi / (sqrt(3) omega).

    Why 1 % fits: for a straight tether in the (quadratic) gravity-gradient field the period does
    not depend on the mass distribution at all (the inertia I_2 cancels), so the 288 kg of tether
    changes nothing at that order; the finite amplitude adds (alpha_0^2/4) = 3e-4; exact gravity
    adds the relative O(I3/(r0 I2)) ~ 0.1 % for the L = 10 km tether used here; the coupling of the
    aligned start to the two-piece kink mode (4.2 omega) modulates single crossings by < 0.1 %. The
    measured deviation is about 0.1 %. The paper's L = 100 km is NOT used here: exact gravity shortens
    its period by 1.3 % (next test), which a linearised-gravity model would miss.
    """
    P, _ = measured_period(1e4, 2.0, 2.3 * T_CLASSICAL)
    assert np.all(np.abs(P / T_CLASSICAL - 1) < 0.01), P / T_CLASSICAL - 1


@pytest.mark.slow
def test_libration_period_exact_gravity_case1_tether():
    """(2b) L = 100 km: the period agrees within 0.1 % with the exact-gravity small-amplitude value
    (Legendre series, plus the alpha_0^2/4 amplitude correction) and is 1.3 % shorter than the
    classical one -- the exact-gravity effect NOTES.md warns about. Fails with linearised gravity."""
    P, model = measured_period(1e5, 2.0, 2.3 * T_CLASSICAL)
    T_exact = 2 * np.pi / exact_gravity_frequency(model) * (1 + np.radians(2.0) ** 2 / 4)
    assert np.all(np.abs(P / T_exact - 1) < 1e-3), P / T_exact - 1
    assert np.all(P / T_CLASSICAL - 1 < -0.01)


def test_linearised_frequency_matches_exact_gravity_series():
    """The lowest in-plane eigenfrequency of the model linearised at the vertical equals the Legendre
    series value to 2e-5 relative (and not above it): the series is the Rayleigh quotient of the
    straight-line shape, while with exact gravity the true lowest mode is very slightly kinked
    (coupling O(L/r0) to the kink mode), which lowers it at second order (~4e-6 observed). The
    out-of-plane rigid mode is near 2 omega."""
    model = DumbbellModel(l1_0=5e4, speed_signed=0.0)
    y0, h = np.zeros(8), 1e-7
    Jac = np.empty((8, 8))
    for j in range(8):
        e = np.zeros(8)
        e[j] = h
        Jac[:, j] = (model.rhs(0.0, y0 + e) - model.rhs(0.0, y0 - e)) / (2 * h)
    freqs = np.sort(np.abs(np.linalg.eigvals(Jac).imag))[::2] / OMEGA
    series = exact_gravity_frequency(model) / OMEGA
    assert freqs[0] == pytest.approx(series, rel=2e-5)
    assert freqs[0] < series * (1 + 1e-7)
    assert abs(freqs[0] / np.sqrt(3) - 1) > 0.01       # linearised gravity would give sqrt(3)
    assert freqs[1] == pytest.approx(2.0, rel=0.02)


@pytest.mark.slow
def test_rk4_step_halving_case1_up():
    """(3) Case 1 up over 5336 s: halving the RK4 step (1 s -> 0.5 s) changes alpha < 1e-8 rad."""
    t = np.array([1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 5336.0])
    kw = dict(l1_0=0.9e5, speed_signed=-14.99)
    a1 = simulate_dumbbell(t, dt=1.0, **kw)["alpha"]
    a05 = simulate_dumbbell(t, dt=0.5, **kw)["alpha"]
    assert np.abs(a1).max() > 0.01            # the libration is there to be resolved
    assert np.abs(a1 - a05).max() < 1e-8


@pytest.mark.slow
def test_jacobi_integral_conserved_at_rest():
    """(4) Speed 0, tilted 3-D start: the Jacobi integral (energy in the rotating frame) is conserved
    to 1e-10 relative (of |h|, h measured without the additive constants -mu m/r0 and |V0|^2 m/2).

    Fails if the gravity/centrifugal forces are not the gradient of the potential used, or the mass
    matrix is inconsistent with the kinetic energy. The kinetic energy exchanged is ~2.5e-3 |h|, so
    1e-10 is a real check; the out-of-plane terms are exercised (beta up to 1.5 deg).
    """
    t = np.linspace(0.0, 2000.0, 41)
    r = simulate_dumbbell(t, l1_0=4e4, speed_signed=0.0, dt=2.0, tilt=np.radians([3.0, -2.0, 1.5, -1.0]))
    h = r["jacobi"]
    assert np.abs(r["beta"]).max() > 0.01
    assert np.abs(h - h[0]).max() < 1e-10 * abs(h[0])
    # the energy actually sloshes between kinetic and potential
    m = r["model"]
    ke = [0.5 * y[4:] @ m.accel(0.0, y[:4], y[4:], return_mass=True)[1] @ y[4:] for y in r["state"]]
    assert max(ke) > 1e-3 * abs(h[0])


def _lagrange_residual(model, t, q, qd):
    """d/dt dL/dqdot - dL/dq by finite differences of model.lagrangian along q(tau) = q + qd tau +
    qdd tau^2/2 with qdd from the equations of motion (exact at tau = 0)."""
    qdd, M = model.accel(t, q, qd, return_mass=True)
    Lf = model.lagrangian

    def p(tau):
        qq, vv = q + qd * tau + 0.5 * qdd * tau ** 2, qd + qdd * tau
        out = np.empty(4)
        for j in range(4):
            e = np.zeros(4)
            e[j] = 1e-2               # T is quadratic in qdot: central difference exact
            out[j] = (Lf(t + tau, qq, vv + e) - Lf(t + tau, qq, vv - e)) / 2e-2
        return out

    h = 1.0
    dpdt = (8 * (p(h) - p(-h)) - (p(2 * h) - p(-2 * h))) / (12 * h)
    dLdq = np.empty(4)
    for j in range(4):
        e = np.zeros(4)
        e[j] = 1e-3
        dLdq[j] = (8 * (Lf(t, q + e, qd) - Lf(t, q - e, qd)) - (Lf(t, q + 2 * e, qd) - Lf(t, q - 2 * e, qd))) / 12e-3
    return dpdt - dLdq, np.abs(M @ qdd).max()


@pytest.mark.parametrize("speed", [-14.99, 14.99, 300.0])
def test_lagrange_equations_by_finite_differences(speed):
    """The equations of motion satisfy Lagrange's equations of T - V written directly from the
    material positions (rod 1: s e1; rod 2: l1 e1 + (s - l1) e2 at fixed s), including the mass-flow
    term at the climber: residual < 1e-7 of the inertial terms. Dropping the flow term makes the
    residual ~1e-3 (at the Case 1 speed) -- checked, so the test sees it."""
    q = np.array([0.15, 0.05, -0.25, 0.08])
    qd = np.array([2e-4, -1e-4, -3e-4, 1.5e-4])
    res, scale = _lagrange_residual(DumbbellModel(l1_0=4e4, speed_signed=speed), 100.0, q, qd)
    assert np.abs(res).max() < 1e-7 * scale, np.abs(res).max() / scale
    res, scale = _lagrange_residual(DumbbellModel(l1_0=4e4, speed_signed=speed, flow_term=False), 100.0, q, qd)
    assert np.abs(res).max() > 1e-4 * scale


def test_gauss_quadrature_of_gravity_converged():
    """8 Gauss points per rod integrate the exact gravity to ~round-off (vs 16 points)."""
    y = np.array([0.1, 0.05, -0.2, 0.03, 1e-4, -2e-4, 3e-4, 1e-4])
    a8 = DumbbellModel(l1_0=3e4, speed_signed=-14.99, n_gauss=8).rhs(50.0, y)
    a16 = DumbbellModel(l1_0=3e4, speed_signed=-14.99, n_gauss=16).rhs(50.0, y)
    assert np.abs(a8 - a16).max() < 1e-12 * np.abs(a8[4:]).max()
