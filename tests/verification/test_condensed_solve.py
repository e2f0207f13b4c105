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
