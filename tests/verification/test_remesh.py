"""Divide and merge (paper Sec. II.D): exactness of a divide, the bound on a merge, mass, and a
climber crossing a 10-element tether with divides and merges where they are expected."""
import numpy as np
import pytest

from tts_petsc import remesh
from tts_petsc.driver import Simulation
from tts_petsc.initial import node_masses
from tts_petsc.layout import element_arrays
from tts_petsc.scene import load_scene

MU_L, EA = 2.88e-3, 1.44e5
REMESH_10 = ["tether.elements=10", "remesh.standard_length=1000", "remesh.max_length=1650",
             "remesh.min_length=490", "remesh.tolerance=1e-3"]


def energies(nodes, state, scene, field):
    from tts_petsc.diagnostics import Diagnostics
    return np.array(Diagnostics(scene, nodes, node_masses(scene, nodes), field, {}).energies(state))


@pytest.fixture(scope="module")
def crossing_run():
    """Case 2 climber (1 m/s up from p = 9,900 m) over 2,000 s on 10 elements of L_s = 1,000 m."""
    scene = load_scene("runs/paper/case2_up.toml", REMESH_10 + ["time.end=2000", "time.output=1"])
    sim = Simulation(scene)
    result = sim.run(None, keep_rows=True)
    return scene, sim, result


@pytest.mark.slow
def test_divide_is_exact_on_a_simulated_state(crossing_run):
    """Splitting any element at a material point with the material-point velocity keeps strain
    and kinetic energy to round-off, and the tether mass exactly."""
    scene, sim, _ = crossing_run
    full = sim.absolute_state()
    for k in range(sim.state.nodes.count - 1):
        p_new = 0.3 * full[k, 6] + 0.7 * full[k + 1, 6]
        nodes, new = remesh.divide(sim.state.nodes, full, k, p_new)
        e0, e1 = energies(sim.state.nodes, full, scene, sim.field), energies(nodes, new, scene, sim.field)
        np.testing.assert_allclose(e1[0], e0[0], rtol=1e-14)                # kinetic, ~6e10 J
        np.testing.assert_allclose(e1[1], e0[1], rtol=1e-9)                 # strain, ~20 J
        assert abs(e1[2] - e0[2]) < 1e-3 * abs(e0[2]) + 1e-6                # gravity (quadrature)
        q, _ = element_arrays(new)
        np.testing.assert_allclose((q[:, 7] - q[:, 6]).sum() * MU_L, MU_L * 10000.0, rtol=1e-15)


@pytest.mark.slow
def test_divides_and_merges_happen_where_expected(crossing_run):
    """Merges remove the grid node ahead of the climber once the element ahead is shorter than
    L_min; divides insert a node L_s from the far node once the element behind is longer than
    L_max; every event conserves mass and (merge) changes the energy by less than the bound."""
    scene, sim, result = crossing_run
    events = result.remesh_events
    kinds = [e["kind"] for e in events]
    assert kinds.count("merge") >= 2 and kinds.count("divide") >= 1 and "forced-merge" not in kinds
    for e in events:
        p_climber = 9900.0 - e["time"]                 # 1 m/s up from t = 0
        if e["kind"] == "merge":
            # The removed grid node lies ahead (below p_climber), within L_min of the climber.
            assert 0 < p_climber - e["material_coordinate"] < 490.0
            assert e["material_coordinate"] % 1000.0 == 0.0
        else:
            # Inserted L_s from the far node (the sub satellite at 10,000 m, or a grid node).
            assert e["material_coordinate"] % 1000.0 == 0.0
            assert e["material_coordinate"] - p_climber > 1650.0 - 1000.0 - 1.0
    # Energy of each merge: bounded by what the removed node's kink and velocity defect hold.
    # Position within delta_e of the line: extra stretch ~ delta_e^2 / l, times the ~20 N tension
    # over ~1 km -> ~1e-8 J; velocity defect after the momentum correction: rho A l |dv|^2 with
    # |dv| <= 5 mm/s (the tether's transverse vibration) -> 0.07 J.  Bound: 0.1 J, against
    # 6.4e10 J of total energy and ~3 kJ of drive work.
    for e in events:
        if e["kind"] == "merge":
            assert abs(e["energy_after"] - e["energy_before"]) < 0.1
        else:
            assert abs(e["energy_after"] - e["energy_before"]) < 1e-3
    # Mass after the whole sequence.
    full = sim.absolute_state()
    q, _ = element_arrays(full)
    np.testing.assert_allclose(MU_L * (q[:, 7] - q[:, 6]).sum(), 28.8, rtol=1e-14)
    assert np.all(np.diff(full[:, 6]) > 0)
    # No chatter: a material coordinate is not divided and merged back in quick succession.
    for e1, e2 in zip(events, events[1:]):
        if e1["material_coordinate"] == e2["material_coordinate"]:
            assert e2["time"] - e1["time"] > 100.0, (e1, e2)
    # No restart transient: the drive force continues smoothly through each rebuild (its second
    # difference between outputs 1 s apart is ~1e-5 N without remeshing; the backward Euler
    # restart step and the changed element next to the climber leave < 5e-3 N of ~1.5 N).
    times = np.array(result.times)
    lam = np.array([f["climbers/drive_force"][0] for f in result.rows])
    for e in events:
        k = int(np.argmin(np.abs(times - e["time"])))
        assert abs(lam[k + 1] - (2 * lam[k] - lam[k - 1])) < 5e-3, (e, lam[k - 1:k + 2])
    # The energy balance still closes through the remeshing.
    f0, f1 = result.rows[0], result.rows[-1]
    assert abs(f1["energy/total"] - f0["energy/total"] - f1["energy/drive_work"]) < 0.5


@pytest.mark.slow
def test_ten_elements_agree_with_two_element_trajectory(crossing_run):
    """The climber's trajectory on the remeshed 10-element tether stays within the paper's
    discretisation differences (Table 3: R_{2,4} up to 9 %, R_{4,10} ~1 %) of the 2-element
    (fixed mesh) run, and much closer at the start."""
    scene, sim, result = crossing_run
    coarse = Simulation(load_scene("runs/paper/case2_up.toml", ["time.end=2000", "time.output=1"])).run(
        None, keep_rows=True)
    assert len(coarse.rows) == len(result.rows)
    for t, f, g in zip(result.times, result.rows, coarse.rows):
        a = f["climbers/position_orbital"][0]
        b = g["climbers/position_orbital"][0]
        # R_{j,k} of the paper: relative difference of the climber positions w.r.t. the CM.
        R = np.linalg.norm(a - b) / np.linalg.norm(b)
        assert R < 0.01, (t, R)


@pytest.mark.slow
def test_convergence_index_10_vs_20_elements_below_half_a_percent():
    """Table 3: R_{10,20} (relative difference of the climber's position in the orbital frame
    between 10 and 20 elements, both remeshed) stays below 0.5 % -- here over the first 2,000 s
    (the paper's first two times); the full-run table is in README ("Reproducing the paper")."""
    positions = []
    for n in (10, 20):
        scene = load_scene(f"runs/paper/discretization_{n}.toml", ["time.end=2000", "time.output=100"])
        r = Simulation(scene).run(None, keep_rows=True)
        assert r.remesh_events
        positions.append({t: f["climbers/position_orbital"][0] for t, f in zip(r.times, r.rows)})
    for t in (100.0, 2000.0):
        a, b = positions[0][t], positions[1][t]
        R = 100 * np.linalg.norm(b - a) / np.linalg.norm(a)
        assert R < 0.5, (t, R)
        assert R > 0.0          # the meshes really differ


def test_the_plan_reads_only_the_climbers_neighbourhoods():
    """A run gathers only the rows of ``remesh.plan_rows`` for the plan (not the whole tether):
    on random states near every threshold (divide, merge, forced merge, none), with climbers
    going both ways, next to satellites and next to each other, the plan from those rows is the
    plan from the whole state (a read outside them would raise KeyError)."""
    from types import SimpleNamespace
    from tts_petsc.layout import CLIMBER, MAIN, NORMAL, SUB, NodeList
    rng = np.random.default_rng(7)
    settings = SimpleNamespace(max_length=1650.0, min_length=490.0, standard_length=1000.0, tolerance=1e-3)
    kinds_seen = set()
    for _ in range(300):
        n = int(rng.integers(3, 12))
        kind = np.full(n, NORMAL)
        kind[0], kind[-1] = MAIN, SUB
        interior = rng.permutation(np.arange(1, n - 1))[: int(rng.integers(1, min(3, n - 2) + 1))]
        kind[interior] = CLIMBER
        climber = np.full(n, -1)
        climber[np.sort(interior)] = np.arange(len(interior))
        lengths = rng.choice([100.0, 300.0, 480.0, 500.0, 1000.0, 1700.0], size=n - 1)
        p = np.concatenate([[0.0], np.cumsum(lengths)])
        nodes = NodeList(material=p.copy(), kind=kind, climber=climber)
        state = np.zeros((n, 9))
        state[:, 6] = p
        state[:, 0] = p
        state[:, 1] = rng.choice([0.0, 1e-4, 1.0], size=n)            # kinks below and above delta_e
        state[interior, 7] = rng.choice([0.0, 1.0, -1.0], size=len(interior))
        climbers = [SimpleNamespace(sign=float(rng.choice([-1.0, 1.0]))) for _ in interior]
        rows = remesh.plan_rows(nodes)
        whole = remesh.plan(nodes, state, settings, climbers)
        part = remesh.plan(nodes, remesh.NodeRows(rows, state[rows]), settings, climbers)
        assert part == whole
        kinds_seen.add(None if whole is None else whole.kind)
    assert kinds_seen == {None, "divide", "merge", "forced-merge"}
