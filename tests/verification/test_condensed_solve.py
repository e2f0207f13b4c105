"""The condensed Newton solve (tts_petsc/condensed.py) against the assembled LU solve of the same
Newton system: random states, rates, shifts and right-hand sides, free and prescribed bodies,
climbers, one and several elements; and whole runs with either solve."""
import numpy as np
import pytest
from petsc4py import PETSc

from tts_petsc.condensed import CondensedSolve
from tts_petsc.driver import Simulation
from scenes import SWING, make_scene


def _perturbed(sim, rng):
    u = sim.U.getArray().copy().reshape(-1, 9)
    u[:, 0:3] += rng.normal(scale=1e-3, size=(len(u), 3))
    u[:, 3:6] += rng.normal(scale=0.1, size=(len(u), 3))
    u[:, 8] = rng.normal(scale=10.0, size=len(u))
    return u.ravel()


def _solves(sim, seed, shift):
    """(assembled LU solution, condensed solution) of J x = b for a random state and b."""
    rng = np.random.default_rng(seed)
    U, Ud, b = sim.U.duplicate(), sim.U.duplicate(), sim.U.duplicate()
    U.setArray(_perturbed(sim, rng))
    Ud.setArray(rng.normal(scale=1.0, size=U.getSize()))
    b.setArray(rng.normal(size=U.getSize()) * np.tile([1e-3] * 3 + [1e-2] * 3 + [1e-3, 1e-3, 10.0], U.getSize() // 9))
    t = 37.0
    J = sim.problem.create_jacobian()
    sim.problem.ijacobian(None, t, U, Ud, shift, J, J)
    ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.setOperators(J)
    x_full = b.duplicate()
    ksp.solve(b, x_full)
    condensed = CondensedSolve(sim.problem._assembly, prefix="test_condensed_")
    condensed.ijacobian(None, t, U, Ud, shift, condensed.operator, condensed.operator)
    x = b.duplicate()
    condensed.solve(b, x)
    out = x_full.getArray().copy(), x.getArray().copy()
    for obj in (ksp, J, U, Ud, b, x_full, x):
        obj.destroy()
    condensed.destroy()
    return out


def _relative(a, b):
    """Error of b against a per dof kind (X, V, p, w, lambda), relative to a's largest entry of that kind."""
    a, b = a.reshape(-1, 9), b.reshape(-1, 9)
    kinds = (slice(0, 3), slice(3, 6), slice(6, 7), slice(7, 8), slice(8, 9))
    return max(np.abs(b[:, k] - a[:, k]).max() / max(np.abs(a[:, k]).max(), 1e-300) for k in kinds)


def _swing(elements):
    """The hanging tether of scenes.SWING (a fixed main body, uniform gravity), pulled aside."""
    return make_scene(**dict(SWING, name="swing", climbers=[], tether={"length": 1000.0, "elements": elements},
                             initial={"state": "unstretched", "roll_deg": 60.0}))


SCENES = {
    "climber_2el": lambda: make_scene(),
    "free_1el": lambda: make_scene(tether={"elements": 1}, climbers=[]),
    "climbers_damped": lambda: make_scene(tether={"elements": 3, "damping": 0.3}, climbers=[
        {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 5000.0},
        {"mass": 50.0, "start": 3000.0, "direction": "up", "speed": 2.0, "distance": 2000.0}]),
    "fixed_top_12el": lambda: _swing(12),
    "fixed_top_1el": lambda: _swing(1),
}


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("shift", [2.5, 150.0])
def test_condensed_equals_assembled_lu(name, shift):
    """Each kind of dof to 1e-11 of its largest value (measured 1e-16 to 4e-12: d_V = shift d_X - b_X
    cancels where the masses are large and the shift too, 3.7e-12 for one element of 1000 kg end
    masses at shift 150 = BDF2 at dt = 0.01 s)."""
    sim = Simulation(SCENES[name]())
    for seed in (1, 2):
        full, condensed = _solves(sim, seed, shift)
        assert _relative(full, condensed) < 1e-11, _relative(full, condensed)


# -- which solve a run uses, and whole runs with either ----------------------------------------------
from tts_petsc.options import CONDENSED_MIN_ELEMENTS, OptionsError  # noqa: E402


def _run(scene, **options):
    sim = Simulation(scene, options=options)
    result = sim.run(None, progress=False)
    assert result.status == "completed"
    return sim, sim.rotating_state()


@pytest.mark.parametrize("options, solve", [
    ({}, "condensed"),
    ({"elements": 20}, "assembled"),                         # below CONDENSED_MIN_ELEMENTS
    ({"elements": 20, "tts_linear_solve": "condensed"}, "condensed"),
    ({"tts_linear_solve": "assembled"}, "assembled"),
    ({"pc_type": "ilu", "ksp_type": "gmres", "ksp_rtol": "1e-14"}, "assembled"),     # the user's solver
    ({"pc_factor_mat_ordering_type": "nd"}, "assembled"),                           # options of the outer LU
    ({"snes_test_jacobian": None}, "assembled"),
    ({"condensed_pc_factor_mat_ordering_type": "rcm"}, "condensed"),                # the inner solver's
    ({"condensed_pc_type": "redundant", "condensed_redundant_pc_type": "lu"}, "condensed"),   # and its sub-solver's
])
def test_the_solve_a_run_uses(options, solve):
    options = dict(options)
    scene = make_scene(time={"end": 2.0}, climbers=[], tether={"elements": options.pop("elements", CONDENSED_MIN_ELEMENTS)})
    sim = Simulation(scene, options={k: (True if v is None else v) for k, v in options.items()})
    assert sim.options["tts_linear_solve"] == solve
    pc = sim.ts.getSNES().getKSP().getPC()
    assert (pc.getType() == "python") == (solve == "condensed")


@pytest.mark.parametrize("options, message", [
    ({"tts_linear_solve": "condense"}, r"-tts_linear_solve condense: must be condensed or assembled \(did you mean 'condensed'\?\)"),
    ({"tts_linear_solve": "condensed", "pc_type": "ilu"}, r"-tts_linear_solve condensed: .*-pc_type asks for the assembled"),
    ({"tts_linear_solv": "assembled"}, r"tts_linear_solv assembled: no solver object read this option "
                                       r"\(did you mean -tts_linear_solve\?\)"),
    ({"condensed_pc_typo": "lu"}, r"condensed_pc_typo lu: no solver object read this option \(did you mean "
                                  r"-condensed_pc_type\?\); solvers in use: TS beuler, SNES newtonls, KSP preonly, "
                                  r"PC python \(the condensed solve: KSP preonly, PC lu\)"),
])
def test_bad_linear_solve_options_are_refused(options, message):
    scene = make_scene(time={"end": 2.0}, climbers=[], tether={"elements": CONDENSED_MIN_ELEMENTS})
    with pytest.raises(OptionsError, match=message):
        Simulation(scene, options=options)


def _close(a, b, tol):
    """Each kind of state (X, V, p, w, lambda) of b equals a's to tol of a's largest value."""
    return _relative(a.ravel(), b.ravel()) < tol


@pytest.mark.parametrize("scene", [
    lambda: make_scene(time={"end": 60.0}),                                        # a climber, free ends
    lambda: make_scene(**dict(SWING, name="swing", climbers=[], time={"end": 1.0, "dt": 0.01})),     # fixed top
    lambda: make_scene(time={"end": 450.0, "dt": 1.0}, tether={"elements": 10},    # merges at 435 s
                       remesh={"standard_length": 1000.0, "max_length": 1650.0, "min_length": 490.0}),
], ids=["climber", "fixed_top", "remesh"])
def test_runs_with_either_solve_agree(scene):
    """The same steps to the Newton tolerance: the final states' kinds of dofs to 1e-10 of their
    largest values (measured 1.5e-13 to 4.4e-13; -snes_atol 1e-10 on forces of ~1e0-1e4 N)."""
    assembled, a = _run(scene(), tts_linear_solve="assembled")
    condensed, c = _run(scene(), tts_linear_solve="condensed")
    assert condensed.options["tts_linear_solve"] == "condensed"
    assert a.shape == c.shape
    assert _close(a, c, 1e-10), _relative(a.ravel(), c.ravel())
    kinds = [e["kind"] for e in condensed.state.remesh_events]
    assert kinds == [e["kind"] for e in assembled.state.remesh_events]
    assert bool(kinds) == (condensed.scene.remesh is not None)       # the remesh case rebuilt its mesh


@pytest.mark.parametrize("stem", ["case2_up", "three_climbers_up", "discretization_20", "tau_0.3"])
def test_paper_scenes_match_regression_files_with_the_condensed_solve(stem):
    """The regression files (made with the assembled solve) hold for the condensed solve, forced on
    these small meshes (the default picks the assembled solve below options.CONDENSED_MIN_ELEMENTS)."""
    import test_regression
    path = next(p for p in test_regression.make_regression.scenes() if p.stem == stem)
    assert test_regression.mismatches(path, {"tts_linear_solve": "condensed"}) == []


LEAK_PROBE = r"""
import gc, sys
sys.path[:0] = [sys.argv[1]]
from scenes import SWING, make_scene
from tts_petsc import condensed
from tts_petsc.driver import Simulation
scene = make_scene(**dict(SWING, name="swing", climbers=[], tether={"length": 1000.0, "elements": int(sys.argv[2])},
                          initial={"state": "unstretched", "roll_deg": 60.0}, time={"end": 0.1, "dt": 0.05}))
closed, destroyed, kept = Simulation(scene), Simulation(scene), Simulation(scene)
assert condensed.solve_of(closed.ts.getSNES().getKSP().getPC()) is not None, "not the condensed solve"
for sim in (closed, destroyed, kept):
    sim.run(progress=False)
destroyed.ts.destroy()
def alive():
    gc.collect()
    return sum(isinstance(o, condensed.CondensedPC) for o in gc.get_objects())
before = alive()
closed.close()
print("condensed solves alive:", before, "then", alive(), flush=True)
"""


def test_a_runs_condensed_solve_is_freed_with_it_and_the_process_exits_cleanly(tmp_path):
    """petsc4py 3.18 keeps a Python PC's context alive when its TS is destroyed, and one alive at
    exit crashes the interpreter: a closed run frees its condensed solve, and one still open at
    exit, or whose TS was destroyed directly, is freed before PETSc's finalisation (the process
    exits 0, no segmentation fault)."""
    from commands import HELPERS, run, script
    probe = tmp_path / "leak_probe.py"
    probe.write_text(LEAK_PROBE)
    done = run(script(probe, HELPERS, CONDENSED_MIN_ELEMENTS))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "condensed solves alive: 3 then 2" in done.stdout
    assert "PETSC ERROR" not in done.stderr
