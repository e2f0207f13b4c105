"""Scenes at the edges of the range, asserting sensible behaviour (not just "no exception")."""
import numpy as np
import pytest

from tts_petsc import scene_from_dict, simulate

SWING = {
    "name": "swing",
    "gravity": {"model": "uniform"},
    "main": {"fixed": True},
    "sub": {"mass": 10.0},
    "tether": {"length": 1000.0, "elements": 100},
    "initial": {"state": "unstretched", "roll_deg": 90.0},     # horizontal, hanging from the main
    "time": {"end": 60.0, "dt": 0.01, "output": 0.5},
}


@pytest.mark.parametrize("integrator", [{}, {"ts_type": "bdf", "ts_bdf_order": 2}], ids=["beuler", "bdf2"])
def test_slack_tether_released_horizontal_swings_and_snaps_to_60_s(integrator):
    """A 1 km tether released horizontal and unstretched under uniform gravity falls slack, snaps
    taut and swings: Newton fails at some snaps with the default options, and the rejected
    sub-steps are retried shorter instead of ending the run.  The run must reach 60 s with the
    energy never above its start (the integrators are dissipative, the system conservative) and
    the sub satellite no further from the main one than the stretched tether allows."""
    result = simulate(scene_from_dict(dict(SWING, petsc=integrator)), keep_frames=True)
    assert result.status == "completed" and result.times[-1] == pytest.approx(60.0)
    assert result.figures["step_retries"] > 0                 # Newton did fail at some snaps
    energy = result.energy_total
    assert np.all(energy <= energy[0] + 1e-6 * np.abs(energy).max())
    assert energy[-1] < energy[0] - 100.0                    # it fell: potential energy released
    strain = max(float(f["tether/element_strain"].max()) for f in result.frames)
    reach = [np.linalg.norm(f["satellites/position_orbital"][1] - f["satellites/position_orbital"][0])
             for f in result.frames]
    assert max(reach) <= 1000.0 * np.sqrt(1.0 + 2.0 * strain) * (1 + 1e-9)
    assert min(f["tether/element_tension"].min() for f in result.frames) >= 0.0
    print(result.summary())


def test_steps_too_long_for_the_libration_are_warned_about():
    from scenes import make_scene
    quiet = simulate(make_scene(time={"end": 200.0, "dt": 1.0}))
    assert quiet.warnings == []
    coarse = simulate(make_scene(time={"end": 1000.0, "dt": 100.0}))
    assert coarse.status == "completed"
    assert any("libration" in w for w in coarse.warnings), coarse.warnings


def test_a_dissipating_integrator_is_warned_about():
    """Backward Euler on the swinging tether loses a large part of the energy it releases."""
    scene = scene_from_dict(dict(SWING, tether={"length": 1000.0, "elements": 20},
                                 time={"end": 10.0, "dt": 0.05, "output": 0.5}))
    result = simulate(scene)
    assert any("energy balance is off" in w for w in result.warnings), result.warnings
