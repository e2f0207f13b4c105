"""The compiled fused element pass (tts_petsc.physics.compiled) against the numpy reference.

Forces against element.py plus the rotating-frame terms; Jacobians against the complex-step
Jacobian of the reference's velocity-dependent part (exact to round-off) plus the analytic
elastic and gravity Hessians of element.py, i.e. what TetherProblem.ijacobian assembles.
Errors are measured per row, relative to the row's largest reference entry.
"""
import zlib

import numpy as np
import pytest

from tts_petsc.driver import Simulation
from tts_petsc.physics import compiled
from tts_petsc.physics import element as el
from tts_petsc.physics.gravity import CentralField, UniformField
from tts_petsc.physics.frame import RotatingFrame
from scenes import make_scene

MU_L, EA, NQ = 2.88e-3, 1.44e5, 3
MU_EARTH, R_ORBIT = 3.986004418e14, 6.6e6
TOL = 1e-12


def row_error(A, B):
    """Largest |A - B| of each row (last axis) over the row's largest |B|, maximised."""
    scale = np.maximum(np.abs(B).max(axis=-1, keepdims=True), 1e-300)
    return (np.abs(A - B) / scale).max()


class Reference:
    """The numpy element pass of TetherProblem, written from element.py and the shifted-motion
    formulas (physics/frame.py: shifted_motion, frame_forces, frame_hessian; TetherProblem.ijacobian)."""

    def __init__(self, eta, field, gravity_origin, omega, cdot, Oa):
        self.eta, self.field, self.Oa = eta, field, Oa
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
        return el.damping_force(EA, self.eta, x[:, :8], x[:, 8:])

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
        f = self.inertia(x, a, self.Oa) + self.frame(x, a, self.Oa) + el.elastic(EA, q, hessian=False)[0]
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
        parts_q["elastic"] = el.elastic(EA, q)[1]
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


@pytest.mark.parametrize("frame", sorted(FRAMES))
@pytest.mark.parametrize("gravity", ["central", "uniform"])
@pytest.mark.parametrize("eta", [0.0, 0.5])
def test_fused_terms_match_numpy_reference(frame, gravity, eta):
    rng = np.random.default_rng(zlib.crc32(f"{frame} {gravity} {eta}".encode()))
    q, v, a, Oa = random_state(rng)
    origin, omega = FRAMES[frame]
    cdot = np.cross([0.0, 0.0, omega], np.cross([0.0, 0.0, omega], origin))
    if gravity == "central":
        # positions relative to the Earth's centre: on the orbit even when the frame origin is 0
        field, go = CentralField(MU_EARTH, R_ORBIT), origin if origin.any() else np.array([R_ORBIT, 0.0, 0.0])
        params = compiled.element_params(MU_L, EA, eta, NQ, "central", MU_EARTH, R_ORBIT,
                                         frame_origin=go, omega=(0.0, 0.0, omega), frame_acceleration=cdot)
    else:
        field, go = UniformField(9.81), origin
        params = compiled.element_params(MU_L, EA, eta, NQ, "uniform", gravity_g=9.81, frame_origin=go,
                                         omega=(0.0, 0.0, omega), frame_acceleration=cdot)
    ref = Reference(eta, field, go, omega, cdot, Oa)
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


@pytest.mark.parametrize("damping, slack, gravity", [(0.0, False, "central"), (0.5, True, "central"),
                                                      (0.5, True, "uniform")])
def test_fused_terms_match_tether_problem(damping, slack, gravity):
    """On a real scene's TetherProblem (rotating frame on the orbit, or uniform gravity): f equals
    element_forces, Jq and Jv the element part of ijacobian before its mask."""
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 9800.0,
               "profile": "start-stop"}                  # accelerating at t = 37 s
    changes = {"tether": {"damping": damping}, "climbers": [climber]}
    if gravity == "uniform":
        changes.update(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True})
    sim = Simulation(make_scene(**changes), options={"tts_kernels": "numpy"})     # the reference
    problem, mesh = sim.problem, sim.mesh
    rng = np.random.default_rng(5)
    u = sim.U.getArray().copy().reshape(-1, 9)
    u[:, 0:3] += rng.normal(scale=1e-3, size=(len(u), 3))
    u[:, 3:6] += rng.normal(scale=0.1, size=(len(u), 3))
    U, Ud = sim.U.duplicate(), sim.U.duplicate()
    U.setArray(u.ravel())
    Ud.setArray(rng.normal(scale=1.0, size=u.size))
    t = 37.0
    # As TetherProblem.ifunction gathers them; w and dw/dt on the climber's path.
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
    params = compiled.params_for(sim.scene, sim.frame)

    f, Jq, Jv, M = compiled.fused_element_terms(q, v, a, Oa, params)
    assert row_error(f, problem.element_forces(q, v, a)) < TOL
    # The element lines of TetherProblem.ijacobian (numpy kernels: complex step, Hessians).
    assert problem.kernels == "numpy"
    Jq_ref, Jv_ref, M_ref = problem.element_jacobians(q, v, a)
    assert (problem._cdot is not None) == (gravity == "central")          # the frame accelerates
    assert row_error(Jq, Jq_ref) < TOL
    assert row_error(Jv, Jv_ref) < TOL
    np.testing.assert_allclose(M, M_ref, rtol=1e-15, atol=0.0)


def test_element_params_layout_and_refusals():
    params = compiled.element_params(MU_L, EA, 0.25, 4, "central", MU_EARTH, R_ORBIT, 9.81,
                                     frame_origin=(R_ORBIT, 0.0, 0.0), omega=(0.0, 0.0, 1e-3))
    s, w = el.gauss_points(4)
    assert params[compiled.NQ] == 4 and len(params) == compiled.QUAD + 8
    np.testing.assert_array_equal(params[compiled.QUAD:], np.r_[s, w])
    np.testing.assert_allclose(params[compiled.CDOT:compiled.CDOT + 3], [-1e-6 * R_ORBIT, 0.0, 0.0], rtol=1e-15)
    assert params[compiled.GRAVITY_MODEL] == compiled.CENTRAL and params[compiled.ETA] == 0.25
    with pytest.raises(ValueError, match="gravity_model"):
        compiled.element_params(MU_L, EA, 0.0, 3, "j2")


def test_into_variants_overwrite_buffers_and_shapes_are_checked():
    q, v, a, Oa = random_state(np.random.default_rng(3), ne=5)
    params = compiled.element_params(MU_L, EA, 0.5, NQ, "central", MU_EARTH, R_ORBIT,
                                     frame_origin=(R_ORBIT, 0.0, 0.0), omega=(0.0, 0.0, 1e-3))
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
