"""The energy balance total - total(0) = drive_work past the climber's arrival, for both speed
profiles: its residual is the integrator's error, so it shrinks as dt does (NOTES, "Checks learned
in use": run every energy test past arrival and shrink dt).

The constant profile starts (after a delay) and stops abruptly: an impulse, spread over the step
that contains it, whose work is the impulse times the mean of the rates on both sides of the jump
(monitors.DriveWork), and the next step does not start from the impulse's force; the step that
contains it is first order, so the residual shrinks at first order.  The start-stop profile (Eq. 26) is smooth: BDF2's second order."""
import numpy as np
import pytest

from tts_petsc import simulate
from scenes import make_scene


def residual(profile, dt, speed, distance, delay):
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": speed, "distance": distance,
               "profile": profile, "tau": 0.5, "delay": delay}
    arrival = delay + distance / speed * (1.5 if profile == "start-stop" else 1.0)
    scene = make_scene(climbers=[climber], time={"end": arrival + 20.0, "dt": dt, "output": 0.5},
                       petsc={"ts_type": "bdf", "ts_bdf_order": 2})
    r = simulate(scene)
    assert r.climber_material_coordinate[-1, 0] == pytest.approx(9900.0 - distance)   # arrived, at rest
    return np.abs(r.energy_total - r.energy_total[0] - r.drive_work).max(), r.drive_work[-1]


@pytest.mark.parametrize("profile, speed, distance, delay, dts, order, fraction", [
    # Moving from t = 0 at 10 m/s into an abrupt stop: the trapezoid alone leaves ~420 J of
    # 520 J of drive work at every dt here.
    ("constant", 10.0, 500.0, 0.0, (0.1, 0.025, 0.01), 1, 0.05),
    # A delayed abrupt start at 10 m/s, then the stop: ~450 J of 11 kJ stayed at every dt while
    # the step after the start took the start's impulsive force as its left end (monitors.DriveWork).
    ("constant", 10.0, 500.0, 5.0, (0.1, 0.025, 0.01), 1, 0.005),
    ("start-stop", 1.0, 50.0, 5.0, (0.5, 0.1, 0.02), 2, 1e-4),
])
def test_energy_balance_past_arrival_shrinks_with_dt(profile, speed, distance, delay, dts, order, fraction):
    found = [residual(profile, dt, speed, distance, delay) for dt in dts]
    errors = np.array([e for e, _ in found])
    work = found[-1][1]
    assert work > 50.0                                           # the drive did work
    rates = np.log(errors[:-1] / errors[1:]) / np.log(np.array(dts[:-1]) / np.array(dts[1:]))
    assert np.all(rates > 0.6 * order), (errors, rates)          # observed orders
    assert errors[-1] < fraction * work, errors
