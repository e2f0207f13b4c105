"""The rigid level (``tether.model = "rigid"`` / ``"rigid_massless"``, tts_petsc/rigid/).

* Its compiled rows equal a numpy version of the same formulas (tests/oracle/rigid.py) and its
  Jacobian equals finite differences of the rows.
* Case 1 (runs/paper/case1_up.toml, case1_down.toml) agrees with the independent Lagrangian
  dumbbell of tests/reference/dumbbell.py to 1e-6 rad, massive and massless, up and down.  The
  run takes BDF3 at dt = 1 s (the rigid level has no stiff axial modes, so orders 3 to 6 are
  allowed): measured 1.7e-7 to 2.8e-7 rad (the four runs, both lines), falling as dt^2 (the
  first-order start of PETSc's BDF); BDF2 at the scene's dt = 1 s gives 1.1e-5 rad, at 0.5 s
  2.7e-6 rad (the integrator's error, not the model's).  The 1e-6 tolerance resolves the tether's
  mass (massive vs massless references differ by ~1e-2 rad) and the mass-flow term at the climber.
* The peaks of the paper's Case 1 dumbbell curves (Figs. 3, 5) as the Lagrangian dumbbell gives
  them (up 7.01 / 3.26 deg, down 5.43 / 3.65 deg): the figures are not in the paper's text, so no
  figure-read values exist to compare with beyond these.
* Three climbers going down from the main satellite and going up from the sub are mirror images
  (line k of one is line q - k of the other; drive forces opposite, tensions swapped).
* Energy: with a free main satellite E - E0 equals the drive work W to the integrator's order.
* A piece whose tension turns compressive (a climber accelerating down faster than the tether
  can follow under gravity) ends the run as failed with a reason naming the piece.
"""
import dataclasses
import tomllib

import numpy as np
import pytest

from tts_petsc import load_scene, scene_from_dict, simulate
from tts_petsc.driver import Simulation

from commands import REPO
from oracle.rigid import RigidRowsOracle
from reference.dumbbell import simulate_dumbbell

L = 1e5
CASES = {"up": dict(l1_0=0.9 * L, speed_signed=-14.99), "down": dict(l1_0=0.1 * L, speed_signed=14.99)}
DUMBBELL = dict(L=L, m_climber=1000.0, m_sub=1000.0, r0=6.6e6)
MU_L = 2.88e-3
TOL = 1e-6
BDF3 = {"ts_type": "bdf", "ts_bdf_order": "3"}


def case1(case, model, *overrides):
    return load_scene(REPO / "runs" / "paper" / f"case1_{case}.toml", [f"tether.model={model}", *overrides])


def tilted_problem(model, *overrides):
    """A free main satellite, a tilted start: every term of the rows is non-zero."""
    sim = Simulation(case1("up", model, "main.fixed=false", "main.mass=5000", "initial.pitch_deg=10",
                           "initial.roll_deg=3", *overrides))
    return sim


@pytest.mark.parametrize("model", ["rigid", "rigid_massless"])
def test_compiled_rows_equal_the_numpy_oracle_and_the_jacobian_finite_differences(model):
    sim = tilted_problem(model)
    pr = sim.problem
    oracle = RigidRowsOracle(pr)
    rng = np.random.default_rng(3)
    U = sim.U.getArray().copy() + rng.normal(size=pr.size)
    Ud = 0.01 * rng.normal(size=pr.size)
    t, shift, t0, h = 1234.5, 1.7, 1234.0, 0.5
    F = pr.residual(t, U, Ud, t0, h).copy()
    np.testing.assert_allclose(F, oracle.residual(t, U, Ud, t0, h), rtol=0, atol=1e-9 * np.abs(F).max())
    J = pr.jacobian(t, U, Ud, shift, t0, h).copy()
    np.testing.assert_allclose(J, oracle.jacobian(t, U, Ud, shift, t0, h), rtol=0, atol=1e-12 * np.abs(J).max())
    fd = np.zeros_like(J)
    step = 1e-3
    for j in range(pr.size):
        dU = np.zeros(pr.size)
        dU[j] = step
        fd[:, j] = (pr.residual(t, U + dU, Ud, t0, h).copy() - pr.residual(t, U - dU, Ud, t0, h).copy()) / (2 * step) \
            + shift * (pr.residual(t, U, Ud + dU, t0, h).copy() - pr.residual(t, U, Ud - dU, t0, h).copy()) / (2 * step)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-8 * np.abs(J).max())


def test_consistent_accelerations_satisfy_the_rows():
    """The tensions and accelerations of the acceleration-level solve zero the u rows (with the
    constraints' second derivative): what the outputs report is the DAE's multiplier."""
    sim = tilted_problem("rigid")
    pr = sim.problem
    U = sim.U.getArray().copy()
    ud, T = pr.accelerations(0.0, U)
    U[6 * pr.N:] = T
    Ud = np.zeros(pr.size)
    Y = Ud[:6 * pr.N].reshape(pr.N, 6)
    Y[:, :3], Y[:, 3:] = pr.split(U)[1], ud
    F = pr.residual(0.0, U, Ud).reshape(-1)[:6 * pr.N].reshape(pr.N, 6)
    assert np.abs(F[1:, 3:]).max() < 1e-9 * np.abs(T).max()       # node 0 is free here too
    assert np.all(T > 0)


@pytest.fixture(scope="module")
def case1_runs():
    out = {}
    for case in CASES:
        for model in ("rigid", "rigid_massless"):
            out[case, model] = simulate(case1(case, model, "time.output=40"), options=BDF3)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("model", ["rigid", "rigid_massless"])
def test_case1_agrees_with_the_lagrangian_dumbbell(case1_runs, case, model):
    result = case1_runs[case, model]
    assert result.status == "completed"
    mu = MU_L if model == "rigid" else 0.0
    ref = simulate_dumbbell(result.times, **DUMBBELL, **CASES[case], mu_l=mu, dt=1.0)
    diff = np.abs(result.alpha - ref["alpha"]).max(axis=0)
    assert np.all(diff < TOL), diff
    assert np.abs(result.beta).max() < 1e-12
    other = simulate_dumbbell(result.times, **DUMBBELL, **CASES[case], mu_l=MU_L - mu, dt=1.0)
    assert np.abs(result.alpha - other["alpha"]).max() > 1000 * TOL        # the tolerance resolves the mass
    if mu:                                                 # ... and the mass flowing through the climber
        no_flow = simulate_dumbbell(result.times, **DUMBBELL, **CASES[case], mu_l=mu, dt=1.0, flow_term=False)
        assert np.abs(result.alpha - no_flow["alpha"]).max() > 10 * TOL
    # the climber on its path, in the orbital frame where the dumbbell puts it
    np.testing.assert_allclose(result.series["climbers/material_coordinate"][:, 0], ref["l1"], atol=1e-6)
    np.testing.assert_allclose(result.series["climbers/position_orbital"][:, 0], ref["climber_orbital"],
                               rtol=0, atol=L * TOL)


@pytest.mark.slow
@pytest.mark.parametrize("case, amplitude", [("up", (7.01, 3.26)), ("down", (5.43, 3.65))])
def test_case1_dumbbell_amplitudes(case1_runs, case, amplitude):
    """The peaks of the paper's Case 1 curves (Figs. 3 and 5: max |alpha_1|, max |alpha_2| over the
    transfer, deg) as the Lagrangian dumbbell gives them (tests/reference/dumbbell.py's docstring;
    the figures themselves are not in the paper's text to be read)."""
    result = case1_runs[case, "rigid"]
    peak = np.degrees(np.abs(result.alpha).max(axis=0))
    np.testing.assert_allclose(peak, amplitude, atol=0.01)
    # the pieces stay taut, and the tensions are the gravity-gradient level of the dumbbell
    tension = result.series["climbers/tension_adjacent"]
    assert tension.min() > 0.0 and 100.0 < tension.max() < 2000.0


def three_climbers(way):
    data = tomllib.loads((REPO / "runs" / "paper" / f"three_climbers_{way}.toml").read_text())
    data.pop("remesh")
    data["tether"]["model"] = "rigid"
    data["time"].update(end=1000.0, output=10.0)
    return scene_from_dict(data)


@pytest.mark.slow
def test_three_climbers_mirrored_give_the_lines_in_reverse_order():
    up, down = (simulate(three_climbers(way)) for way in ("up", "down"))
    assert up.status == down.status == "completed"
    assert up.alpha.shape[1] == 4
    amplitude = np.abs(up.alpha).max()
    assert amplitude > np.radians(1.0)
    L_OVER_R = 1e4 / 6.6e6
    np.testing.assert_allclose(down.alpha[:, ::-1], up.alpha, rtol=0, atol=L_OVER_R * amplitude)
    force = np.abs(up.drive_force).max()
    np.testing.assert_allclose(-down.drive_force, up.drive_force, rtol=0, atol=2 * L_OVER_R * force)
    t_up, t_down = up.series["climbers/tension_adjacent"], down.series["climbers/tension_adjacent"]
    np.testing.assert_allclose(t_down[:, :, ::-1], t_up, rtol=0, atol=L_OVER_R * np.abs(t_up).max())


@pytest.mark.slow
@pytest.mark.parametrize("model", ["rigid", "rigid_massless"])
def test_energy_balance_with_free_satellites(model):
    """E - E0 = W (the drive work) to the integrator's order: three climbers starting one after
    the other (start-stop), free satellites; the residual shrinks ~4x when dt halves (BDF2)."""
    residual = []
    for dt in (1.0, 0.5):
        scene = three_climbers("down")
        scene = dataclasses.replace(scene, tether=dataclasses.replace(scene.tether, model=model),
                                    time=dataclasses.replace(scene.time, dt=dt))
        result = simulate(scene)
        E, W = result.series["energy/total"], result.series["energy/drive_work"]
        assert np.abs(W).max() > 100.0                      # the drive does work
        assert np.all(result.series["energy/strain"] == 0.0)
        residual.append(np.abs(E - E[0] - W).max() / np.abs(W).max())
    assert residual[0] < 1e-3, residual
    assert residual[1] < 0.4 * residual[0], residual


SLACK = {
    "name": "braking", "gravity": {"model": "uniform"},
    "main": {"mass": 1000.0, "fixed": True}, "sub": {"mass": 100.0},
    "tether": {"length": 1000.0, "model": "rigid"},
    "climbers": [{"mass": 100.0, "start": 100.0, "direction": "down", "profile": "start-stop",
                  "speed": 50.0, "distance": 500.0, "tau": 0.1}],
    "time": {"end": 5.0, "dt": 0.01, "output": 0.1},
}


def test_a_climber_outrunning_gravity_makes_the_upper_piece_slack_and_the_run_says_so():
    """Under uniform g the upper piece's tension is m_c (g - p'') + m_s g (the sub hangs still):
    the start-stop profile's peak acceleration pi V / (2 t_a) = 78.5 m/s^2 exceeds
    g (1 + m_s / m_c) = 19.6 m/s^2, so the upper piece would have to push: refused as slack at
    the step it happens, status failed, the piece, time and tension in the reason."""
    result = simulate(scene_from_dict(SLACK), raise_on_failure=False)
    assert result.status == "failed"
    assert "piece 0 (main - climber 0) went slack" in result.reason and "tension is -" in result.reason
    assert 'tether.model = "elastic"' in result.reason
    # the same climber at a tenth of the speed keeps it taut: the run completes
    gentle = {**SLACK, "climbers": [{**SLACK["climbers"][0], "speed": 5.0}], "time": {**SLACK["time"], "end": 1.0}}
    assert simulate(scene_from_dict(gentle)).status == "completed"
