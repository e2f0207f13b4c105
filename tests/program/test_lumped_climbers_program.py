"""Climbers at the lumped-mass level through the program: a lumped Case 2 writes the datasets the
implicit level writes (the climber's drive force, material coordinate, adjacent tensions among
them); ``-ts_type rk`` takes classical RK4 steps, which agree with the kick-drift-kick ones; a
``-ts_rk_type`` other than 4 is refused with one line, exit 2; a run stopped and continued from
its checkpoint gives the uninterrupted run."""
import h5py
import numpy as np

from tts_petsc import load_scene, simulate
from tts_petsc.driver import Simulation

from commands import REPO, checked, one_error_line, program, run_program
from files import dataset_differences, datasets as datasets_of

CASE2 = REPO / "runs" / "paper" / "case2_up.toml"
SHORT = ["time.end=20", "climbers.0.distance=60"]


def datasets(path):
    names = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, item: names.setdefault(name, getattr(item, "shape", None)))
    return names


def test_lumped_case2_writes_the_implicit_datasets(tmp_path):
    for mass in ("consistent", "lumped"):
        checked(program(CASE2, "-o", tmp_path / mass, *SHORT, f"tether.mass={mass}"))
    implicit, explicit = (datasets(tmp_path / m / "result.h5") for m in ("consistent", "lumped"))
    assert explicit == implicit
    with h5py.File(tmp_path / "lumped" / "result.h5") as f:
        force = f["climbers/drive_force"][:]
        coordinate = f["climbers/material_coordinate"][:]
    assert np.all(np.abs(force) > 1.0)                              # the drive force, not a leftover 0
    assert np.allclose(coordinate[:, 0], 9900.0 - np.arange(len(coordinate)) * 5.0)    # on its path


def test_ts_type_rk_takes_rk4_steps_that_agree_with_kick_drift_kick():
    scene = load_scene(CASE2, SHORT + ["tether.mass=lumped", "tether.elements=8"])
    sim = Simulation(scene, options={"ts_type": "rk"})
    assert sim.stepper.context.chain.scheme == "rk4"
    rk4 = sim.run(progress=False)
    verlet = simulate(scene)
    assert verlet.status == rk4.status == "completed"
    for key in ("climbers/position_orbital", "satellites/position_orbital"):
        assert np.abs(rk4.series[key] - verlet.series[key]).max() < 1e-4
    # The drive force carries the tether's axial oscillation (~0.02 N here), whose phase the
    # kick-drift-kick steps get to (h omega)^2 / 24 ~ 1 % at h omega = 0.5: measured 1.1e-3 N.
    assert np.abs(rk4.drive_force - verlet.drive_force).max() < 5e-3


def test_another_rk_type_is_refused(tmp_path):
    line = one_error_line(run_program(CASE2, "-o", tmp_path / "out", *SHORT, "tether.mass=lumped", "-ts_type", "rk",
                                      "-ts_rk_type", "3bs"))
    assert "-ts_rk_type 3bs" in line and "classical RK4" in line


def test_error_controlled_steps_stay_refused_with_climbers(tmp_path):
    line = one_error_line(run_program(CASE2, "-o", tmp_path / "out", *SHORT, "tether.mass=lumped", "time.tolerance=0.01"))
    assert "time.tolerance = 0.01" in line and "tether.mass = \"lumped\"" in line


def test_a_restarted_lumped_climber_run_continues_as_the_run_does(tmp_path):
    """A lumped run with a climber, stopped at 1,500 s and continued from its checkpoint, gives the
    uninterrupted run to the round-off the restart brings: it sets each node's reference position
    anew from the state in inertial axes (~1e-16 of the 6.6e6 m orbit radius, ~1e-9 m), which is
    ~1.5e-7 N of tension at E A / l = 144 N/m (measured 4.6e-7 N of the drive force's 0.6 N).
    Each output interval starts from the forces of its state, as a restart does; had the run kept
    the last kick's forces (taken at the half-step velocity), the restart would differ by one
    kick's O(h) change of the climber's mass-flow force (measured 3.9e-5 N)."""
    scene = REPO / "runs" / "paper" / "discretization_10.toml"
    base = ["tether.mass=lumped", "climbers.0.start=6500", "climbers.0.distance=3000", "time.output=20"]
    checked(program(scene, "-o", tmp_path / "whole", *base, "time.end=3000", "--quiet"))
    checked(program(scene, "-o", tmp_path / "parts", *base, "time.end=1500", "--quiet", "--checkpoint-every", "0"))
    checked(program("--restart", tmp_path / "parts", "time.end=3000", "--quiet"))
    whole, attrs = datasets_of(tmp_path / "whole" / "result.h5")
    parts, attrs_parts = datasets_of(tmp_path / "parts" / "result.h5")
    assert attrs["status"] == attrs_parts["status"] == "completed"
    assert len(whole["remesh/time"]) >= 2                  # through divides and merges, before and after
    failures = dataset_differences(whole, parts, {"solver/wall_time", "heartbeat"}, 1e-5)
    assert not failures, "restarted vs uninterrupted:\n" + "\n".join(failures)
