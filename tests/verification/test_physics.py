"""Physics that can fail: conservation at the integrator's order, the drive-work energy balance,
analytic static tension, the Eq. 26 profile, and the CM shift of Case 2."""
import numpy as np
import pytest
from petsc4py import PETSc

from tts_petsc.driver import Simulation
from tts_petsc.physics.profiles import climber_path
from tts_petsc.scene import Climber
from scenes import make_scene

MU = 3.986004418e14
OMEGA = np.sqrt(MU / 6.6e6 ** 3)
ORBIT = 2 * np.pi / OMEGA


def run(scene, ts_type="beuler"):
    opts = PETSc.Options()
    opts["ts_type"] = ts_type
    try:
        return Simulation(scene).run(None, progress=False, keep_rows=True)
    finally:
        del opts["ts_type"]


def observed_order(dts, errors):
    return np.polyfit(np.log(dts), np.log(np.abs(errors)), 1)[0]


@pytest.mark.parametrize("ts_type, order, divisions", [("beuler", 1, (400, 800, 1600)), ("bdf", 2, (100, 200, 400))])
def test_energy_and_angular_momentum_converge_at_integrator_order(ts_type, order, divisions):
    """Climbers at rest (none), no damping, a librating tether (5 deg pitch) over one orbit: the
    drift of total energy and of the angular momentum about the Earth's centre shrinks at the
    integrator's order (backward Euler dissipates: the drift is negative and first order)."""
    dE, dH = [], []
    dts = [ORBIT / n for n in divisions]
    for dt in dts:
        r = run(make_scene(climbers=[], tether={"elements": 4}, initial={"pitch_deg": 5.0},
                           time={"end": ORBIT, "dt": dt, "output": ORBIT}), ts_type)
        E = [f["energy/total"] for f in r.rows]
        H = [f["angular_momentum"][2] for f in r.rows]
        dE.append(E[-1] - E[0])
        dH.append((H[-1] - H[0]) / H[0])
    # The observed order within 0.35 of the formal one (steps of T/100 to T/1600 are not all
    # in the asymptotic range; a wrong Jacobian or a lost term shows as order ~0 or a blow-up).
    assert abs(observed_order(dts, dE) - order) < 0.35, dE
    assert abs(observed_order(dts, dH) - order) < 0.35, dH
    if ts_type == "beuler":
        assert all(e < 0 for e in dE)
    # Finest step: the relative drift is small against the libration energy (~1e6 J at 5 deg).
    assert abs(dE[-1]) < 2e4 and abs(dH[-1]) < 1e-7


def test_energy_change_equals_drive_work():
    """A climber moving at 1 m/s (Case 2 data): E(t) - E(0) = int sum_j lambda_j dp_j/dt dt.  With
    BDF2 the mismatch is ~1e-6 of the work and shrinks with dt at an observed order ~1.5: the
    first step is a backward Euler step with an inconsistent lambda(0) (first order), the rest is
    second order."""
    mismatch, work = [], []
    dts = [4.0, 2.0, 1.0]
    for dt in dts:
        r = run(make_scene(time={"end": 800.0, "dt": dt, "output": 800.0}), "bdf")
        f0, f1 = r.rows[0], r.rows[-1]
        work.append(f1["energy/drive_work"])
        mismatch.append(f1["energy/total"] - f0["energy/total"] - f1["energy/drive_work"])
    assert min(work) > 1000.0             # ~1.4 kJ of drive work: the balance is not trivial
    assert abs(mismatch[-1]) < 1e-5 * work[-1]
    assert abs(mismatch[0]) > abs(mismatch[1]) > abs(mismatch[2])
    assert observed_order(dts, mismatch) > 1.2, mismatch


def test_static_tension_under_uniform_gravity_is_exact():
    """A tether hanging from a fixed main satellite under uniform g: the element tension equals
    g (m_sub + rho A (L - p_mid)), the continuum value at the element's midpoint (exact for linear
    elements with consistent gravity)."""
    scene = make_scene(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True},
                       climbers=[], tether={"elements": 8, "length": 1000.0})
    rows = run(scene.__class__(**{**scene.__dict__, "time": scene.time.__class__(end=1.0, dt=1.0)})).rows[0]
    p = rows["tether/material_coordinate"]
    mid = 0.5 * (p[1:] + p[:-1])
    expected = 9.81 * (1000.0 + 2.88e-3 * (1000.0 - mid))
    np.testing.assert_allclose(rows["tether/element_tension"], expected, rtol=1e-9)


def test_static_tension_in_orbit_matches_gravity_gradient():
    """Radial tether at equilibrium in the frame rotating with the orbit (Case 2 data, no climber):
    the tension at s is the gravity-gradient load 3 omega^2 z of the masses beyond s (z measured
    from the CM), to the linearisation error of that formula (~z/R ~ 1e-3).  And the equilibrium
    stays put when simulated: no libration, no change of tension."""
    scene = make_scene(climbers=[], tether={"elements": 10}, time={"end": 200.0, "dt": 2.0, "output": 100.0})
    r = run(scene, "bdf")
    f0 = r.rows[0]
    p = f0["tether/material_coordinate"]
    z = -f0["tether/position_orbital"][:, 2]            # up from the CM, m
    mid = 0.5 * (p[1:] + p[:-1])
    mu_l = 2.88e-3

    def load_below(s):
        """3 omega^2 z load of everything with material coordinate > s (toward the sub satellite)."""
        ss = np.linspace(s, 10000.0, 2001)
        zz = np.interp(ss, p, z)
        return -(3 * OMEGA ** 2 * (1000.0 * z[-1] + mu_l * np.trapz(zz, ss)))

    expected = np.array([load_below(s) for s in mid])
    assert expected.min() > 15.0                       # ~20 N: a real load
    np.testing.assert_allclose(f0["tether/element_tension"], expected, rtol=3e-3)
    # At rest in the rotating frame: angles stay ~0 and tensions constant.  The positions are
    # integrated in a translating frame, where the equilibrium is a rotation at omega, so BDF2's
    # phase error (omega dt)^2 omega t ~ 1e-6 rad at t = 200 s bounds the drift.
    for f in r.rows[1:]:
        assert np.abs(f["libration/alpha"]).max() < 5e-6
        np.testing.assert_allclose(f["tether/element_tension"], f0["tether/element_tension"], rtol=1e-6)


def test_start_stop_profile_eq26():
    """Eq. 26 with alpha = tau, beta = 2/tau: continuous position and speed at t_a, t_b, total
    distance L_eq, zero speed at both ends, and acceleration = d(speed)/dt."""
    c = Climber(mass=1.0, start=100.0, direction="down", speed=4.0, distance=9867.0, profile="start-stop",
                tau=0.2, delay=50.0)
    ta, tb, tc = 0.2 * 9867 / 4, 9867 / 4, 1.2 * 9867 / 4
    eps = 1e-7
    for tk in (ta, tb):
        before, after = climber_path(c, 50 + tk - eps), climber_path(c, 50 + tk + eps)
        assert abs(before[0] - after[0]) < 1e-5 and abs(before[1] - after[1]) < 1e-5
    assert climber_path(c, 50.0)[1] == 0.0 and abs(climber_path(c, 50 + tc)[1]) < 1e-12
    np.testing.assert_allclose(climber_path(c, 50 + tc)[0] - 100.0, 9867.0, rtol=1e-14)
    np.testing.assert_allclose(climber_path(c, 50 + 0.5 * ta)[1], 2.0, rtol=1e-12)   # V/2 (1 - cos(pi/2))
    np.testing.assert_allclose(climber_path(c, 50 + 0.5 * (ta + tb))[1], 4.0)
    for t in np.linspace(0.0, 50 + tc + 100, 400):
        h = 1e-4
        np.testing.assert_allclose(climber_path(c, t)[2], (climber_path(c, t + h)[1] - climber_path(c, t - h)[1]) / (2 * h),
                                   atol=1e-6)
    up = Climber(mass=1.0, start=9900.0, direction="up", speed=4.0, distance=9867.0, profile="start-stop", tau=0.2)
    np.testing.assert_allclose(climber_path(up, tc)[0], 9900.0 - 9867.0)


@pytest.mark.slow
def test_case2_cm_shift_matches_mass_balance():
    """Case 2 (100 kg climber moved 9,800 m up a 10 km tether between 1,000 kg satellites, 28.8 kg
    tether): the satellites shift in the orbital frame by m_c 9800 / M = 460.4 m (the paper's
    "460 m"), to the libration and stretch effects (< 0.5 %)."""
    from tts_petsc.scene import load_scene
    scene = load_scene("runs/paper/case2_up.toml", ["time.dt=4", "time.output=9800"])
    r = run(scene, "bdf")
    shift = r.rows[-1]["satellites/position_orbital"][:, 2] - r.rows[0]["satellites/position_orbital"][:, 2]
    expected = 100.0 * 9800.0 / (2100.0 + 28.8)
    np.testing.assert_allclose(shift, [expected, expected], rtol=5e-3)
