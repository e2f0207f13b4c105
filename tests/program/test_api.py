"""The Python API (README "Python API"): public names, user hooks, per-run options, failed
results, the run state, and the vocabulary that needs no PETSc."""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

import tts_petsc
from tts_petsc import Hook, RunState, load_scene, scene_from_dict, simulate
from tts_petsc.physics.gravity import field_for
from tts_petsc.scene import Gravity, Orbit, SceneError
from commands import REPO
from scenes import CASE2, make_scene


def test_public_names_are_listed_and_documented():
    assert {"load_scene", "simulate", "Result", "Hook", "RunState", "SceneError"} <= set(dir(tts_petsc))
    for name in tts_petsc.__all__:
        assert getattr(tts_petsc, name).__doc__ or name == "__version__", name


def test_vocabulary_imports_without_petsc():
    """layout, initial, remesh, diagnostics, the run state, hooks and scenes import with petsc4py
    made unimportable (a None entry in sys.modules makes `import petsc4py` raise)."""
    code = ("import sys; sys.modules['petsc4py'] = None; sys.modules['mpi4py'] = None\n"
            "import tts_petsc.layout, tts_petsc.initial, tts_petsc.remesh, tts_petsc.diagnostics, "
            "tts_petsc.run_state, tts_petsc.monitors, tts_petsc.result, tts_petsc.scene, tts_petsc.physics.frame\n"
            "try:\n    import tts_petsc.mesh\nexcept ImportError:\n    print('mesh needs petsc')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "mesh needs petsc"     # the block really works


class MaxTension(Hook):
    """A user hook: the largest element tension at the output times, and the steps it saw."""

    def __init__(self):
        self.max_tension, self.steps = 0.0, 0

    def step(self, sim):
        self.steps += 1

    def output(self, sim, frame):
        if frame is not None:
            self.max_tension = max(self.max_tension, float(frame["tether/element_tension"].max()))


def test_user_hook_sees_what_result_h5_records(tmp_path):
    scene = load_scene(REPO / "runs/paper/discretization_10.toml", ["time.end=500", "time.output=10"])
    hook = MaxTension()
    seen = []
    result = simulate(scene, output_dir=tmp_path, hooks=[hook, lambda sim, frame: seen.append(sim.state.time)])
    assert result.status == "completed" and result.remesh_events        # a merge at 435 s
    with h5py.File(tmp_path / "result.h5", "r") as h5:
        assert hook.max_tension == pytest.approx(h5["tether/element_tension"][()].max(), rel=1e-15)
        np.testing.assert_array_equal(seen, h5["time"][()])
        np.testing.assert_array_equal(result.times, h5["time"][()])
        np.testing.assert_array_equal(result.alpha, h5["libration/alpha"][()])
        np.testing.assert_array_equal(result.drive_force, h5["climbers/drive_force"][()])
        assert result.figures["tension_max"] == pytest.approx(hook.max_tension, rel=1e-15)
        assert h5.attrs["status"] == "completed"
    assert hook.steps == result.steps == 500
    with h5py.File(tmp_path / "tether.h5", "r") as h5:
        assert "git_revision" in h5.attrs and json.loads(h5.attrs["scene"])["name"] == "discretization_10"


def test_options_reach_only_their_run(tmp_path):
    from petsc4py import PETSc
    scene = make_scene(time={"end": 3.0}, petsc={"ts_type": "bdf", "ts_bdf_order": 2})
    simulate(scene, output_dir=tmp_path / "a", options={"ts_type": "theta", "ts_theta_theta": 0.6})
    simulate(scene, output_dir=tmp_path / "b")
    with h5py.File(tmp_path / "a" / "result.h5", "r") as a, h5py.File(tmp_path / "b" / "result.h5", "r") as b:
        assert json.loads(a.attrs["petsc_options"])["ts_type"] == "theta"
        assert json.loads(b.attrs["petsc_options"])["ts_type"] == "bdf"
        assert "ts_theta_theta" not in json.loads(b.attrs["petsc_options"])
    assert not PETSc.Options().hasName("ts_theta_theta")


def test_failure_can_come_back_as_a_result():
    """One Newton iteration cannot meet -snes_atol 1e-10 on the first step of Case 2."""
    scene = make_scene(time={"end": 5.0})
    result = simulate(scene, options={"snes_max_it": 1}, raise_on_failure=False)
    assert result.status == "failed" and not result.ok
    assert "DIVERGED_MAX_IT" in result.reason and "t = 0 s" in result.reason
    with pytest.raises(tts_petsc.SolverError):
        simulate(scene, options={"snes_max_it": 1})


def test_unknown_gravity_model_is_refused_everywhere():
    data = dict(CASE2, gravity={"model": "j2"})
    with pytest.raises(SceneError, match=r"gravity.model = 'j2': must be one of 'central', 'uniform'"):
        scene_from_dict(data)
    with pytest.raises(ValueError, match="unknown"):
        field_for(Gravity(model="j2"), Orbit())


def test_fixed_body_needs_no_mass():
    data = dict(CASE2, main={"fixed": True})
    assert scene_from_dict(data).main.mass is None
    with pytest.raises(SceneError, match="main.mass: missing; required unless main.fixed = true"):
        scene_from_dict(dict(CASE2, main={}))


def test_run_state_round_trip_after_remeshing():
    from tts_petsc.driver import Simulation
    scene = load_scene(REPO / "runs/paper/cruise_4.toml", ["time.end=600", "time.output=20"])
    sim = Simulation(scene)
    sim.run(None, progress=False)
    state = sim.run_state()
    assert len(state.remesh_events) == 2 and state.state.shape == (state.nodes.count, 9)
    back = RunState.from_arrays(state.to_arrays())
    for name in ("time", "omega", "drive_work", "steps", "newton_iterations", "next_output",
                 "outputs", "energy_initial", "remesh_events"):
        assert getattr(back, name) == getattr(state, name), name
    np.testing.assert_array_equal(back.drive_left, state.drive_left)
    np.testing.assert_array_equal(back.state, state.state)
    np.testing.assert_array_equal(back.nodes.kind, state.nodes.kind)
    assert back.state[:, 6].tolist() == sorted(back.state[:, 6])        # tether order


class PoisonAt(Hook):
    """Puts a NaN into one velocity once the given step is done (outputs written): the next step
    then starts from it, as from a step that diverged."""

    def __init__(self, step):
        self.at = step

    def after_step(self, sim):
        if sim.state.steps == self.at:
            sim.U.getArray()[3] = np.nan


def test_a_state_that_is_not_finite_stops_the_run():
    """With -snes_type ksponly SNES never checks its residual: a NaN state would be accepted and
    written; the run must stop with the time instead."""
    scene = make_scene(time={"end": 10.0})
    result = simulate(scene, options={"snes_type": "ksponly"}, hooks=[PoisonAt(3)], raise_on_failure=False)
    assert result.status == "failed" and "not finite" in result.reason and "from t = 3 s" in result.reason
    assert np.all(np.isfinite(result.energy_total))
