"""The strain laws (tether.strain) against closed forms: the static sag of a tether hanging from a
fixed point under uniform gravity, and the fundamental axial mode of that tether (the axial
wave speed sqrt(E A / rho A)).

With the engineering law, T = E A (lambda - 1) (lambda = |dX| / l), both are exact:

* static: the element between material coordinates p_k and p_k+1 carries the weight below its
  midpoint (the elements' consistent gravity loads put half of each element's weight on each
  node), T_k = g (M + mu (L - p_mid)), which is T(s) = g (M + mu (L - s)) at the midpoint; its
  stretch is 1 + T_k / (E A), so every node lies at the continuum's depth
  z(p) = p + g (M p + mu (L p - p^2 / 2)) / (E A), whatever the element count.  Green strain
  solves E A (lambda^2 - 1) lambda / 2 = T_k instead: shorter by ~1.5 (T / E A)^2 per length.
* dynamic: mu z_tt = (E A (z_s - 1))_s + mu g is linear in z while taut, so small (or any taut)
  axial motions about the sag are the modes of a fixed rod with a tip mass, u = sin(beta s),
  beta L tan(beta L) = m_t / M, omega = beta sqrt(E A / mu), whatever the pre-stretch.  With
  Green strain the local wave speed is sqrt(E A (3 lambda^2 - 1) / (2 mu)): ~1.5 eps faster.

The tether is soft (E A = 144 N-1.44e4 N) so that the strains (~1e-2) separate the laws.
"""
import numpy as np
import pytest

from tts_petsc import scene_from_dict, simulate
from tts_petsc.driver import Simulation
from tts_petsc.initial import build_nodes, initial_state
from tts_petsc.layout import X_DOFS
from tts_petsc.run_state import RunState

G, MU = 9.81, 1440.0 * 2e-6               # m/s^2, kg/m (the paper's rho A)


def hanging(law, length, youngs_modulus, tip_mass, elements, time, petsc=None, initial="equilibrium"):
    """The tether hanging from a fixed main body under uniform gravity, tip mass ``tip_mass``."""
    return scene_from_dict({
        "name": f"hanging_{law}", "gravity": {"model": "uniform", "g": G},
        "main": {"mass": 10.0, "fixed": True}, "sub": {"mass": tip_mass},
        "tether": {"length": length, "elements": elements, "youngs_modulus": youngs_modulus, "strain": law},
        "initial": {"state": initial}, "time": time,
        "petsc": petsc or {"ts_type": "bdf", "ts_bdf_order": 2}})


def engineering_depth(p, L, EA, M):
    """Depth of material point p below the top, m: p + int_0^p T(s) / (E A) ds."""
    return p + G * (M * p + MU * (L * p - 0.5 * p * p)) / EA


def green_depth(p, L, EA, M):
    """The discrete Green equilibrium: each element's stretch solves (lambda^2 - 1) lambda / 2 =
    T_k / (E A) (Newton), T_k the weight below its midpoint."""
    mid = 0.5 * (p[:-1] + p[1:])
    tau = G * (M + MU * (L - mid)) / EA
    lam = 1.0 + tau
    for _ in range(30):
        lam -= ((lam * lam - 1.0) * lam / 2.0 - tau) / ((3.0 * lam * lam - 1.0) / 2.0)
    return np.concatenate([[0.0], np.cumsum(np.diff(p) * lam)])


@pytest.mark.parametrize("elements", [1, 7, 40])
def test_static_sag_of_a_hanging_tether_is_the_closed_form_of_its_law(elements):
    """Engineering: every node at the continuum's depth (1e-9 m of the 7.8 m extension), element
    tensions the weight below their midpoints; Green: its own discrete closed form, ~0.1 m shorter
    (the laws are told apart 1e6 times over the tolerance); the state stays at rest in a run."""
    L, E, M = 1000.0, 7.2e9, 10.0
    EA = E * 2e-6
    time = {"end": 0.5, "dt": 0.05, "output": 0.5}
    depth = {}
    for law in ("engineering", "green"):
        scene = hanging(law, L, E, M, elements, time)
        nodes = build_nodes(scene)
        state = initial_state(scene, nodes)[0]
        p = nodes.material
        depth[law] = -state[:, 2]
        np.testing.assert_allclose(state[:, :2], 0.0, atol=1e-12)
        result = simulate(scene, keep_rows=True)
        assert result.status == "completed"
        rows = result.rows
        mid = 0.5 * (p[:-1] + p[1:])
        weight_below = G * (M + MU * (L - mid))
        tension, strain = rows[0]["tether/element_tension"], rows[0]["tether/element_strain"]
        if law == "engineering":
            np.testing.assert_allclose(depth[law], engineering_depth(p, L, EA, M), rtol=0, atol=1e-9)
            np.testing.assert_allclose(tension, weight_below, rtol=1e-9)
            np.testing.assert_allclose(strain, weight_below / EA, rtol=1e-9)
        else:
            np.testing.assert_allclose(depth[law], green_depth(p, L, EA, M), rtol=0, atol=1e-8)
            lam = np.diff(depth[law]) / np.diff(p)
            np.testing.assert_allclose(tension, weight_below, rtol=1e-9)
            np.testing.assert_allclose(strain, (lam * lam - 1.0) / 2.0, rtol=1e-7)
        # at rest, it stays there: the tip after 0.5 s where it started (outputs at 0 and 0.5 s)
        tip = [r["satellites/position_orbital"][1, 2] for r in rows]
        np.testing.assert_allclose(tip, depth[law][-1], rtol=0, atol=1e-9)
    extension = depth["engineering"][-1] - L
    assert 7.5 < extension < 8.0
    # Green's stretch is shorter by ~1.5 tau^2 per length: 0.1 m here
    difference = depth["engineering"][-1] - depth["green"][-1]
    assert 0.05 < difference < 0.2, difference


def fundamental_mode(L, EA, M):
    """beta (1/m) of the fixed-tip-mass rod's first mode: beta L tan(beta L) = mu L / M."""
    ratio = MU * L / M
    x = 0.8
    for _ in range(50):
        x -= (x * np.tan(x) - ratio) / (np.tan(x) + x / np.cos(x) ** 2)
    return x / L


def measured_frequency(law, L, E, M, elements, dt, periods=3.0):
    """omega (rad/s) of the tip's axial oscillation after a start in the first mode's shape."""
    EA = E * 2e-6
    beta = fundamental_mode(L, EA, M)
    omega = beta * np.sqrt(EA / MU)
    scene = hanging(law, L, E, M, elements, {"end": periods * 2 * np.pi / omega, "dt": dt})
    nodes = build_nodes(scene)
    full, _, prescribed, omega0, _ = initial_state(scene, nodes)
    rest = full[-1, 2]
    # displacements along the tether (down: -z), a tenth of the static strain at the tip
    amplitude = 0.1 * (G * M / EA) / beta
    full[:, 2] -= amplitude * np.sin(beta * nodes.material)
    run_state = RunState(time=0.0, nodes=nodes, nodal_state=full, omega=omega0,
                         prescribed_start={"main": prescribed[0].X0})
    sim = Simulation(scene, run_state=run_state)
    times, tip = [0.0], [full[-1, 2] - rest]
    while not sim.at_end():
        sim.step()
        times.append(sim.state.time)
        tip.append(sim.rotating_state()[-1, 2] - rest)
    times, tip = np.array(times), np.array(tip)
    up = np.flatnonzero((tip[:-1] < 0) & (tip[1:] >= 0))
    down = np.flatnonzero((tip[:-1] >= 0) & (tip[1:] < 0))
    cross = np.sort(np.concatenate([times[k] - tip[k] * (times[k + 1] - times[k]) / (tip[k + 1] - tip[k])
                                    for k in (up, down)]))
    assert len(cross) >= 4
    # its amplitude stays that of the start (taut, linear: no other mode took its energy)
    assert np.abs(tip).max() == pytest.approx(amplitude * np.sin(beta * L), rel=0.02)
    return np.pi / np.mean(np.diff(cross)), omega, sim


def test_axial_waves_travel_at_sqrt_EA_over_mu_with_the_engineering_law():
    """The first axial mode of a 100 m soft tether (E A = 144 N, c = 224 m/s, static strain
    0.020-0.039) with a 0.288 kg tip mass (beta L = 0.86): engineering, its frequency is
    beta sqrt(E A / mu) to 2e-4 (measured -7e-5, BDF2's phase error at 400 steps a period:
    -2e-5 at twice the steps and elements); Green's is higher by ~1.5 times the mean strain
    (measured 4.3 %)."""
    L, E, M = 100.0, 7.2e7, MU * 100.0
    got, closed, sim = measured_frequency("engineering", L, E, M, 40, 0.008)
    assert got == pytest.approx(closed, rel=2e-4)
    green, _, _ = measured_frequency("green", L, E, M, 40, 0.008)
    assert 0.01 < green / closed - 1.0 < 0.05, green / closed


@pytest.mark.slow
def test_energy_balance_of_the_engineering_law_with_a_moving_node_closes_at_second_order():
    """A climber on the start-stop profile (Case 2's tether, BDF2): total - total(0) = drive work
    to BDF2's error with the engineering law too, whose p-force at the moving node carries the
    transported strain energy, -E A (lambda^2 - 1) / 2 (measured: 1.43 J at dt = 0.5 s, 0.057 J at
    0.1 s, of ~99 J of work; Green's the same to 3 digits)."""
    from scenes import make_scene
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 50.0,
               "profile": "start-stop", "tau": 0.5, "delay": 5.0}
    errors = []
    for dt in (0.5, 0.25):
        scene = make_scene(climbers=[climber], tether={"strain": "engineering"},
                           time={"end": 100.0, "dt": dt, "output": 0.5}, petsc={"ts_type": "bdf", "ts_bdf_order": 2})
        result = simulate(scene)
        assert result.status == "completed"
        errors.append(np.abs(result.energy_total - result.energy_total[0] - result.drive_work).max())
    assert result.drive_work[-1] > 90.0
    assert np.log2(errors[0] / errors[1]) > 1.7, errors
    assert errors[1] < 5e-3 * result.drive_work[-1], errors
