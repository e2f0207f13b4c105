"""The energy balance total - total(0) = drive_work past the climber's arrival, for both speed
profiles: its residual is the integrator's error, so it shrinks as dt does (NOTES, "Checks learned
in use": run every energy test past arrival and shrink dt).

The constant profile starts (after a delay) and stops abruptly: an impulse J, spread over the
step that holds it, which does the work J (w^- + w^+) / 2 (tts_petsc.drive_work); that step is
taken by backward Euler (BDF2 restarts after it) and is first order, so the residual shrinks at
first order, with a constant that depends on where in its step the jump falls (hence the wide
spread of dt below).  The start-stop profile (Eq. 26) is smooth: BDF2's second order."""
import numpy as np
import pytest

from tts_petsc import simulate
from scenes import make_scene


def run(profile, dt, speed, distance, delay, direction="up", end_after=20.0, output=0.5):
    start = 9900.0 if direction == "up" else 100.0
    climber = {"mass": 100.0, "start": start, "direction": direction, "speed": speed, "distance": distance,
               "profile": profile, "tau": 0.5, "delay": delay}
    arrival = delay + distance / speed * (1.5 if profile == "start-stop" else 1.0)
    scene = make_scene(climbers=[climber], time={"end": arrival + end_after, "dt": dt, "output": output},
                       petsc={"ts_type": "bdf", "ts_bdf_order": 2})
    r = simulate(scene)
    if end_after > 0:
        end = start + (-distance if direction == "up" else distance)
        assert r.climber_material_coordinate[-1, 0] == pytest.approx(end)      # arrived, at rest
    return r, r.energy_total - r.energy_total[0] - r.drive_work


@pytest.mark.slow
@pytest.mark.parametrize("profile, speed, distance, delay, direction, dts, order, fraction", [
    # Moving from t = 0 into an abrupt stop: the trapezoid alone left ~420 J of 520 J at every dt.
    ("constant", 10.0, 500.0, 0.0, "up", (0.1, 0.025, 0.01), 1, 0.05),
    # A delayed abrupt start, then the stop: before the step after the start took the impulse's
    # end force for a point value, ~450 J of 11 kJ stayed at every dt.  A delay on the step grid,
    # one off it, one inside the first step (BDF2's restart step), up and down the tether.
    ("constant", 10.0, 500.0, 5.0, "up", (0.1, 0.025, 0.01), 1, 0.003),
    ("constant", 10.0, 500.0, 5.03, "down", (0.1, 0.025, 0.01), 1, 0.003),
    ("constant", 10.0, 500.0, 0.02, "down", (0.1, 0.025, 0.01), 1, 0.003),
    ("start-stop", 1.0, 50.0, 5.0, "up", (0.5, 0.1, 0.02), 2, 1e-4),
])
def test_energy_balance_past_arrival_shrinks_with_dt(profile, speed, distance, delay, direction, dts, order,
                                                     fraction):
    found = [run(profile, dt, speed, distance, delay, direction) for dt in dts]
    errors = np.array([np.abs(res).max() for _, res in found])
    work = found[-1][0].drive_work[-1]
    assert work > 50.0                                           # the drive did work
    assert np.all(np.diff(errors) < 0), errors
    rate = np.log(errors[0] / errors[-1]) / np.log(dts[0] / dts[-1])
    assert rate > 0.8 * order, (errors, rate)                    # observed order over the range
    assert errors[-1] < fraction * work, (errors, work)


@pytest.mark.slow
@pytest.mark.parametrize("what", ["start", "stop"])
def test_a_jump_step_closes_at_first_order_with_no_transient(what):
    """Every step around a jump that falls late in its step (phase 0.95, the largest first-order
    error of the jump step): the residual moves from the jump step on by O(dt) (the jump step,
    then the integrator's damping of the oscillation a stop excites), with no spike above where it
    settles.  (BDF2 across the jump left a spike of ~300 J at 10 m/s, a fixed fraction of the
    impulse's work J V / 2, decaying ~3x a step, at every dt; the delayed start left 450 J.)"""
    steps = []
    for dt in (0.02, 0.01, 0.005):
        late = 0.45 * dt                                          # jump at 0.95 of its step
        if what == "start":
            r, res = run("constant", dt, 10.0, 100.0, 5.0 + late, end_after=-9.5, output=dt)
            tj = 5.0 + late
        else:
            r, res = run("constant", dt, 10.0, 100.0 + 10.0 * late, 0.0, end_after=0.5, output=dt)
            tj = 10.0 + late
        k = int(np.searchsorted(r.times, tj))                     # the first output past the jump
        assert abs(res[k - 1]) < 1e-3 * dt / 0.01 + abs(res[k - 3]) + 1e-6   # nothing before it
        after = np.abs(res[k:k + 10] - res[k - 1])
        assert after.max() <= 1.2 * after[-1], after                # no spike
        steps.append(after[-1])
    steps = np.array(steps)
    rate = np.log(steps[:-1] / steps[1:]) / np.log(2.0)
    assert np.all(rate > 0.8), (steps, rate)
    assert steps[-1] < 10.0, steps                                # J V / 2 is ~440 J here
