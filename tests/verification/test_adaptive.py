"""Error-controlled time steps (scene key ``time.tolerance``; README "Error-controlled steps").

The tolerance promises the position error of the satellites and climbers (orbital frame, m) by
the end of the run, against a converged fixed-step run; outputs land on the ``time.output`` grid;
steps end on the climbers' breakpoints, a speed jump's impulse is delivered whole; slack and snap
(Newton failures) are rejected and retried shorter; 2 ranks take the same steps as one.
"""
import sys

import h5py
import numpy as np
import pytest

import tts_petsc
from tts_petsc import load_scene, scene_from_dict, simulate
from tts_petsc.physics import profiles

from commands import CASE2, checked, program
from files import datasets
from scenes import SWING, make_scene


class StepLengths(tts_petsc.Hook):
    """Each accepted step's end time and length, s."""

    def __init__(self):
        self.ends, self.lengths = [], []

    def step(self, view):
        self.ends.append(view.time)
        self.lengths.append(view.step.length)


def body_positions(result):
    """(nt, bodies, 3): the satellites and the climbers in the orbital frame, m."""
    return np.concatenate([result.series["satellites/position_orbital"],
                           result.series["climbers/position_orbital"]], axis=1)


@pytest.mark.slow
def test_case2_meets_its_tolerance_against_a_converged_run():
    """Case 2 for 3,000 s at time.tolerance = 0.05 m: the satellites and the climber stay within
    0.05 m of a converged run (BDF2 at dt = 0.125 s; measured 0.035 m), in half the steps of the
    fixed dt = 1 s run; fixed steps of 5 s (the largest adaptive step) are off by 0.28 m."""
    tolerance, end = 0.05, 3000.0
    lengths = StepLengths()
    adaptive = simulate(load_scene(CASE2, [f"time.end={end}", f"time.tolerance={tolerance}", "time.dt_max=5"]),
                        hooks=[lengths])
    reference = simulate(load_scene(CASE2, [f"time.end={end}", "time.dt=0.125"]))
    coarse = simulate(load_scene(CASE2, [f"time.end={end}", "time.dt=5"]))
    assert adaptive.status == "completed"
    np.testing.assert_array_equal(adaptive.times, reference.times)
    error = np.abs(body_positions(adaptive) - body_positions(reference)).max()
    assert error <= tolerance, error
    assert error > 0.05 * tolerance, error               # the tolerance is used, not overshot
    assert adaptive.steps < 0.6 * end                    # fewer than the fixed dt = 1 s run's
    assert np.abs(body_positions(coarse) - body_positions(reference)).max() > 3 * tolerance
    dt = np.array(lengths.lengths)
    assert dt.min() < 0.1 and dt.max() == pytest.approx(5.0)       # small at the start, grown back
    assert adaptive.figures["step_rejections"] > 0
    assert np.degrees(np.abs(adaptive.alpha - reference.alpha)).max() < 0.01


def test_outputs_on_the_grid_and_every_step_recorded(tmp_path):
    """Outputs at k time.output to the last bit or so, also when time.end is off the grid; the
    steps in /solver/dt add up to time.end and end on every output time."""
    end, output = 602.5, 5.0
    scene = load_scene(CASE2, [f"time.end={end}", "time.tolerance=0.05", "time.dt_max=4"])
    result = simulate(scene, output_dir=tmp_path)
    expected = np.append(np.arange(int(end // output) + 1) * output, end)
    np.testing.assert_allclose(result.times, expected, rtol=4e-16, atol=0)
    with h5py.File(tmp_path / "result.h5", "r") as h5:
        np.testing.assert_array_equal(h5["time"][()], result.times)
        ends, dt = h5["solver/time"][()], h5["solver/dt"][()]
    assert len(dt) == result.steps
    assert dt.max() <= 4.0 * (1 + 1e-12) and dt.min() < 1.0
    assert dt.sum() == pytest.approx(end, rel=1e-12)
    np.testing.assert_allclose(np.diff(ends), dt[1:], rtol=1e-9)
    assert set(result.times[1:]) <= set(ends)               # every output is a step's end


def jump_scene(tolerance, end=75.0):
    """Case 2's tether, a climber starting abruptly at 10 m/s after 5.3 s and stopping 50 s later."""
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 10.0, "distance": 500.0,
               "delay": 5.3}
    return make_scene(climbers=[climber], time={"end": end, "dt": 0.1, "output": 0.5, "tolerance": tolerance,
                                                "dt_max": 0.5})


@pytest.mark.slow
def test_speed_jumps_fall_on_step_boundaries_and_the_balance_closes():
    """Steps end on the start (5.3 s) and the arrival (55.3 s), off the output grid; the impulse's
    step is tolerance / (4 x 10 m/s) long; the energy balance past both jumps shrinks with the tolerance
    (first order: the jump's step) and is a small part of the drive work."""
    residuals = []
    for tolerance in (0.1, 0.01):
        lengths = StepLengths()
        result = simulate(jump_scene(tolerance), hooks=[lengths])
        assert result.status == "completed"
        ends, dt = np.array(lengths.ends), np.array(lengths.lengths)
        climber = jump_scene(tolerance).climbers[0]
        start, arrival = profiles.breakpoints(climber)
        for t in (start, arrival):
            assert np.abs(ends - t).min() <= 4e-16 * t, t
        starting = np.flatnonzero(np.abs(ends - start) <= 4e-16 * start)[0]   # the step ending on the start
        stopping = np.flatnonzero(np.abs(ends - arrival) <= 4e-16 * arrival)[0] + 1  # the step after
        for k in (starting, stopping):
            assert dt[k] == pytest.approx(tolerance / (4 * 10.0), rel=1e-9)
        assert result.climber_material_coordinate[-1, 0] == pytest.approx(9400.0)
        residuals.append(np.abs(result.energy_total - result.energy_total[0] - result.drive_work).max())
        work = result.drive_work[-1]
    assert work > 1e4
    assert residuals[1] < 0.2 * residuals[0], residuals
    assert residuals[1] < 1e-3 * work, residuals


def test_slack_and_snap_complete_with_newton_failures_retried():
    """SWING (tests/helpers/scenes.py) with 20 elements for 20 s: the tether falls slack and snaps
    taut; with Newton held to 3 iterations some snaps fail it, and those steps are rejected and
    retried shorter by the adaptor, not fatal.  The energy never rises above its start, the reach
    stays within the stretched tether, tensions never go negative."""
    data = dict(SWING, tether={"length": 1000.0, "elements": 20},
                time={"end": 20.0, "dt": 0.01, "output": 0.5, "tolerance": 10.0, "dt_max": 0.5})
    result = simulate(scene_from_dict(data), keep_rows=True, options={"snes_max_it": 3})
    assert result.status == "completed" and result.times[-1] == pytest.approx(20.0)
    assert result.figures["newton_failures"] > 0
    assert result.figures["step_rejections"] >= result.figures["newton_failures"]
    energy = result.energy_total
    assert np.all(energy <= energy[0] + 1e-6 * np.abs(energy).max())
    tensions = [f["tether/element_tension"] for f in result.rows]
    assert min(t.min() for t in tensions) >= 0.0
    assert any((t == 0.0).any() for t in tensions) and any((t > 0.0).all() for t in tensions)   # slack, taut
    strain = max(float(f["tether/element_strain"].max()) for f in result.rows)
    reach = [np.linalg.norm(f["satellites/position_orbital"][1] - f["satellites/position_orbital"][0])
             for f in result.rows]
    assert max(reach) <= 1000.0 * np.sqrt(1.0 + 2.0 * strain) * (1 + 1e-9)


def test_options_stay_in_charge():
    """-ts_adapt_dt_max wins over time.dt_max; -ts_adapt_clip limits the growth of a step (but
    after a step cut to end on an output, which goes on from the length proposed before the cut);
    -ts_adapt_safety 0.5 takes more steps than the default 0.9."""
    scene = load_scene(CASE2, ["time.end=300", "time.tolerance=0.05", "time.dt_max=5"])
    default, capped, clipped, safe = StepLengths(), StepLengths(), StepLengths(), StepLengths()
    simulate(scene, hooks=[default])
    simulate(scene, hooks=[capped], options={"ts_adapt_dt_max": 2.0})
    assert max(capped.lengths) == pytest.approx(2.0) and max(default.lengths) == pytest.approx(5.0)
    simulate(scene, hooks=[clipped], options={"ts_adapt_clip": "0.1,1.2"})
    ends, dt = np.array(clipped.ends), np.array(clipped.lengths)
    on_output = np.abs(ends - 5.0 * np.round(ends / 5.0)) <= 1e-12 * ends
    growth = dt[1:][~on_output[:-1]] / dt[:-1][~on_output[:-1]]
    assert growth.max() < 1.2 * 1.1 + 1e-12               # 1.2, or the 10 % stretch onto an output
    assert np.max(np.array(default.lengths[1:]) / np.array(default.lengths[:-1])) > 1.5
    simulate(scene, hooks=[safe], options={"ts_adapt_safety": 0.5})
    assert len(safe.lengths) > 1.3 * len(default.lengths)


@pytest.mark.parametrize("options, fragment", [
    ({"ts_adapt_type": "none"}, "needs an adaptor of the local error"),
    ({"ts_type": "theta"}, "needs -ts_type bdf"),
    ({"ts_atol": "1e-3"}, "is the scene's time.tolerance"),
])
def test_options_that_contradict_the_tolerance_are_refused(options, fragment):
    from tts_petsc.solver import OptionsError
    scene = load_scene(CASE2, ["time.end=10", "time.tolerance=0.05"])
    with pytest.raises(OptionsError, match=fragment):
        simulate(scene, options=options)


@pytest.mark.slow
def test_remeshed_run_with_error_controlled_steps():
    """Remeshing between adaptive steps (10 elements, the climber merging its way up): the events
    of a fine fixed-step run (dt = 0.25 s: merges at 431.5 and 1425.2 s, a divide at 1550.2 s), at
    times within 2 s (measured 0.1-0.5 s), and the energy balance closes.  (The second merge waits
    for the kink's mm-sized vibration to settle within remesh.tolerance = 1 mm of the line: the
    dt = 1 s run merges at 1504 s, and so does time.tolerance = 0.2 m, which does not resolve it.)"""
    overrides = ["time.end=1600", "time.output=10", "tether.elements=10", "remesh.standard_length=1000",
                 "remesh.max_length=1650", "remesh.min_length=490"]
    fine = simulate(load_scene(CASE2, overrides + ["time.dt=0.25"]))
    adaptive = simulate(load_scene(CASE2, overrides + ["time.tolerance=0.05", "time.dt_max=10"]))
    assert adaptive.status == "completed" and len(adaptive.remesh_events) == len(fine.remesh_events) >= 3
    for a, f in zip(adaptive.remesh_events, fine.remesh_events):
        assert a["kind"] == f["kind"] and abs(a["time"] - f["time"]) <= 2.0, (a, f)
    residual = np.abs(adaptive.energy_total - adaptive.energy_total[0] - adaptive.drive_work).max()
    assert residual < 1e-3 * abs(adaptive.drive_work[-1])


@pytest.mark.slow
@pytest.mark.mpi
def test_two_ranks_agree_with_one_within_the_tolerance(tmp_path):
    """`mpiexec -n 2` (the climber's node shared by the ranks): the same output times and results
    within a tenth of the tolerance (measured 4e-4 m at 0.05 m).  Not to round-off as with fixed
    steps: Newton stops at its tolerance one iteration sooner or later on either side (measured at
    the 5th step), a 1e-11 relative change of the state that the next step's error estimate (of
    ~1e-6 m) sees at 1e-8, so the step lengths part from there (302 and 307 steps to 600 s)."""
    tolerance = 0.05
    args = ["--quiet", "time.end=600", f"time.tolerance={tolerance}", "time.dt_max=5"]
    results = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        checked(program(CASE2, "-o", out, *args), ranks)
        results[ranks] = datasets(out / "result.h5")
    (one, attrs1), (two, attrs2) = results[1], results[2]
    assert (attrs1["mpi_size"], attrs2["mpi_size"]) == (1, 2)
    assert attrs1["status"] == attrs2["status"] == "completed"
    np.testing.assert_array_equal(one["time"], two["time"])
    for name in ("satellites/position_orbital", "climbers/position_orbital"):
        assert np.abs(one[name] - two[name]).max() <= 0.1 * tolerance, name
    assert np.degrees(np.abs(one["libration/alpha"] - two["libration/alpha"])).max() < 1e-3
    assert abs(len(one["solver/dt"]) - len(two["solver/dt"])) <= 0.05 * len(one["solver/dt"])


@pytest.mark.slow
def test_restart_continues_with_the_proposed_step(tmp_path):
    """A run to 300 s, continued from its checkpoint to 600 s: the proposed step comes back with
    it, and the whole agrees with the uninterrupted run within the tolerance (measured 0.012 m at
    0.05 m: the restarted BDF history takes other steps)."""
    from tts_petsc.driver import restart
    tolerance = 0.05
    overrides = [f"time.tolerance={tolerance}", "time.dt_max=5"]
    simulate(load_scene(CASE2, overrides + ["time.end=300"]), output_dir=tmp_path)
    sim = restart(tmp_path, end_time=600.0)
    assert 0.0 < sim.state.next_dt <= 5.0
    sim.run(tmp_path, progress=False, resume=True)
    whole = simulate(load_scene(CASE2, overrides + ["time.end=600"]))
    with h5py.File(tmp_path / "result.h5", "r") as h5:
        np.testing.assert_array_equal(h5["time"][()], whole.times)
        continued = np.concatenate([h5["satellites/position_orbital"][()], h5["climbers/position_orbital"][()]],
                                   axis=1)
    assert np.abs(continued - body_positions(whole)).max() <= tolerance
