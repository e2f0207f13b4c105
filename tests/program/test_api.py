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
            "tts_petsc.run_state, tts_petsc.hooks, tts_petsc.result, tts_petsc.scene, tts_petsc.physics.frame\n"
            "try:\n    import tts_petsc.mesh\nexcept ImportError:\n    print('mesh needs petsc')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "mesh needs petsc"     # the block really works


class MaxTension(Hook):
    """A user hook: the largest element tension at the output times, and the steps it saw."""

    def __init__(self):
        self.max_tension, self.steps = 0.0, 0

    def step(self, view):
        self.steps += 1

    def output(self, view, rows):
        if rows is not None:
            self.max_tension = max(self.max_tension, float(rows["tether/element_tension"].max()))


def test_user_hook_sees_what_result_h5_records(tmp_path):
    scene = load_scene(REPO / "runs/paper/discretization_10.toml", ["time.end=500", "time.output=10"])
    hook = MaxTension()
    seen = []
    result = simulate(scene, output_dir=tmp_path, hooks=[hook, lambda view, rows: seen.append(view.time)])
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
    data = dict(CASE2, gravity={"model": "j4"})
    with pytest.raises(SceneError, match=r"gravity.model = 'j4': must be one of 'central', 'uniform', 'j2'"):
        scene_from_dict(data)
    with pytest.raises(ValueError, match="unknown"):
        field_for(Gravity(model="j4"), Orbit())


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
    assert len(state.remesh_events) == 2 and state.nodal_state.shape == (state.nodes.count, 9)
    back = RunState.from_arrays(state.to_arrays())
    for name in ("time", "omega", "drive_work", "steps", "newton_iterations", "next_output",
                 "outputs", "energy_initial", "remesh_events"):
        assert getattr(back, name) == getattr(state, name), name
    np.testing.assert_array_equal(back.drive_left, state.drive_left)
    np.testing.assert_array_equal(back.nodal_state, state.nodal_state)
    np.testing.assert_array_equal(back.nodes.kind, state.nodes.kind)
    assert back.nodal_state[:, 6].tolist() == sorted(back.nodal_state[:, 6])        # tether order


class PoisonAt(Hook):
    """Puts a NaN into one velocity of ``sim`` once the given step is done (outputs written): the
    next step then starts from it, as from a step that diverged.  (The test sabotages the run it
    holds; a hook's view cannot.)"""

    def __init__(self, sim, step):
        self.sim, self.at = sim, step

    def after_step(self, view):
        if view.steps == self.at:
            self.sim.U.getArray()[3] = np.nan


def test_a_state_that_is_not_finite_stops_the_run():
    """With -snes_type ksponly SNES never checks its residual: a NaN state would be accepted and
    written; the run must stop with the time instead."""
    from tts_petsc.driver import Simulation
    sim = Simulation(make_scene(time={"end": 10.0}), options={"snes_type": "ksponly"})
    result = sim.run(None, progress=False, hooks=[PoisonAt(sim, 3)], raise_on_failure=False)
    assert result.status == "failed" and "not finite" in result.reason and "from t = 3 s" in result.reason
    assert np.all(np.isfinite(result.energy_total))


class Meddler(Hook):
    """A hook that tries to change the run through everything it is handed, and keeps what each
    try raised."""

    def __init__(self):
        self.refused = {}

    def _try(self, what, action):
        try:
            action()
        except (AttributeError, TypeError, ValueError) as error:
            self.refused.setdefault(what, type(error).__name__)
        else:
            self.refused.setdefault(what, None)

    def step(self, view):
        self._try("assign time", lambda: setattr(view, "time", 0.0))
        self._try("assign a new attribute", lambda: setattr(view, "pending_remesh", None))
        self._try("delete scene", lambda: delattr(view, "scene"))
        self._try("scene", lambda: setattr(view.scene.time, "dt", 5.0))
        self._try("step record", lambda: setattr(view.step, "end", 0.0))
        self._try("node masses", lambda: view.node_mass.__setitem__(0, 1e9))
        self._try("node list", lambda: view.nodes.material.__setitem__(1, 0.0))
        self._try("climber drive", lambda: view.step.substeps[0].drive.__setitem__((0, 0), 1e9))
        self._try("remesh events", lambda: view.remesh_events[0].__setitem__("time", 0.0) if view.remesh_events
                  else view.remesh_events.__setitem__(0, {}))

    def output(self, view, rows):
        self._try("nodal state", lambda: view.nodal_state().__setitem__((1, 0), 0.0))
        self._try("run state", lambda: view.run_state().nodal_state.__setitem__((1, 0), 0.0))
        if rows is not None:
            self._try("rows array", lambda: rows["tether/element_tension"].__setitem__(0, 0.0))
            self._try("rows mapping", lambda: rows.__setitem__("energy/total", 0.0))


def test_hooks_cannot_change_the_run():
    """Everything a hook is handed is read-only: the view's attributes cannot be assigned or
    deleted, its arrays (node masses, node list, the gathered state, the step's climber drive)
    and the output rows cannot be written to, the scene and the step record are frozen; a hook
    that tries everything leaves every number of the run as it is."""
    scene = load_scene(REPO / "runs/paper/discretization_10.toml", ["time.end=40", "time.output=10"])
    clean = simulate(scene)
    meddler = Meddler()
    meddled = simulate(scene, hooks=[meddler])
    assert all(refused is not None for refused in meddler.refused.values()), meddler.refused
    assert len(meddler.refused) == 13
    np.testing.assert_array_equal(meddled.times, clean.times)
    for name, series in clean.series.items():
        np.testing.assert_array_equal(meddled.series[name], series, err_msg=name)
    assert (meddled.steps, meddled.newton_iterations) == (clean.steps, clean.newton_iterations)


def test_a_hook_that_assigns_to_the_view_fails_loudly():
    """The old hooks' way of steering the run (``sim.pending_remesh = ...``) raises, naming the
    attribute, and the run ends with it."""
    class Steer(Hook):
        def step(self, view):
            view.pending_remesh = None

    scene = make_scene(time={"end": 3.0})
    with pytest.raises(AttributeError, match=r"RunView.pending_remesh cannot be assigned: hooks observe the run"):
        simulate(scene, hooks=[Steer()])

    def zero_tension(view, rows):
        if rows is not None:
            rows["tether/element_tension"][0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        simulate(scene, hooks=[zero_tension])


def test_step_records_tile_the_run_and_add_up_to_its_counters():
    """Each step's record (``view.step``) starts where the last one ended, its sub-steps tile it,
    and the records add up to the run's counters; fixed steps propose no next length."""
    records = []

    class Records(Hook):
        def step(self, view):
            records.append(view.step)

    result = simulate(make_scene(time={"end": 5.0}), hooks=[Records()])
    assert [r.start for r in records] == [0.0] + [r.end for r in records[:-1]]
    assert records[-1].end == 5.0 and all(r.length == 1.0 for r in records)
    assert all(r.substeps[0].start == r.start and r.substeps[-1].end == r.end for r in records)
    assert sum(r.newton_iterations for r in records) == result.newton_iterations > 0
    assert sum(r.linear_iterations for r in records) == result.linear_iterations
    assert all(r.next_dt is None and r.reason.startswith("CONVERGED") for r in records)
