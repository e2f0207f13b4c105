"""The assembled Jacobian dF/dU + shift dF/d(dU/dt) against central finite differences of the
assembled residual, on perturbed states with a moving node, a slack or a just-taut element and
damping, in both strain laws."""
import numpy as np
import pytest

from tts_petsc.driver import Simulation
from scenes import make_scene


def dense(mat):
    return mat.convert("dense").getDenseArray().copy()


def residual(sim, t, u, ud):
    U, Ud = sim.U.duplicate(), sim.U.duplicate()
    U.setArray(u)
    Ud.setArray(ud)
    F = sim.U.duplicate()
    sim.problem.ifunction(None, t, U, Ud, F)
    return F.getArray().copy()


@pytest.mark.parametrize("law", ["green", "engineering"])
@pytest.mark.parametrize("state, damping", [("stretched", 0.0), ("slack", 0.0), ("near_slack", 0.0),
                                            ("stretched", 0.5), ("slack", 0.5)])
def test_jacobian_matches_finite_differences(state, damping, law):
    sim = Simulation(make_scene(tether={"damping": damping, "strain": law}))
    rng = np.random.default_rng(11)
    u = sim.U.getArray().copy().reshape(-1, 9)
    u[:, 0:3] += rng.normal(scale=1e-3, size=(len(u), 3))
    u[:, 3:6] += rng.normal(scale=0.1, size=(len(u), 3))
    u[:, 8] = rng.normal(scale=10.0, size=len(u))
    slack = state == "slack"
    if slack:
        u[2, 0] += 1.0           # sub satellite 1 m up: the 100 m element below the climber is slack
    if state == "near_slack":    # the 100 m element below the climber stretched by 2e-3 m only
        X = u[:, 0:3] + sim.reference
        d = X[2] - X[1]
        u[2, 0:3] = X[1] + (1.0 + 2e-5) * 100.0 * d / np.linalg.norm(d) - sim.reference[2]
    u = u.ravel()
    ud = rng.normal(scale=1.0, size=u.shape)
    t, shift = 37.0, 2.5
    U, Ud = sim.U.duplicate(), sim.U.duplicate()
    U.setArray(u)
    Ud.setArray(ud)
    J = sim.problem.create_jacobian()
    sim.problem.ijacobian(None, t, U, Ud, shift, J, J)
    Ja = dense(J)
    Jfd = np.zeros_like(Ja)
    # Absolute steps per dof kind (X, V, p, w, lambda): small enough not to cross the slack kink
    # of the 100 m element (stretched by ~0.014 m), large enough for round-off.
    steps = np.tile(np.r_[[1e-4] * 3, [1e-5] * 3, 1e-4, 1e-5, 1e-3], len(u) // 9)
    for j in range(len(u)):
        h = steps[j]
        e = np.zeros_like(u)
        e[j] = h
        Jfd[:, j] = (residual(sim, t, u + e, ud + shift * e) - residual(sim, t, u - e, ud - shift * e)) / (2 * h)
    # Row-wise relative error: rows carry different units (m/s, N, m).
    scale = np.maximum(np.abs(Ja).max(axis=1, keepdims=True), 1e-300)
    err = np.abs(Ja - Jfd) / scale
    assert err.max() < 1e-6, (err.max(), np.unravel_index(err.argmax(), err.shape))
    from oracle.element import strain
    from tts_petsc.layout import element_arrays
    full = u.reshape(-1, 9).copy()
    full[:, 0:3] += sim.reference
    eps = strain(element_arrays(full)[0], law)
    assert (eps[1] < 0) == slack
    assert (0 < eps[1] < 3e-5) == (state == "near_slack")
