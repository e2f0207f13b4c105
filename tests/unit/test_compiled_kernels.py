"""The compiled fused element pass (tts_petsc.physics.kernels.element) against the numpy oracle.

Forces against oracle/element.py plus the rotating-frame terms; Jacobians against the complex-step
Jacobian of the oracle's velocity-dependent part (exact to round-off) plus the analytic elastic
and gravity Hessians of oracle/element.py, i.e. what OracleProblem.ijacobian assembles.
Errors are measured per row, relative to the row's largest reference entry.
"""
import zlib

import numpy as np
import pytest

from oracle import element as el
from oracle.gravity import CentralField, UniformField
from oracle.problem import OracleSimulation
from tts_petsc.physics import gravity as models
from tts_petsc.physics.frame import RotatingFrame
from tts_petsc.physics.kernels import element as compiled
from tts_petsc.physics.kernels import gravity as compiled_gravity
from scenes import make_scene

MU_L, EA, NQ = 2.88e-3, 1.44e5, 3
MU_EARTH, R_ORBIT = 3.986004418e14, 6.6e6
TOL = 1e-12
#: The two models' packed parameters (code, parameters) for the compiled passes.
CENTRAL = models.packed(models.MODELS["central"], (MU_EARTH, R_ORBIT))
UNIFORM = models.packed(models.MODELS["uniform"], (9.81,))


def row_error(A, B):
    """Largest |A - B| of each row (last axis) over the row's largest |B|, maximised."""
    scale = np.maximum(np.abs(B).max(axis=-1, keepdims=True), 1e-300)
    return (np.abs(A - B) / scale).max()


class Reference:
    """The numpy element pass of TetherProblem, written from element.py and the shifted-motion
    formulas (physics/frame.py: shifted_motion, frame_forces, frame_hessian; TetherProblem.ijacobian)."""

    def __init__(self, eta, field, gravity_origin, omega, cdot, Oa, law="green"):
        self.eta, self.field, self.Oa, self.law = eta, field, Oa, law
        self.W = RotatingFrame(np.zeros(3), omega).cross_matrix()
        self.W2 = self.W @ self.W
        self.cdot = np.asarray(cdot, dtype=float)
        self.gravity_origin = (gravity_origin + Oa)[:, None, :]

    def shifted(self, q, v, a, Oa):
        """V - c = u + omega x x,  dV/dt - dc/dt = du/dt + 2 omega x u + omega x (omega x x)."""
        vs, acc = v.astype(np.result_type(q, v, a)), a.astype(np.result_type(q, v, a))
        for X in (slice(0, 3), slice(3, 6)):
            x, u = q[:, X] + Oa, v[:, X]
            vs[:, X] = u + x @ self.W.T
            acc[:, X] = a[:, X] + 2.0 * (u @ self.W.T) + x @ self.W2.T
        return vs, acc

    # Row-wise functions of x = [q, v] for complex-step differentiation (a and O_a are row args).
    def inertia(self, x, a, Oa):
        q, v = x[:, :8], x[:, 8:]
        return el.inertia(MU_L, q, *self.shifted(q, v, a, Oa))

    def damping(self, x, a, Oa):
        return el.damping_force(EA, self.eta, x[:, :8], x[:, 8:], self.law)

    def frame(self, x, a, Oa):
        """Forces of the fictitious potential rho A cdot . X (complex-safe)."""
        q = x[:, :8]
        l = q[:, 7] - q[:, 6]
        f = np.zeros(q.shape, dtype=q.dtype)
        f[:, 0:3] = f[:, 3:6] = (0.5 * MU_L * l)[:, None] * self.cdot
        pot = MU_L * ((0.5 * (q[:, 0:3] + q[:, 3:6]) + Oa) @ self.cdot)
        f[:, 6], f[:, 7] = -pot, pot
        return f

    def forces(self, q, v, a):
        x = np.concatenate([q, v], axis=1)
        f = self.inertia(x, a, self.Oa) + self.frame(x, a, self.Oa) + el.elastic(EA, q, False, self.law)[0]
        f += el.gravity(MU_L, self.field, q, NQ, self.gravity_origin, hessian=False)[1]
        if self.eta > 0.0:
            f += self.damping(x, a, self.Oa)
        return f

    def jacobian_parts(self, q, v, a):
        """Named parts of Jq and Jv; complex step for inertia, damping and the frame potential."""
        x = np.concatenate([q, v], axis=1)
        parts_q, parts_v = {}, {}
        for name, func in (("inertia", self.inertia), ("damping", self.damping), ("frame", self.frame)):
            if name == "damping" and self.eta == 0.0:
                continue
            d = el.complex_step_jacobian(func, x, a, self.Oa)
            parts_q[name], parts_v[name] = d[:, :, :8], d[:, :, 8:]
        parts_q["elastic"] = el.elastic(EA, q, law=self.law)[1]
        parts_q["gravity"] = el.gravity(MU_L, self.field, q, NQ, self.gravity_origin)[2]
        return parts_q, parts_v


def random_state(rng, ne=12):
    """Elements 10 m .. 2 km long, half of them slack, positions relative to node references O_a
    up to km from the frame origin, moving nodes (w, dw/dt != 0) on a random half of the nodes."""
    Oa = rng.normal(scale=3e3, size=(ne, 3))
    l = np.exp(rng.uniform(np.log(10.0), np.log(2e3), ne))
    direction = rng.normal(size=(ne, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    strain = rng.uniform(1e-5, 2e-3, ne) * np.where(np.arange(ne) % 2 == 0, 1.0, -1.0)
    xa = rng.normal(scale=1.0, size=(ne, 3))
    pa = rng.uniform(0.0, 1e4, ne)
    q = np.concatenate([xa, xa + (l * np.sqrt(1.0 + 2.0 * strain))[:, None] * direction,
                        pa[:, None], (pa + l)[:, None]], axis=1)
    moving = rng.uniform(size=(ne, 2)) < 0.5
    v = np.concatenate([rng.normal(scale=1.0, size=(ne, 6)), moving * rng.normal(scale=10.0, size=(ne, 2))], axis=1)
    a = np.concatenate([rng.normal(scale=0.1, size=(ne, 6)), moving * rng.normal(scale=0.5, size=(ne, 2))], axis=1)
    return q, v, a, Oa


FRAMES = {
    # frame origin on the orbit, rotating at the orbital rate: centripetal frame acceleration
    "accelerating": (np.array([R_ORBIT, 0.0, 0.0]), np.sqrt(MU_EARTH / R_ORBIT ** 3)),
    # rotating about its own origin: Coriolis and centrifugal terms, no frame acceleration
    "rotating": (np.zeros(3), 1.1e-3),
    "inertial": (np.zeros(3), 0.0),
}


@pytest.mark.parametrize("law", ["green", "engineering"])
@pytest.mark.parametrize("frame", sorted(FRAMES))
@pytest.mark.parametrize("gravity", ["central", "uniform"])
@pytest.mark.parametrize("eta", [0.0, 0.5])
def test_fused_terms_match_numpy_reference(frame, gravity, eta, law):
    rng = np.random.default_rng(zlib.crc32(f"{frame} {gravity} {eta}".encode()))
    q, v, a, Oa = random_state(rng)
    origin, omega = FRAMES[frame]
    cdot = np.cross([0.0, 0.0, omega], np.cross([0.0, 0.0, omega], origin))
    if gravity == "central":
        # positions relative to the Earth's centre: on the orbit even when the frame origin is 0
        field, go = CentralField(MU_EARTH, R_ORBIT), origin if origin.any() else np.array([R_ORBIT, 0.0, 0.0])
        params = compiled.element_params(MU_L, EA, eta, NQ, CENTRAL, frame_origin=go, omega=(0.0, 0.0, omega),
                                         frame_acceleration=cdot, strain=law)
    else:
        field, go = UniformField(9.81), origin
        params = compiled.element_params(MU_L, EA, eta, NQ, UNIFORM, frame_origin=go, omega=(0.0, 0.0, omega),
                                         frame_acceleration=cdot, strain=law)
    ref = Reference(eta, field, go, omega, cdot, Oa, law)
    eps = el.strain(q)
    assert (eps > 0).any() and (eps < 0).any()
    assert (np.abs(v[:, 6:8]) > 0).any() and (v[:, 6:8] == 0).any()

    f, Jq, Jv, M = compiled.fused_element_terms(q, v, a, Oa, params)
    f_ref = ref.forces(q, v, a)
    assert row_error(f, f_ref) < TOL
    parts_q, parts_v = ref.jacobian_parts(q, v, a)
    Jq_ref, Jv_ref = sum(parts_q.values()), sum(parts_v.values())
    assert row_error(Jq, Jq_ref) < TOL, row_error(Jq, Jq_ref)
    assert row_error(Jv, Jv_ref) < TOL, row_error(Jv, Jv_ref)
    np.testing.assert_allclose(M, el.mass_matrix(MU_L, q), rtol=1e-15, atol=0.0)
    np.testing.assert_array_equal(compiled.element_residual(q, v, a, Oa, params), f)

    # The comparison resolves every term: leaving any one out of the reference fails it by far.
    for name, part in parts_q.items():
        if np.abs(part).max() > 0.0:
            assert row_error(Jq, Jq_ref - part) > 1e3 * TOL, name
    for name, part in parts_v.items():
        if np.abs(part).max() > 0.0:
            assert row_error(Jv, Jv_ref - part) > 1e3 * TOL, name
    active = {"inertia", "elastic", "gravity"} | ({"damping"} if eta > 0 else set()) \
        | ({"frame"} if frame == "accelerating" else set())
    assert {name for name, part in parts_q.items() if np.abs(part).max() > 0.0} == active


@pytest.mark.parametrize("damping, slack, gravity, law", [(0.0, False, "central", "green"),
                                                           (0.5, True, "central", "green"),
                                                           (0.5, True, "uniform", "green"),
                                                           (0.5, True, "central", "engineering"),
                                                           (0.0, False, "uniform", "engineering")])
def test_fused_terms_match_tether_problem(damping, slack, gravity, law):
    """On a real scene's TetherProblem (rotating frame on the orbit, or uniform gravity): f equals
    element_forces, Jq and Jv the element part of ijacobian before its mask."""
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 9800.0,
               "profile": "start-stop"}                  # accelerating at t = 37 s
    changes = {"tether": {"damping": damping, "strain": law}, "climbers": [climber]}
    if gravity == "uniform":
        changes.update(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True})
    sim = OracleSimulation(make_scene(**changes))                                  # the oracle
    problem, mesh = sim.problem, sim.mesh
    rng = np.random.default_rng(5)
    u = sim.U.getArray().copy().reshape(-1, 9)
    u[:, 0:3] += rng.normal(scale=1e-3, size=(len(u), 3))
    u[:, 3:6] += rng.normal(scale=0.1, size=(len(u), 3))
    U, Ud = sim.U.duplicate(), sim.U.duplicate()
    U.setArray(u.ravel())
    Ud.setArray(rng.normal(scale=1.0, size=u.size))
    t = 37.0
    # As OracleProblem.ifunction gathers them; w and dw/dt on the climber's path.
    ul, udl = problem._local_arrays(U, Ud)
    q, v, a = problem.element_arrays(ul[mesh.cell_local_dofs], udl[mesh.cell_local_dofs])
    _, Pd, Pdd = problem.material_targets(t, 1.0)
    v[:, 6:8], a[:, 6:8] = Pd[mesh.cell_vertices], Pdd[mesh.cell_vertices]
    if slack:                                            # the shortest element 1e-3 shorter than l
        k = np.argmin(q[:, 7] - q[:, 6])
        d = q[k, 3:6] - q[k, 0:3]
        q[k, 3:6] = q[k, 0:3] + (1.0 - 1e-3) * (q[k, 7] - q[k, 6]) * d / np.linalg.norm(d)
    eps = el.strain(q)
    assert (eps < 0).any() == slack and (eps > 0).any()
    assert (v[:, 6:8] != 0).any() and (a[:, 6:8] != 0).any()      # the climber's node moves
    Oa = problem._cell_Oa
    params = compiled.params_for(sim.scene, sim.rotating_frame)
    assert params[compiled.STRAIN] == {"green": 0, "engineering": 1}[law]

    f, Jq, Jv, M = compiled.fused_element_terms(q, v, a, Oa, params)
    assert row_error(f, problem.element_forces(q, v, a)) < TOL
    # The element lines of OracleProblem.ijacobian (complex step, Hessians).
    Jq_ref, Jv_ref, M_ref = problem.element_jacobians(q, v, a)
    assert (problem._cdot is not None) == (gravity == "central")          # the frame accelerates
    assert row_error(Jq, Jq_ref) < TOL
    assert row_error(Jv, Jv_ref) < TOL
    np.testing.assert_allclose(M, M_ref, rtol=1e-15, atol=0.0)


def test_element_params_layout_and_refusals():
    params = compiled.element_params(MU_L, EA, 0.25, 4, CENTRAL, frame_origin=(R_ORBIT, 0.0, 0.0),
                                     omega=(0.0, 0.0, 1e-3))
    s, w = el.gauss_points(4)
    assert params[compiled.NQ] == 4 and len(params) == compiled.QUAD + 8
    np.testing.assert_array_equal(params[compiled.QUAD:], np.r_[s, w])
    np.testing.assert_allclose(params[compiled.CDOT:compiled.CDOT + 3], [-1e-6 * R_ORBIT, 0.0, 0.0], rtol=1e-15)
    assert params[compiled.GRAVITY] == models.CentralGravity.code and params[compiled.ETA] == 0.25
    np.testing.assert_array_equal(params[compiled.GRAVITY + 1:compiled.GRAVITY + 3], [MU_EARTH, R_ORBIT])
    assert params[compiled.STRAIN] == compiled.GREEN
    with pytest.raises(ValueError, match="gravity"):
        compiled.element_params(MU_L, EA, 0.0, 3, CENTRAL[:-1])
    assert compiled.element_params(MU_L, EA, 0.0, 3, CENTRAL, strain="engineering")[compiled.STRAIN] == 1
    with pytest.raises(ValueError, match=r"tether.strain = 'hooke': unknown; laws: green, engineering"):
        compiled.element_params(MU_L, EA, 0.0, 3, CENTRAL, strain="hooke")


def test_an_unknown_strain_law_code_is_refused_not_run_as_another_law():
    """A law code without a branch raises in the element pass (it would have run as Green); a
    registered law without a branch is refused at set-up, naming it."""
    from tts_petsc.physics import strain
    q, v, a, Oa = random_state(np.random.default_rng(4), ne=3)
    params = compiled.element_params(MU_L, EA, 0.0, NQ, UNIFORM)
    params[compiled.STRAIN] = 5.0
    assert 5 not in compiled.COMPILED_LAWS
    with pytest.raises(ValueError, match="strain-law code without a branch"):
        compiled.element_residual(q, v, a, Oa, params)
    strain.register(type("Hooke", (strain.StrainLaw,), {"name": "hooke", "code": 5}))
    try:
        with pytest.raises(ValueError, match="'hooke' .*no branch in the compiled elastic term"):
            compiled.element_params(MU_L, EA, 0.0, NQ, UNIFORM, strain="hooke")
    finally:
        del strain.LAWS["hooke"]


def test_an_unknown_gravity_code_is_refused_not_run_as_another_model():
    """A code without a branch in the compiled dispatch raises in every pass that evaluates
    gravity (element pass, point function on arrays), never runs as central or uniform."""
    q, v, a, Oa = random_state(np.random.default_rng(4), ne=3)
    unknown = UNIFORM.copy()
    unknown[0] = 7.0
    assert 7 not in compiled_gravity.COMPILED_CODES
    params = compiled.element_params(MU_L, EA, 0.0, NQ, unknown)
    with pytest.raises(ValueError, match="no branch in the compiled dispatch"):
        compiled.element_residual(q, v, a, Oa, params)
    with pytest.raises(ValueError, match="no branch in the compiled dispatch"):
        compiled.fused_element_terms(q, v, a, Oa, params)
    with pytest.raises(ValueError, match="no branch in the compiled dispatch"):
        compiled_gravity.gravity_points(unknown, np.ones((2, 3)), 2)
    # a registered model without a branch is refused at set-up, by name
    import dataclasses
    blank = type("Blank", (models.UniformGravity,), {"name": "blank", "code": 7})
    models.register(blank)
    try:
        scene = make_scene(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True})
        scene = dataclasses.replace(scene, gravity=dataclasses.replace(scene.gravity, model="blank"))
        with pytest.raises(ValueError, match="'blank' .*no branch in the compiled dispatch"):
            compiled.params_for(scene, RotatingFrame(np.zeros(3), 0.0))
    finally:
        del models.MODELS["blank"]
    # the registry refuses a second model with a taken name or code
    with pytest.raises(ValueError, match="already registered"):
        models.register(type("Again", (models.UniformGravity,), {"name": "again"}))


def test_fields_are_the_compiled_point_functions_and_equal_the_oracle():
    """The package's Field (initial equilibrium, outputs) evaluates the compiled point functions;
    they equal the oracle's numpy fields (potential, gradient, Hessian)."""
    from types import SimpleNamespace
    rng = np.random.default_rng(8)
    X = rng.normal(scale=1e3, size=(5, 3)) + [R_ORBIT, 0.0, 0.0]
    orbit, gravity = SimpleNamespace(mu=MU_EARTH, radius=R_ORBIT), SimpleNamespace(g=9.81)
    for name, oracle_field in (("central", CentralField(MU_EARTH, R_ORBIT)), ("uniform", UniformField(9.81))):
        field = models.MODELS[name].field(gravity, orbit)
        np.testing.assert_allclose(field.potential(X), oracle_field.potential(X), rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(field.gradient(X), oracle_field.gradient(X), rtol=1e-14, atol=1e-20)
        np.testing.assert_allclose(field.hessian(X), oracle_field.hessian(X), rtol=1e-12, atol=1e-24)


def test_into_variants_overwrite_buffers_and_shapes_are_checked():
    q, v, a, Oa = random_state(np.random.default_rng(3), ne=5)
    params = compiled.element_params(MU_L, EA, 0.5, NQ, CENTRAL, frame_origin=(R_ORBIT, 0.0, 0.0),
                                     omega=(0.0, 0.0, 1e-3))
    expected = compiled.fused_element_terms(q, v, a, Oa, params)
    buffers = (np.full((5, 8), np.nan),) + tuple(np.full((5, 8, 8), np.nan) for _ in range(3))
    compiled.fused_element_terms_into(q, v, a, Oa, params, *buffers)
    for got, want in zip(buffers, expected):
        np.testing.assert_array_equal(got, want)
    f = np.full((5, 8), np.nan)
    compiled.element_residual_into(q, v, a, Oa, params, f)
    np.testing.assert_array_equal(f, expected[0])
    with pytest.raises(ValueError, match=r"\(nc, 8, 8\)"):
        compiled.fused_element_terms_into(q, v, a, Oa, params, buffers[0], buffers[1][:4], buffers[2], buffers[3])
    with pytest.raises(ValueError, match=r"Oa \(nc, 3\)"):
        compiled.element_residual(q, v, a, Oa[:4], params)
    with pytest.raises(ValueError, match="params"):
        compiled.element_residual(q, v, a, Oa, params[:-1])


def test_cross_is_numpys_cross():
    """physics.vectors.cross (the output paths' fast cross product) equals np.cross exactly, for
    (3,), (n, 3) and broadcast shapes."""
    from tts_petsc.physics.vectors import cross
    rng = np.random.default_rng(3)
    for a, b in [(rng.normal(size=3), rng.normal(size=3)), (rng.normal(size=(7, 3)), rng.normal(size=(7, 3))),
                 (rng.normal(size=3), rng.normal(size=(5, 3))), (rng.normal(size=(4, 1, 3)), rng.normal(size=(6, 3)))]:
        np.testing.assert_array_equal(cross(a, b), np.cross(a, b))


def test_the_numpy_kernels_are_not_a_run_mode():
    """``-tts_kernels numpy`` is refused with what to do (the numpy version is the tests' oracle);
    ``compiled`` is accepted (old command lines and the provenance name it)."""
    from tts_petsc.driver import element_kernels
    from tts_petsc.solver import OptionsError
    with pytest.raises(OptionsError, match=r"-tts_kernels numpy: .*oracle.*drop the option"):
        element_kernels("numpy")
    assert element_kernels("compiled") == "compiled"


def test_every_kernels_cache_depends_on_all_kernel_sources():
    """numba checks a cached kernel against its own file only: an edit of a callee in another
    kernel module would load stale callers.  Each kernel's cache stamp carries the fingerprint of
    all the files the kernels are compiled from."""
    from tts_petsc import compiled_assembly
    from tts_petsc.physics.kernels import climbers, jit
    names = {p.name for p in jit.SOURCES}
    assert {"gravity.py", "inertia.py", "element.py", "climbers.py", "compiled_assembly.py", "profiles.py"} <= names
    for kernel in (compiled.element_terms, compiled_gravity.gravity_at, climbers.path_at,
                   compiled_assembly.residual_pass, compiled_assembly.jacobian_pass):
        assert kernel._cache._cache_file._source_stamp[1] == jit._FINGERPRINT


@pytest.mark.parametrize("law", ["green", "engineering"])
def test_element_outputs_and_static_terms_follow_the_strain_law(law):
    """The outputs' strain, tension and strain energy (element_outputs) and the initial
    equilibrium's loads (static_terms_into) against the oracle's, in either law; the two laws'
    tensions differ (by ~1.5 eps relative)."""
    q, v, _, _ = random_state(np.random.default_rng(6))
    params = compiled.element_params(MU_L, EA, 0.0, NQ, UNIFORM, strain=law)
    out = compiled.element_outputs(q, v, params, True)
    np.testing.assert_allclose(out[0], el.strain(q, law), rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(out[1], el.tension(EA, q, law), rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(out[2], el.strain_energy(EA, q, law), rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(out[3], el.kinetic_energy(MU_L, q, v), rtol=1e-12)
    other = compiled.element_outputs(q, v, compiled.element_params(
        MU_L, EA, 0.0, NQ, UNIFORM, strain={"green": "engineering", "engineering": "green"}[law]), False)
    taut = out[1] > 0
    assert taut.any() and (~taut).any()
    assert np.all(np.abs(other[1][taut] / out[1][taut] - 1) > 1e-6)
    f, H, H4 = np.empty((len(q), 8)), np.empty((len(q), 8, 8)), np.empty((4, 4))
    compiled.static_terms_into(q, params, f, H, H4)
    grad, hess = el.elastic(EA, q, law=law)
    _, g_grad, g_hess = el.gravity(MU_L, UniformField(9.81), q, NQ)
    assert row_error(f, grad + g_grad) < TOL
    assert row_error(H, hess + g_hess) < TOL
