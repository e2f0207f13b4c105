"""The plain Lagrangian element (tts_petsc/physics/kernels/lagrangian.py: an element whose nodes have
no moving material point, w = dw/dt = 0) against the general ALE element kernel
(kernels/element.py: element_terms): its rows f and Jacobians Jq, Jv, M on random states with w = 0
at both nodes, for every gravity model, both strain laws, damping on and off, taut and slack, a
frame rotating about any axis; the compiled residual and Jacobian of whole meshes against the numpy
oracle on such states; and whole runs of the condensed solve (the fast path in its Jacobian) against
the assembled solve (the general kernel)."""
import zlib

import numpy as np
import pytest

from oracle.problem import OracleSimulation, StepStandIn
from tts_petsc.driver import Simulation
from tts_petsc.layout import W_DOF
from tts_petsc.physics import gravity as models
from tts_petsc.physics.kernels import element as el
from tts_petsc.physics.kernels.lagrangian import is_lagrangian, lagrangian_terms
from scenes import SWING, make_scene

TOL = 1e-12
MU_EARTH, R_ORBIT = 3.986004418e14, 6.6e6
#: Inertia comparable with the elastic and gravity terms (strains ~1e-3): every term is resolved.
MU_L, EA = 2.0, 2.0e3
GRAVITY = {
    "uniform": (models.packed(models.MODELS["uniform"], (9.81,)), np.zeros(3)),
    "central": (models.packed(models.MODELS["central"], (MU_EARTH, R_ORBIT)), np.array([R_ORBIT, 0.0, 0.0])),
    # J2 with a pole off the frame's axis (an inclined orbit's pole in rotating axes)
    "j2": (models.packed(models.MODELS["j2"], (MU_EARTH, MU_EARTH / R_ORBIT, 1.08263e-3 * 6.378137e6 ** 2,
                                               0.0, np.sin(0.9), np.cos(0.9))), np.array([R_ORBIT, 0.0, 0.0])),
}


def row_error(A, B):
    """Largest |A - B| of each row (last axis) over the row's largest |B|, maximised."""
    scale = np.maximum(np.abs(B).max(axis=-1, keepdims=True), 1e-300)
    return float((np.abs(A - B) / scale).max())


def random_element(rng, slack):
    """(q, v, a, O_a) tuples of an element with w = dw/dt = 0: strain ~ +-1e-3 (slack: negative)."""
    l = rng.uniform(5.0, 200.0)
    xa = rng.normal(scale=10.0, size=3)
    d = rng.normal(size=3)
    d *= l * (1.0 + (-1.0 if slack else 1.0) * rng.uniform(1e-4, 2e-3)) / np.linalg.norm(d)
    pa = rng.uniform(0.0, 1e4)
    q = tuple(np.concatenate([xa, xa + d, [pa, pa + l]]).tolist())
    v = tuple(rng.normal(scale=2.0, size=6).tolist()) + (0.0, 0.0)
    a = tuple(rng.normal(scale=0.1, size=6).tolist()) + (0.0, 0.0)
    return q, v, a, tuple(rng.normal(scale=1e3, size=3).tolist())


def terms(kernel, element, params):
    """(f, Jq, Jv, M) of one element, 8 and 8 x 8 arrays, from ``kernel`` ("general" or "lagrangian")."""
    f, Jq, Jv, M = np.full((1, 8), np.nan), np.full((1, 8, 8), np.nan), np.full((1, 8, 8), np.nan), \
        np.full((1, 8, 8), np.nan)
    W = el.cross_matrix(params)
    if kernel == "general":
        el.element_terms(*element, params, W, True, f, Jq, Jv, M, 0, np.empty((8, 12)), np.empty((4, 4)))
    else:
        lagrangian_terms(*element, params, W, True, f, Jq, Jv, M, 0, np.empty((4, 4)))
    return f[0], Jq[0], Jv[0], M[0]


@pytest.mark.parametrize("law", ["green", "engineering"])
@pytest.mark.parametrize("gravity", sorted(GRAVITY))
@pytest.mark.parametrize("eta", [0.0, 0.3])
def test_lagrangian_element_equals_the_general_kernel(gravity, law, eta):
    rng = np.random.default_rng(zlib.crc32(f"{gravity} {law} {eta}".encode()))
    packed, origin = GRAVITY[gravity]
    omega = rng.normal(scale=1e-2, size=3)           # any axis: the formulas do not assume z
    params = el.element_params(MU_L, EA, eta, 3, packed, frame_origin=origin, omega=omega, strain=law)
    no_inertia = el.element_params(0.0, EA, eta, 3, packed, frame_origin=origin, omega=omega, strain=law)
    resolved = 0
    for n in range(40):
        element = random_element(rng, slack=n % 4 == 0)
        assert is_lagrangian(element[1], element[2])
        general = terms("general", element, params)
        fast = terms("lagrangian", element, params)
        for name, A, B in zip(("f", "Jq", "Jv", "M"), fast, general):
            assert np.isfinite(A).all(), name                  # every entry written
            assert row_error(A, B) < TOL, (name, n, row_error(A, B))
        # The comparison resolves the inertia (the part of the general kernel the fast path
        # replaces): without it, the rows differ by far more than the tolerance.
        bare = terms("general", element, no_inertia)
        resolved += row_error(bare[0], general[0]) > 1e3 * TOL and row_error(bare[1], general[1]) > 1e3 * TOL \
            and row_error(bare[2], general[2]) > 1e3 * TOL
    assert resolved == 40


def test_an_element_with_a_moving_material_point_is_not_lagrangian():
    q, v, a, _ = random_element(np.random.default_rng(3), slack=False)
    assert is_lagrangian(v, a)
    assert not is_lagrangian(v[:7] + (0.5,), a)
    assert not is_lagrangian(v[:6] + (-1e-300, 0.0), a)
    assert not is_lagrangian(v, a[:6] + (0.0, 1e-3))


# -- whole meshes: the compiled residual and Jacobian against the numpy oracle -----------------------
CLIMB = {"mass": 100.0, "start": 5500.0, "direction": "up", "speed": 1.0, "distance": 400.0}
MESHES = {
    "fixed_top_damped_engineering": dict(SWING, name="swing", climbers=[],
                                         tether={"length": 1000.0, "elements": 6, "damping": 0.4,
                                                 "strain": "engineering"},
                                         initial={"state": "unstretched", "roll_deg": 60.0}),
    "central_climber": dict(tether={"elements": 5}, climbers=[CLIMB]),
    "j2_inclined": dict(gravity={"model": "j2"}, orbit={"inclination_deg": 51.6}, tether={"elements": 4},
                        climbers=[]),
}


@pytest.mark.parametrize("name", sorted(MESHES))
def test_compiled_passes_equal_the_oracle_where_nodes_do_not_move_in_the_material(name):
    """Random displacements, velocities, multipliers and rates; w as the scene has it (0 at the
    normal nodes, so their elements take the fast path; the climber's elements the general one)."""
    scene = make_scene(**MESHES[name])
    ref, fast = OracleSimulation(scene), Simulation(scene)
    mesh = fast.mesh
    rng = np.random.default_rng(len(name))
    state = mesh.gather(fast.U)
    n = len(state)
    state[:, 0:6] += rng.normal(scale=1e-2, size=(n, 6))
    state[:, 8] = rng.normal(scale=10.0, size=n)
    assert (state[:, W_DOF] == 0.0).sum() >= n - 1
    rate = rng.normal(scale=1.0, size=state.shape)
    U, Ud = fast.U.duplicate(), fast.U.duplicate()
    mesh.scatter(state, U)
    mesh.scatter(rate, Ud)
    t, h = 37.0, 1.0
    ts = StepStandIn(t - h, h)
    F, J = {}, {}
    for kernels, sim in (("numpy", ref), ("compiled", fast)):
        Fk = U.duplicate()
        sim.problem.ifunction(ts, t, U, Ud, Fk)
        F[kernels] = mesh.gather(Fk)
        Jk = sim.problem.create_jacobian()
        sim.problem.ijacobian(ts, t, U, Ud, 2.5, Jk, Jk)
        J[kernels] = Jk
    scale = np.maximum(np.abs(F["numpy"]).max(axis=0), 1e-300)        # per dof kind
    assert (np.abs(F["compiled"] - F["numpy"]) / scale).max() < TOL
    # The condensed Jacobian pass (the fast path) solves as the oracle's assembled Jacobian does.
    from petsc4py import PETSc
    from tts_petsc.condensed import CondensedSolve
    b = U.duplicate()
    b.setArray(rng.normal(size=U.getSize()))
    ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.setOperators(J["numpy"])
    x_ref, x = b.duplicate(), b.duplicate()
    ksp.solve(b, x_ref)
    condensed = CondensedSolve(fast.problem._assembly, prefix="test_lagrangian_")
    condensed.ijacobian(ts, t, U, Ud, 2.5, condensed.operator, condensed.operator)
    condensed.solve(b, x)
    ref_x, got = x_ref.getArray().reshape(-1, 9), x.getArray().reshape(-1, 9)
    for kind in (slice(0, 3), slice(3, 6), slice(6, 7), slice(7, 8), slice(8, 9)):
        assert np.abs(got[:, kind] - ref_x[:, kind]).max() <= 1e-10 * max(np.abs(ref_x[:, kind]).max(), 1e-300)
    for obj in (ksp, b, x_ref, x, U, Ud, *J.values()):
        obj.destroy()
    condensed.destroy()


# -- whole runs: the condensed solve (fast path) against the assembled one (general kernel) ---------
def _final(scene, solve):
    sim = Simulation(scene, options={"tts_linear_solve": solve})
    result = sim.run(None, progress=False)
    assert result.status == "completed"
    assert sim.options["tts_linear_solve"] == solve
    return sim.rotating_state()


@pytest.mark.parametrize("scene", [
    lambda: make_scene(**dict(MESHES["fixed_top_damped_engineering"], time={"end": 0.5, "dt": 0.01})),
    lambda: make_scene(tether={"elements": 8}, climbers=[CLIMB], time={"end": 30.0}),
], ids=["fixed_top_damped_engineering", "central_climber"])
def test_runs_with_the_fast_path_agree_with_the_general_kernel(scene):
    """Final states to 1e-10 of each kind's largest value (X, V, p, w, lambda)."""
    a, c = _final(scene(), "assembled"), _final(scene(), "condensed")
    a, c = a.reshape(-1, 9), c.reshape(-1, 9)
    for kind in (slice(0, 3), slice(3, 6), slice(6, 7), slice(7, 8), slice(8, 9)):
        assert np.abs(c[:, kind] - a[:, kind]).max() <= 1e-10 * max(np.abs(a[:, kind]).max(), 1e-300)
