"""Outputs land on the ``time.output`` grid, however many steps accumulate round-off."""

import h5py
import numpy as np
import pytest

from tts_petsc import load_scene, simulate
from tts_petsc.driver import Simulation, restart
from commands import CASE2
from events import StopAt
from scenes import make_scene


@pytest.mark.parametrize("dt, output, end", [(0.1, 0.1, 3.0), (0.01, 0.1, 3.0), (0.3, 0.9, 9.0)])
def test_every_output_time_is_on_the_grid(dt, output, end):
    result = simulate(make_scene(time={"end": end, "dt": dt, "output": output}, climbers=[]))
    expected = np.arange(round(end / output) + 1) * output
    assert len(result.times) == len(expected)
    np.testing.assert_allclose(result.times, expected, rtol=0, atol=1e-9 * end)
    assert result.steps == round(end / dt)


def test_output_rule_keeps_the_grid_over_many_steps():
    """The time a TS reports after n steps of dt is a sum carrying n roundings (after ~13,000
    steps of 0.1 s it is 1e-10 s short); a rule comparing it with the output time to a relative
    1e-9 of dt puts that output one step late.  Every output must stay on its step."""
    from tts_petsc.run_state import output_due
    for dt, output in ((0.1, 0.5), (0.01, 0.1), (0.02, 1.0)):
        every = round(output / dt)
        t, outputs, late = 0.0, 1, []
        for k in range(1, 20001):
            t += dt
            if output_due(t, outputs * output, dt):
                if k % every:
                    late.append(k)
                outputs += 1
        assert not late and outputs == 20000 // every + 1, (dt, output, late[:3])


# --------------------------------------------------------------------------------------------
# Step times are products k dt, not sums: no sliver step, every output on the grid to the bit
# --------------------------------------------------------------------------------------------

CASE2_FILE = CASE2


def on_the_grid(output, end):
    """The output times a run must write: k * output (k = 0, 1, ...) up to time.end, and
    time.end itself when it is not a grid point."""
    grid = np.arange(int(np.floor(end / output + 1e-9)) + 1) * output
    return grid if grid[-1] == end else np.append(grid, end)


@pytest.mark.slow
@pytest.mark.parametrize("dt, end, output", [(0.05, 660.0, 5.0), (0.01, 171.0, 1.0)])
def test_fixed_steps_make_no_sliver_step_and_write_every_output_on_the_grid(dt, end, output):
    """A sum of 13,200 steps of 0.05 s is 659.99999999995 s: a run adding its steps took a
    13,201st step of 5e-11 s and wrote two outputs 5e-11 s apart (Case 2 at time.dt = 0.05 to
    9800 s: 196,001 steps); every output time drifted off the grid."""
    scene = load_scene(CASE2_FILE, [f"time.dt={dt}", f"time.end={end}", f"time.output={output}"])
    result = Simulation(scene).run(progress=False)
    assert result.steps == round(end / dt)
    times = np.asarray(result.times)
    np.testing.assert_array_equal(times, on_the_grid(output, end))


def test_a_last_step_shorter_than_dt_ends_on_time_end():
    result = simulate(make_scene(time={"end": 10.5, "dt": 1.0, "output": 2.0}, climbers=[]))
    assert result.steps == 11
    np.testing.assert_array_equal(result.times, [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 10.5])


def test_a_time_end_a_hair_past_the_grid_makes_no_sliver_step():
    """time.end = 10 + 1e-9 s at dt = 1 s: the remainder joins the last step (a step of 1e-9 s
    would be a solve for nothing, and an output 1e-9 s after the one before)."""
    result = simulate(make_scene(time={"end": 10.000000001, "dt": 1.0, "output": 1.0}, climbers=[]))
    assert result.steps == 10
    assert len(result.times) == 11 and result.times[-1] == 10.000000001


@pytest.mark.slow
def test_error_controlled_outputs_are_on_the_grid_to_the_bit():
    scene = load_scene(CASE2_FILE, ["time.end=500", "time.tolerance=0.05", "time.dt_max=5",
                                    "time.output=0.7", "time.dt=0.3"])
    times = np.asarray(Simulation(scene).run(progress=False).times)
    np.testing.assert_array_equal(times, on_the_grid(0.7, 500.0))


@pytest.mark.slow
def test_a_restarted_run_goes_on_on_the_same_grid(tmp_path):
    """Stopped at 300 s and continued from its checkpoint, a run at dt = 0.05 s still takes
    13,200 steps to 660 s and writes every output on the grid."""
    overrides = ["time.dt=0.05", "time.end=660", "time.output=5"]
    with pytest.raises(KeyboardInterrupt):
        Simulation(load_scene(CASE2_FILE, overrides)).run(tmp_path, progress=False, hooks=[StopAt(300.0)])
    sim = restart(tmp_path)
    assert sim.run(tmp_path, progress=False, resume=True).status == "completed"
    with h5py.File(tmp_path / "result.h5", "r") as f:
        times, steps = f["time"][()], int(f.attrs["steps"])
    assert steps == 13200
    np.testing.assert_array_equal(times, on_the_grid(5.0, 660.0))
