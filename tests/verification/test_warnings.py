"""Warnings and step checks that say when an answer is not the model's.

The energy balance is judged on the energy the user sees move (drive work, kinetic energy relative
to the orbiting frame, strain energy change: hooks.energy.visible_energy), not on the orbital swing of
the inertial kinetic and gravity energies (~1e6-1e7 J in Case 2), which hid residuals as large as
the drive work.  A theta method that does not damp a speed jump is warned about up front; a
-snes_type ksponly step left unsolved is warned about; a Newton solve that "converges" by step size
with its residual untouched is a failed step (exit 3)."""
import sys

import numpy as np
import pytest

from tts_petsc import simulate
from tts_petsc.scene import load_scene

from commands import CASE2, error_lines as our_errors, run_program

CASE2 = str(CASE2)
MIDPOINT = {"ts_type": "theta", "ts_theta_theta": "0.5"}


def energy_warnings(result):
    return [w for w in result.warnings if "energy balance is off" in w]


@pytest.mark.slow
def test_an_abrupt_10_m_s_stop_at_dt_1_s_is_warned():
    """Case 2's climber at 10 m/s, stopped 100 m from the main satellite (as the paper scene with
    climbers.0.speed=10 time.end=1000, started 500 m before the stop): BDF2 at dt = 1 s cannot
    follow the 0.6 s oscillation the stop excites and damps it: the balance is off by 2.8 kJ, 56 %
    of the 5 kJ that moves (the climber's kinetic energy).  Error-controlled steps close it to
    0.07 J (not warned)."""
    stop = ["climbers.0.speed=10", "climbers.0.start=600", "climbers.0.distance=500", "time.end=70"]
    result = simulate(load_scene(CASE2, stop))
    residual, scale = result.figures["energy_residual_max"], result.figures["energy_scale"]
    assert 2000.0 < residual and 4500.0 < scale < 6000.0, (residual, scale)
    (warning,) = energy_warnings(result)
    assert "abrupt speed change at t = 50 s" in warning and "time.tolerance" in warning, warning
    assert "-ts_type bdf" not in warning                          # BDF2 is what ran
    closed = simulate(load_scene(CASE2, stop + ["time.tolerance=1e-3"]))
    assert closed.figures["energy_residual_max"] < 1.0 and not energy_warnings(closed), closed.warnings


def test_implicit_midpoint_across_a_stop_is_warned_up_front_and_at_the_end():
    """The theta method at theta = 0.5 never damps the error a speed jump leaves in the material
    rates and drive forces: past Case 2's arrival (here 100 s after a start 100 m before it) the
    drive work goes negative (-4.5 kJ) and the balance is off by the same."""
    scene = load_scene(CASE2, ["climbers.0.start=200", "climbers.0.distance=100", "time.end=150"])
    result = simulate(scene, options=MIDPOINT)
    jump = [w for w in result.warnings if "stops abruptly at t = 100 s" in w]
    assert len(jump) == 1 and "BDF2" in jump[0] and "time.tolerance" in jump[0], result.warnings
    assert result.warnings.index(jump[0]) == 0                    # said at the start
    assert result.drive_work[-1] < -1000.0
    assert energy_warnings(result), result.warnings


@pytest.mark.slow
def test_paper_case_2_with_bdf2_is_not_warned_and_its_scale_is_the_energy_that_moves():
    """BDF2 at dt = 1 s: the balance closes to 4e-3 J of the 4.8 kJ of drive work; the kinetic
    energy relative to the orbiting frame starts at the climber's (1/2) mu v^2 (mu the reduced
    mass of the climber against the rest of the system), not the orbital 6e10 J."""
    kinetic = []
    result = simulate(load_scene(CASE2), hooks=[lambda view, rows: kinetic.append(view.kinetic_orbiting)])
    assert result.warnings == []
    rest = 2000.0 + 1440.0 * 2e-6 * 10000.0
    np.testing.assert_allclose(kinetic[0], 0.5 * 100.0 * rest / (100.0 + rest) * 1.0 ** 2, rtol=1e-3)
    assert result.figures["energy_residual_max"] < 1e-5 * result.figures["energy_scale"]
    assert 4000.0 < result.figures["energy_scale"] < 5000.0


@pytest.mark.slow
def test_a_free_librating_tether_is_not_warned():
    """No climber, 5 deg of initial roll: the only energy that moves is the libration's (~1 kJ),
    closed to 4e-3 J by BDF2; and a free tether at rest moves nothing (its scale is ~0, its
    residual at the total energy's round-off)."""
    librating = simulate(load_scene(CASE2, ["climbers=[]", "time.end=3000", "initial.roll_deg=5"]))
    assert librating.warnings == []
    assert 500.0 < librating.figures["energy_scale"] < 2000.0, librating.figures
    assert librating.figures["energy_residual_max"] < 1e-4 * librating.figures["energy_scale"]
    still = simulate(load_scene(CASE2, ["climbers=[]", "time.end=500"]))
    assert still.warnings == [] and still.figures["energy_scale"] < 1e-3, still.figures


def test_ksponly_on_the_slack_scene_is_warned():
    """A 10 m/s climber started abruptly after 5 s, where the tether goes slack: one linear solve
    a step leaves a residual of 1.8e3 (11 times the one it started from) in the step after the
    start; over 1,100 s that run ends at 33 deg of libration where Newton gives 134 deg."""
    scene = load_scene(CASE2, ["climbers.0.speed=10", "climbers.0.delay=5", "time.end=20"])
    result = simulate(scene, options={"snes_type": "ksponly"})
    (warning,) = [w for w in result.warnings if "ksponly" in w]
    assert "t = 6 s" in warning and "-snes_type newtonls" in warning, warning
    quiet = simulate(load_scene(CASE2, ["time.end=200"]), options={"snes_type": "ksponly"})
    assert quiet.warnings == []                                   # the smooth climb: solved in one


@pytest.mark.slow
@pytest.mark.mpi
def test_newton_stopped_by_step_size_with_its_residual_untouched_fails_on_both_ranks(tmp_path):
    """-pc_type mg -ksp_type gmres: the preconditioner returns zero at these steps (KSP
    CONVERGED_ATOL at 0 iterations), every Newton update is zero and SNES reports convergence by
    step size (CONVERGED_SNORM_RELATIVE) with the residual where it started, 4.4e-4, 4e6 times the
    tolerance.  Each such step is rejected and retried shorter; at time.dt = 10 s every halving
    fails the same way (mg solves only below ~4 ms), and the run ends with exit 3 and one line."""
    done = run_program(
        CASE2, "-o", tmp_path / "run", "--quiet", "climbers=[]", "tether.elements=1000", "time.end=10",
        "time.dt=10", "time.output=10", "-pc_type", "mg", "-ksp_type", "gmres", ranks=2)
    assert done.returncode == 3, done.stderr[-3000:]
    (error,) = our_errors(done.stderr, 2)
    assert "CONVERGED_SNORM_RELATIVE" in error and "(10 halvings)" in error and "PC mg" in error, error


def test_a_falling_tether_under_uniform_gravity_is_not_warned():
    """Nothing fixed under uniform gravity: the whole system falls (990 kJ of kinetic energy in
    30 s), which the user sees; its kinetic energy is in the scale there (no orbit to take out),
    so backward Euler's 3.3 kJ lag of the fall is 0.3 % of it, not a false alarm against the ~0 J
    of motion about the centre of mass."""
    from tts_petsc import scene_from_dict
    from scenes import SWING
    scene = scene_from_dict(dict(SWING, main={"mass": 10.0}, initial={"state": "unstretched"},
                                 tether={"length": 1000.0, "elements": 20}, petsc={"ts_type": "beuler"},
                                 time={"end": 30.0, "dt": 0.1, "output": 0.5}))
    result = simulate(scene)
    assert 9e5 < result.figures["energy_scale"] < 1.1e6, result.figures
    assert not energy_warnings(result), result.warnings
