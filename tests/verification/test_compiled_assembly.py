"""The compiled assembly (tts_petsc/compiled_assembly.py) against the numpy oracle's callbacks
(tests/oracle/problem.py): the whole residual and the whole assembled Jacobian on random states,
to 1e-12 relative, on 1 and 2 ranks; and the compiled climber paths against oracle/profiles.py.

States: the scene's initial state with random displacements, velocities, material rates and
multipliers, one element made slack, random dU/dt; scenes with damping, a prescribed body, central,
J2 (inclined: the pole turned into the rotating axes) and uniform gravity, both strain laws, moving
nodes on both climber profiles (accelerating, or starting inside the step: the speed jump's impulse),
and a remeshed mesh (climber nodes between normal nodes).
"""
import sys

import numpy as np
import pytest

from commands import checked
from oracle import profiles as oracle_profiles
from tts_petsc.physics import profiles
from tts_petsc.physics.kernels import climbers as compiled
from tts_petsc.scene import Climber

TOL = 1e-12

# Run on every rank: evaluates F and J of the same states with both kernels, writes the errors and
# the node-ordered compiled F and J (rank 0) to the .npz file named by argv[1].
PROBE = """
import sys
import numpy as np
import petsc4py; petsc4py.init([])
from petsc4py import PETSc
from mpi4py import MPI
sys.path[:0] = ["tests/helpers", "tests"]
from scenes import make_scene
from oracle.problem import OracleSimulation, StepStandIn
from tts_petsc.driver import Simulation
from tts_petsc.layout import P_DOF, W_DOF, X_DOFS

comm = MPI.COMM_WORLD
climb = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 9800.0}
remesh = {"standard_length": 1000.0, "max_length": 1650.0, "min_length": 490.0, "tolerance": 1e-3}
CASES = {
    # (scene changes, t, step length h)
    "central_damped": (dict(tether={"damping": 0.5, "elements": 2},
                            climbers=[dict(climb, profile="start-stop")]), 37.0, 1.0),
    "prescribed_jump": (dict(main={"mass": 1000.0, "fixed": True}, tether={"elements": 2},
                             climbers=[dict(climb, delay=30.0)]), 30.5, 1.0),
    "uniform_prescribed": (dict(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True},
                                tether={"damping": 0.5, "elements": 3},
                                climbers=[dict(climb, profile="start-stop", start=9000.0, distance=2000.0)]), 37.0, 1.0),
    "engineering": (dict(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True},
                         tether={"damping": 0.5, "elements": 3, "strain": "engineering"},
                         climbers=[dict(climb, profile="start-stop", start=9000.0, distance=2000.0)]), 37.0, 1.0),
    # J2 on an inclined orbit: the pole turned into the rotating axes at t (an orbit's quarter).
    "j2_inclined": (dict(gravity={"model": "j2"}, orbit={"inclination_deg": 51.6}, tether={"elements": 2},
                         climbers=[dict(climb, profile="start-stop")]), 1500.0, 1.0),
    "remeshed": (dict(tether={"elements": 6}, remesh=remesh,
                      climbers=[dict(climb, profile="start-stop", speed=4.0, distance=5000.0),
                                dict(climb, start=4321.0, distance=3000.0, speed=2.0)]), 42.0, 0.5),
}


def node_order_dofs(mesh):
    \"\"\"Global index of each node's 9 dofs, (n_nodes, 9), on every rank.\"\"\"
    rstart = mesh.create_global_vector().getOwnershipRange()[0]
    parts = comm.allgather((mesh.owned_nodes, mesh.owned_offset + rstart))
    out = np.empty((mesh.nodes.count, 9), dtype=np.int64)
    for nodes, offsets in parts:
        out[nodes] = offsets[:, None] + np.arange(9)
    return out.ravel()


def dense(mat, n):
    \"\"\"The whole matrix on every rank.\"\"\"
    ai, aj, a = mat.getValuesCSR()
    r0 = mat.getOwnershipRange()[0]
    rows = np.zeros((n, n))
    local = np.repeat(np.arange(len(ai) - 1), np.diff(ai)) + r0
    rows[local, aj] = a
    return comm.allreduce(rows)


def row_error(A, B):
    scale = np.maximum(np.abs(B).max(axis=-1, keepdims=True), 1e-300)
    return float((np.abs(A - B) / scale).max())


out = {}
for name, (changes, t, h) in CASES.items():
    sims = {"numpy": OracleSimulation(make_scene(**changes)), "compiled": Simulation(make_scene(**changes))}
    ref, fast = sims["numpy"], sims["compiled"]
    mesh = fast.mesh
    assert np.array_equal(ref.mesh.owned_nodes, mesh.owned_nodes)
    rng = np.random.default_rng(len(name))
    state = mesh.gather(fast.U)                     # node displacements, the same on every rank
    n = len(state)
    state[:, 0:3] += rng.normal(scale=1e-3, size=(n, 3))
    state[:, 3:6] += rng.normal(scale=0.1, size=(n, 3))
    state[:, 6] += rng.normal(scale=1e-3, size=n)
    state[:, 7] += rng.normal(scale=0.5, size=n)
    state[:, 8] = rng.normal(scale=10.0, size=n)
    # The shortest element slack: 1e-4 shorter than its material length.
    X = fast.reference + state[:, X_DOFS]
    k = int(np.argmin(np.diff(state[:, P_DOF])))          # the p dofs hold material coordinates
    d = X[k + 1] - X[k]
    length = state[k + 1, P_DOF] - state[k, P_DOF]
    state[k + 1, X_DOFS] = X[k] + (1.0 - 1e-4) * length * d / np.linalg.norm(d) - fast.reference[k + 1]
    rate = rng.normal(scale=1.0, size=state.shape)
    U, Ud = fast.U.duplicate(), fast.U.duplicate()
    mesh.scatter(state, U)
    mesh.scatter(rate, Ud)
    ts = StepStandIn(t - h, h)
    F = {}
    for kernels, sim in sims.items():
        Fk = U.duplicate()
        sim.problem.ifunction(ts, t, U, Ud, Fk)
        F[kernels] = mesh.gather(Fk)
    scale = np.maximum(np.abs(F["numpy"]).max(axis=0), 1e-300)        # per dof kind
    dofs = node_order_dofs(mesh)
    size = len(dofs)
    J = {}
    for kernels, sim in sims.items():
        Jk = sim.problem.create_jacobian()
        sim.problem.ijacobian(ts, t, U, Ud, 2.5, Jk, Jk)
        J[kernels] = dense(Jk, size)
        J[kernels + "_nnz"] = Jk.getInfo(PETSc.Mat.InfoType.GLOBAL_SUM)["nz_used"]
    # The compiled pass into any other matrix (the DM's pattern): one setValuesIJV.
    Jdm = mesh.dm.createMatrix()
    fast.problem.ijacobian(ts, t, U, Ud, 2.5, Jdm, Jdm)
    J["compiled_dm"] = dense(Jdm, size)
    # What the state exercises, from the reference's own pieces.
    problem = ref.problem
    ul, udl = problem._local_arrays(U, Ud)
    q = problem.element_arrays(ul[problem.mesh.cell_local_dofs])[0]
    from oracle.element import strain
    slack = comm.allreduce(int((strain(q) < 0).sum()))
    _, Pd, Pdd = problem.material_targets(t, h)
    moving = comm.allreduce(int((np.abs(Pdd) > 0).sum()))
    order = np.ix_(dofs, dofs)
    out[name] = dict(F_error=float((np.abs(F["compiled"] - F["numpy"]) / scale).max()),
                     J_error=row_error(J["compiled"], J["numpy"]),
                     J_dm_error=row_error(J["compiled_dm"], J["numpy"]),
                     F=F["compiled"], J=J["compiled"][order], slack=slack, moving=moving,
                     nnz=(J["numpy_nnz"], J["compiled_nnz"]),
                     fixed=len(problem.prescribed), damping=problem.eta)
if comm.rank == 0:
    flat = {f"{case}/{key}": np.asarray(value) for case, values in out.items() for key, value in values.items()}
    np.savez(sys.argv[1], **flat)
    print("ok")
"""

RANKS = [1, pytest.param(2, marks=pytest.mark.mpi)]
CASES = ("central_damped", "prescribed_jump", "uniform_prescribed", "engineering", "j2_inclined", "remeshed")


def probe(ranks, tmp_path):
    path = tmp_path / f"probe{ranks}.npz"
    # (Under mpiexec every rank prints an ANSI colour reset at exit.)
    assert "ok" in checked([sys.executable, "-c", PROBE, str(path)], ranks).split()
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return {}


@pytest.mark.slow
@pytest.mark.parametrize("ranks", RANKS)
def test_compiled_residual_and_jacobian_equal_numpy(ranks, tmp_path, results):
    out = probe(ranks, tmp_path)
    results[ranks] = out
    for case in CASES:
        assert out[f"{case}/F_error"] < TOL, (case, out[f"{case}/F_error"])
        assert out[f"{case}/J_error"] < TOL, (case, out[f"{case}/J_error"])
        assert out[f"{case}/J_dm_error"] < TOL, (case, out[f"{case}/J_dm_error"])
        # The states exercise what they claim: a slack element, moving nodes with a path
        # acceleration (an impulse in prescribed_jump), prescribed bodies, damping.
        assert out[f"{case}/slack"] >= 1, case
        assert out[f"{case}/moving"] >= 1, case
        numpy_nnz, compiled_nnz = out[f"{case}/nnz"]
        assert compiled_nnz < 0.6 * numpy_nnz, case           # the structural pattern
    assert out["prescribed_jump/fixed"] == out["uniform_prescribed/fixed"] == 1
    assert out["central_damped/damping"] > 0 and out["uniform_prescribed/damping"] > 0 \
        and out["engineering/damping"] > 0
    # The comparison resolves the terms: F and J are far from zero and from each other's rows.
    assert np.abs(out["central_damped/J"]).max() > 1e3
    if ranks == 2 and 1 in results:
        # 2 ranks (ghost rows added on the owner) against 1 rank, in node order.
        for case in CASES:
            one, two = results[1], out
            F1, F2 = one[f"{case}/F"], two[f"{case}/F"]
            scale = np.maximum(np.abs(F1).max(axis=0), 1e-300)
            assert (np.abs(F2 - F1) / scale).max() < TOL, case
            J1, J2 = one[f"{case}/J"], two[f"{case}/J"]
            s = np.maximum(np.abs(J1).max(axis=1, keepdims=True), 1e-300)
            assert (np.abs(J2 - J1) / s).max() < TOL, case


@pytest.mark.slow
def test_compiled_climber_paths_equal_profiles():
    """Both profiles, with delays, on a time grid through every breakpoint, and the impulses of
    the constant profile's speed jumps (start after a delay, arrival) for steps containing them."""
    climbers = [Climber(mass=1.0, start=9900.0, direction="up", speed=1.0, distance=9800.0),
                Climber(mass=1.0, start=100.0, direction="down", speed=4.0, distance=5000.0, profile="start-stop",
                        tau=0.3, delay=50.0),
                Climber(mass=1.0, start=5000.0, direction="down", speed=2.0, distance=300.0, delay=10.0),
                Climber(mass=1.0, start=7000.0, direction="up", speed=3.0, distance=900.0, profile="start-stop",
                        tau=1.0)]
    times = np.concatenate([np.linspace(-5.0, 1e4, 2001)] + [np.array(profiles.breakpoints(c)) + e
                                                             for c in climbers for e in (-1e-9, 0.0, 1e-9)])
    for h in (0.0, 0.5, 1.0):
        for t in times:
            got = compiled.climber_paths(climbers, t, h or None)
            for j, c in enumerate(climbers):
                p, pd, pdd = oracle_profiles.climber_path(c, t)
                if h:
                    pdd += oracle_profiles.impulse_acceleration(profiles.velocity_jumps(c), t - h, h)
                assert profiles.climber_path(c, t) == tuple(compiled.climber_paths([c], t)[0])
                np.testing.assert_allclose(got[j], [p, pd, pdd], rtol=1e-15, atol=1e-12, err_msg=f"{j} {t} {h}")
    # The impulses are there: the delayed start of climber 2 inside the step (t - h, t], its arrival
    # too; and a step given by its start: a jump at its start is the previous step's (a start).
    arrival = profiles.arrival_time(climbers[2])
    assert compiled.climber_paths(climbers, 10.5, 1.0)[2, 2] == pytest.approx(2.0)
    assert compiled.climber_paths(climbers, arrival + 0.25, 0.5)[2, 2] == pytest.approx(-4.0)
    assert compiled.climber_paths(climbers, 10.5, None)[2, 2] == 0.0
    assert compiled.climber_paths(climbers, 11.0, 1.0, t0=10.0)[2, 2] == 0.0          # start at 10: (9, 10]
    assert compiled.climber_paths(climbers, 10.0, 1.0, t0=9.0)[2, 2] == pytest.approx(2.0)
    assert compiled.climber_paths(climbers, arrival + 1.0, 1.0, t0=arrival)[2, 2] == pytest.approx(-2.0)
    assert compiled.climber_paths(climbers, arrival, 1.0, t0=arrival - 1.0)[2, 2] == 0.0


def test_an_unknown_profile_code_is_refused_not_run_as_another_profile():
    """A third profile without a branch in the compiled dispatch raises (it ran as start-stop);
    an unknown profile name is refused by the registry, never given a default path."""
    climber = Climber(mass=1.0, start=100.0, direction="down", speed=1.0, distance=50.0)
    table = profiles.climber_table([climber]).copy()
    table[0, profiles.CL_CODE] = 5.0
    assert 5 not in compiled.COMPILED_CODES
    with pytest.raises(ValueError, match="no branch in the compiled dispatch"):
        compiled.climber_paths_into(table, np.zeros((0, 4)), 1.0, 0.0, 0.0, np.empty((1, 3)))
    with pytest.raises(ValueError, match="unknown"):
        profiles.velocity_jumps(Climber(mass=1.0, start=100.0, direction="down", speed=1.0, distance=50.0,
                                        profile="linear-ramp"))
