"""Scenes at the edges of the range, asserting sensible behaviour (not just "no exception")."""
import numpy as np
import pytest

from tts_petsc import scene_from_dict, simulate

from scenes import SWING


@pytest.mark.slow
@pytest.mark.parametrize("integrator", [{}, {"ts_type": "bdf", "ts_bdf_order": 2}], ids=["beuler", "bdf2"])
def test_slack_tether_released_horizontal_swings_and_snaps_to_60_s(integrator):
    """A 1 km tether released horizontal and unstretched under uniform gravity falls slack, snaps
    taut and swings: Newton fails at some snaps with the default options, and the rejected
    sub-steps are retried shorter instead of ending the run.  The run must reach 60 s with the
    energy never above its start (the integrators are dissipative, the system conservative) and
    the sub satellite no further from the main one than the stretched tether allows."""
    result = simulate(scene_from_dict(dict(SWING, petsc=integrator)), keep_rows=True)
    assert result.status == "completed" and result.times[-1] == pytest.approx(60.0)
    assert result.figures["step_retries"] > 0                 # Newton did fail at some snaps
    energy = result.energy_total
    assert np.all(energy <= energy[0] + 1e-6 * np.abs(energy).max())
    assert energy[-1] < energy[0] - 100.0                    # it fell: potential energy released
    strain = max(float(f["tether/element_strain"].max()) for f in result.rows)
    reach = [np.linalg.norm(f["satellites/position_orbital"][1] - f["satellites/position_orbital"][0])
             for f in result.rows]
    assert max(reach) <= 1000.0 * np.sqrt(1.0 + 2.0 * strain) * (1 + 1e-9)
    assert min(f["tether/element_tension"].min() for f in result.rows) >= 0.0
    print(result.summary())


def test_steps_too_long_for_the_libration_are_warned_about():
    from scenes import make_scene
    quiet = simulate(make_scene(time={"end": 200.0, "dt": 1.0}))
    assert quiet.warnings == []
    coarse = simulate(make_scene(time={"end": 1000.0, "dt": 100.0}))
    assert coarse.status == "completed"
    assert any("libration" in w for w in coarse.warnings), coarse.warnings


@pytest.mark.slow
def test_a_dissipating_integrator_is_warned_about():
    """The swinging tether, 30 s at dt = 0.1 s, exchanges ~112 kJ between gravity and kinetic
    energy: backward Euler loses 8 % of it (warned), BDF2 at the same step 0.4 % (not warned:
    the rule is 1 % of the energy that moves: here the kinetic energy, ~106 kJ)."""
    warned = {}
    for petsc in ({"ts_type": "beuler"}, {"ts_type": "bdf", "ts_bdf_order": 2}):
        scene = scene_from_dict(dict(SWING, tether={"length": 1000.0, "elements": 20}, petsc=petsc,
                                     time={"end": 30.0, "dt": 0.1, "output": 0.5}))
        result = simulate(scene)
        warned[petsc["ts_type"]] = any("energy balance is off" in w for w in result.warnings)
    assert warned == {"beuler": True, "bdf": False}


def case2(**changes):
    """The Case 2 test scene (tests/scenes.py) with BDF2 unless the changes name solver options."""
    from scenes import make_scene
    changes.setdefault("petsc", {"ts_type": "bdf", "ts_bdf_order": 2})
    return make_scene(**changes)


def balance(result):
    """Largest |E - E0 - W| over the run, J."""
    return float(np.abs(result.energy_total - result.energy_total[0] - result.drive_work).max())


@pytest.mark.parametrize("factor", [1e-3, 1e3])
def test_very_soft_and_very_stiff_tethers(factor):
    """Young's modulus x1e-3 (strain ~0.1: a rubber band) and x1e3 (axial period 1e-3 s, far below
    dt): the run completes, tensions stay >= 0 and the balance closes to a small part of the work."""
    result = simulate(case2(tether={"youngs_modulus": 72e9 * factor}, time={"end": 300.0}), keep_rows=True)
    assert result.status == "completed"
    assert min(f["tether/element_tension"].min() for f in result.rows) >= 0.0
    strain = max(f["tether/element_strain"].max() for f in result.rows)
    assert (strain > 0.05) if factor < 1 else (strain < 1e-6)
    assert balance(result) < 0.01 * abs(result.drive_work[-1]) + 1e-3


@pytest.mark.slow
def test_fast_climber_to_a_metre_from_the_satellite_with_remeshing():
    """100 m/s over 9,899 m to 1 m from the main satellite, remeshed every 1 km: the run completes
    past the arrival with the climber at rest where its path ends, and it says why its energy
    balance cannot close.  The Coriolis force bends the tether, the climber comes in from the
    side (~100 m/s across the line ~1 km out) and reeling that whirl in keeps its angular momentum
    about the satellite (test below): at 1 m it would turn in well under a millisecond, which no
    dt follows (README "Model notes"; the fixed 2-element mesh does the same)."""
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 100.0, "distance": 9899.0,
               "profile": "start-stop", "tau": 0.3}
    scene = case2(tether={"elements": 10}, climbers=[climber], time={"end": 160.0, "dt": 0.1, "output": 1.0},
                  remesh={"standard_length": 1000.0, "max_length": 1650.0, "min_length": 490.0})
    result = simulate(scene)
    assert result.status == "completed" and len(result.remesh_events) > 5
    np.testing.assert_allclose(result.climber_material_coordinate[-10:, 0], 1.0, atol=1e-9)
    assert np.all(np.isfinite(result.alpha))
    assert balance(result) > 0.5 * abs(result.drive_work).max()          # it does not close
    whirl = [w for w in result.warnings if "whirls about the main satellite" in w]
    energy = [w for w in result.warnings if "energy balance is off" in w]
    assert len(whirl) == 1 and len(energy) == 1, result.warnings
    assert "smaller time.dt makes the drive work larger" in energy[0]      # no advice that fails


@pytest.mark.slow
def test_a_climber_reeled_in_to_a_satellite_keeps_its_angular_momentum_about_it():
    """The cause of the test above, where dt resolves it: Case 2's 20 m/s climber (start-stop,
    tau 0.3) to 1 m from the main satellite on the fixed 2-element mesh, BDF2 at dt = 0.025 s.
    From 175 m to 70 m out the segment's tension is the centripetal force of the climber's motion
    about the satellite (a central force): their relative angular momentum h = |d x v| is kept,
    the tension is m h^2 / r^3 (m the reduced mass, r their distance) and grows ~16x, and the
    drive does the spin-up work m h^2 (1/r_2^2 - 1/r_1^2) / 2 with the energy balance closed;
    the run warns that the whirl at 1 m cannot be followed."""
    rows = []

    def record(view, output):
        X, V = output["tether/position_inertial"], output["tether/velocity_inertial"]
        d, v = X[1] - X[0], V[1] - V[0]
        rows.append((np.linalg.norm(d), np.linalg.norm(np.cross(d, v)), output["tether/element_tension"][0],
                     output["energy/drive_work"], output["energy/total"]))

    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 20.0, "distance": 9899.0,
               "profile": "start-stop", "tau": 0.3}
    result = simulate(case2(climbers=[climber], time={"end": 600.0, "dt": 0.025, "output": 1.0}), hooks=[record])
    r, h, T, W, E = np.array(rows).T
    m = 100.0 * 1000.0 / 1100.0
    a, b = np.flatnonzero(r <= 175.0)[0], np.flatnonzero(r <= 70.0)[0]
    assert r[a] / r[b] > 2.4
    np.testing.assert_allclose(h[b], h[a], rtol=0.01)
    centripetal = m * h ** 2 / r ** 3
    np.testing.assert_allclose(T[[a, b]], centripetal[[a, b]], rtol=0.15)
    assert T[b] > 10.0 * T[a]
    spin_up = 0.5 * m * h[a] ** 2 * (1.0 / r[b] ** 2 - 1.0 / r[a] ** 2)
    np.testing.assert_allclose(W[b] - W[a], spin_up, rtol=0.1)
    assert abs(E[b] - E[0] - W[b]) < 1e-3 * (W[b] - W[a])
    assert any("whirls about the main satellite" in w for w in result.warnings), result.warnings


@pytest.mark.slow
def test_ten_climbers_keep_their_order_and_the_balance():
    """Ten climbers queued 50 m apart (start-stop, 2 m/s, delays 30 s apart) over a remeshed
    tether: lines in tether order, every climber arrives, the balance closes."""
    climbers = [{"mass": 10.0, "start": 9500.0 + 50.0 * j, "direction": "up", "speed": 2.0,
                 "distance": 2000.0 - 50.0 * j, "profile": "start-stop", "tau": 0.5, "delay": 30.0 * j}
                for j in range(10)]
    scene = case2(tether={"elements": 10}, climbers=climbers, time={"end": 1900.0, "dt": 1.0, "output": 10.0},
                  remesh={"standard_length": 1000.0, "max_length": 1650.0, "min_length": 490.0})
    result = simulate(scene)
    assert result.status == "completed" and result.alpha.shape[1] == 11
    p = result.climber_material_coordinate
    assert np.all(np.diff(p, axis=1) > 0)                      # never touch, never pass
    np.testing.assert_allclose(p[-1], [c.end for c in scene.climbers], atol=1e-9)
    assert balance(result) < 0.01 * abs(result.drive_work).max()


@pytest.mark.slow
def test_ten_orbits_of_a_free_librating_tether_keep_period_amplitude_and_momentum():
    """A long run: the Case 2 tether without a climber, pitched 5 deg, for 10 orbits (53,360 s;
    BDF2, dt = 20 s, 2,668 steps).  Any straight body in a circular orbit librates in pitch at
    sqrt(3) omega (omega = sqrt(mu / R^3)); the system is free and conservative, so the amplitude
    may only decay by BDF2's dissipation (~3 J an orbit at dt = 26.7 s, README), the angular
    momentum about the Earth's centre is conserved and the tether stays taut."""
    R, mu = 6.6e6, 3.986004418e14
    omega = np.sqrt(mu / R ** 3)
    orbits = 10
    end = orbits * 2 * np.pi / omega
    result = simulate(case2(climbers=[], tether={"elements": 4}, initial={"pitch_deg": 5.0},
                            time={"end": end, "dt": 20.0, "output": 20.0}), keep_rows=True)
    # No warning: BDF2 at dt = 20 s resolves the libration, and its 5.7 J of dissipation over the
    # run is 1e-4 of the 57.6 kJ that kinetic and gravity energy exchange (the first step alone
    # damps 0.44 J of the initial state: no reason to warn either).
    assert result.status == "completed" and result.warnings == []
    alpha = np.degrees(result.alpha[:, 0])
    t = result.times
    up = np.flatnonzero((alpha[:-1] < 0) & (alpha[1:] >= 0))          # upward zero crossings
    crossing = t[up] - alpha[up] * (t[up + 1] - t[up]) / (alpha[up + 1] - alpha[up])
    period = np.diff(crossing)
    np.testing.assert_allclose(period, 2 * np.pi / (np.sqrt(3) * omega), rtol=0.01)
    first, last = np.abs(alpha[t < end / orbits]).max(), np.abs(alpha[t > end * (1 - 1 / orbits)]).max()
    assert 4.9 < first < 5.1 and 0.98 * first < last <= first * (1 + 1e-3), (first, last)
    H = np.linalg.norm(result.series["angular_momentum"], axis=1)
    assert np.abs(H / H[0] - 1).max() < 1e-9
    assert min(f["tether/element_tension"].min() for f in result.rows) > 0.0


@pytest.mark.slow
def test_steps_far_below_the_axial_wave_period_follow_a_mass_on_a_spring():
    """dt = 1e-4 s, far below the axial wave transit of an element (5 m / 7,071 m/s = 0.7 ms): a
    10 kg mass released at the end of a 10 m unstretched vertical tether under uniform gravity
    bounces on it as a mass on a spring, with period 2 pi sqrt((m + m_t / 3) L / (E A)) (Rayleigh's
    share of the tether mass m_t) and amplitude the static stretch m g L / (E A), between zero and
    twice the static strain; energy is conserved to BDF2's error."""
    tether = {"length": 10.0, "elements": 2}
    scene = scene_from_dict({"name": "spring", "gravity": {"model": "uniform"}, "main": {"fixed": True},
                             "sub": {"mass": 10.0}, "tether": tether, "initial": {"state": "unstretched"},
                             "time": {"end": 0.4, "dt": 1e-4, "output": 1e-3},
                             "petsc": {"ts_type": "bdf", "ts_bdf_order": 2}})
    EA, m_t, m, g = scene.tether.axial_stiffness, scene.tether.linear_density * 10.0, 10.0, 9.81
    result = simulate(scene, keep_rows=True)
    assert result.status == "completed"
    z = np.array([f["satellites/position_orbital"][1, 2] - f["satellites/position_orbital"][0, 2]
                  for f in result.rows])                          # depth of the mass below the main, m
    stretch = z - 10.0
    static = m * g * 10.0 / EA
    np.testing.assert_allclose(stretch.max(), 2 * static, rtol=0.01)
    assert stretch.min() > -1e-3 * static
    s = stretch - static
    t = result.times
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    crossing = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    np.testing.assert_allclose(np.diff(crossing), 2 * np.pi * np.sqrt((m + m_t / 3) * 10.0 / EA), rtol=0.005)
    assert len(crossing) >= 3
    assert min(f["tether/element_tension"].min() for f in result.rows) >= 0.0
    assert balance(result) < 1e-4 * m * g * static
