"""``tether.mass = "lumped"`` on several ranks gives the one-rank answer (tts_petsc/explicit/ranks.py).

Each case runs the swinging tether (runs/swing_lumped.toml, shortened) on one rank and under
``mpiexec`` and compares every numeric dataset of the two result.h5 files to 1e-12 relative (the
acceptance's tolerance).  The windows sum each node's two element forces in the one-rank order and
step every node with the same operations, so the runs are expected to agree to the last bit
(measured: every dataset equal, 2 and 3 ranks); 1e-12 leaves room for a compiler that contracts
differently in a shorter loop.  The cases put the rank boundary in the swinging tether (2 ranks, 10
ghosts a side, the most 10 nodes a rank allow), exchange every sub-step (3 ranks of 4 elements: 1 or 2 nodes a rank, a ghost layer
of one), give a rank no nodes at all (3 ranks, 2 elements), and use the Green law with damping
(whose strain-dependent step count is reduced over the ranks).  A restart on 2 ranks continues as
one does on 1, and a blow-up one rank meets ends every rank with one line.  With a climber
(moving on its path on every rank whose window holds it, its node changing rank at a remesh),
2 and 3 ranks give the one-rank answer too, restarted or not.
"""
import json
import sys

import numpy as np
import pytest

from commands import REPO, checked, one_error_line, program, run, script
from files import dataset_differences, datasets

pytestmark = [pytest.mark.mpi, pytest.mark.timeout(900)]

SWING = REPO / "runs" / "swing_lumped.toml"
DISCRETIZATION = REPO / "runs" / "paper" / "discretization_10.toml"
TOL = 1e-12
SKIP = {"solver/wall_time", "heartbeat"}
CASES = {
    "swing_2": (2, ["time.end=3"]),
    "every_step_3": (3, ["time.end=3", "tether.elements=4"]),
    "rank_without_nodes_3": (3, ["time.end=2", "tether.elements=2"]),
    "green_damped_2": (2, ["time.end=3", "tether.strain=green", "tether.damping=0.01"]),
}
#: Prints each rank's owned nodes (rank 0).
OWNED_PROBE = """
import json, sys
import petsc4py; petsc4py.init([])
from mpi4py import MPI
from tts_petsc.initial import build_nodes
from tts_petsc.mesh import TetherMesh
from tts_petsc.scene import load_scene
mesh = TetherMesh(build_nodes(load_scene(sys.argv[1], sys.argv[2:])))
owned = MPI.COMM_WORLD.gather(sorted(mesh.owned_nodes.tolist()))
if MPI.COMM_WORLD.rank == 0:
    print(json.dumps(owned))
"""


def program_run(out, overrides, ranks, restart=False, scene=SWING):
    """``tts-petsc run`` of ``scene`` (the swinging tether) into ``out`` (or ``--restart out``) on
    ``ranks`` ranks; the datasets and attributes of its result.h5."""
    where = ["--restart", str(out)] if restart else [str(scene), "-o", str(out)]
    checked([sys.executable, "-m", "tts_petsc", "run", *where, "--quiet", *map(str, overrides)], ranks)
    return datasets(out / "result.h5")


def differences(one, two):
    """The datasets that differ by more than TOL relative (names and figures)."""
    return dataset_differences(one, two, SKIP, TOL)


@pytest.mark.parametrize("case", sorted(CASES))
def test_several_ranks_match_one_rank(case, tmp_path):
    ranks, overrides = CASES[case]
    owned = json.loads(checked([sys.executable, "-c", OWNED_PROBE, str(SWING), *overrides], ranks).splitlines()[-1])
    sizes = [len(o) for o in owned]
    assert sum(sizes) == int(next(o.split("=")[1] for o in overrides + ["tether.elements=20"]
                                  if o.startswith("tether.elements"))) + 1
    assert sum(s > 0 for s in sizes) >= 2, owned          # the chain really is split
    if case == "rank_without_nodes_3":
        assert 0 in sizes, owned

    (one, attrs1), (many, attrs_many) = (program_run(tmp_path / f"np{r}", overrides, r) for r in (1, ranks))
    assert (attrs1["mpi_size"], attrs_many["mpi_size"]) == (1, ranks)
    assert attrs1["status"] == attrs_many["status"] == "completed"
    assert len(one["time"]) > 10
    # The tether moved: the swing is under way (not a comparison of two states at rest).
    assert np.ptp(one["energy/kinetic"]) > 1e3
    failures = differences(one, many)
    assert not failures, f"{case}: 1 rank vs {ranks} ranks:\n" + "\n".join(failures)


#: A run to its middle, then restarted to its end: (scene, overrides of the first part, end s, outputs).
RESTARTS = {
    "swing": (SWING, ["time.end=2"], 4.0, 41),
    "climber": (DISCRETIZATION, ["tether.mass=lumped", "climbers.0.start=6500", "climbers.0.distance=3000",
                                 "time.end=1500", "time.output=20"], 3000.0, 151),
}


@pytest.mark.parametrize("case", sorted(RESTARTS))
def test_restart_on_two_ranks_continues_as_on_one(case, tmp_path):
    scene, first, end, outputs = RESTARTS[case]
    results = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        program_run(out, ["--checkpoint-every", "0", *first], ranks, scene=scene)
        results[ranks] = program_run(out, [f"time.end={end:g}"], ranks, restart=True)
    (one, attrs1), (two, attrs2) = results[1], results[2]
    assert attrs1["status"] == attrs2["status"] == "completed"
    assert np.isclose(one["time"][-1], end) and len(one["time"]) == outputs
    failures = differences(one, two)
    assert not failures, f"restart ({case}), 1 rank vs 2 ranks:\n" + "\n".join(failures)


@pytest.mark.parametrize("rank", [0, 1])
def test_a_blow_up_on_one_rank_ends_every_rank(rank, tmp_path):
    """Past t = 1 s one rank's nodes turn NaN (tests/helpers/lumped_rank_fault.py): the reduction at
    the end of each output interval makes it every rank's, so both end (no hang) with the solver
    failure's one line and exit 3, and result.h5 says failed at the last good output."""
    out = tmp_path / "out"
    done = run(script("lumped_rank_fault.py", "nan", rank, 1.0, "run", SWING, "-o", out, "--quiet", "time.end=3"),
               ranks=2)
    line = one_error_line(done, code=3, ranks=2)
    assert "non-finite state after t = 1 s" in line, line
    data, attrs = datasets(out / "result.h5")
    assert attrs["status"] == "failed"
    assert data["time"][-1] == pytest.approx(1.0)


#: A climber from p = 6,500 m to 3,500 m at 1 m/s on the lumped 10-element tether, through divides
#: and merges (5 remesh events): its node goes from the second half of the nodes to the first.
CROSSING = ["tether.mass=lumped", "climbers.0.start=6500", "climbers.0.distance=3000", "time.end=3000",
            "time.output=20"]
CLIMBER_CASES = {
    "crossing_2": (2, CROSSING),
    # 12 nodes on 3 ranks: 4 a rank, so one step between exchanges; from p = 9,500 m at 2.5 m/s,
    # from the third rank's nodes to the second's; the Green law's step count and the damping's
    # forces of the state at each interval's start go through the ranks too.
    "crossing_green_damped_3": (3, ["tether.mass=lumped", "climbers.0.start=9500", "climbers.0.distance=3750",
                                    "climbers.0.speed=2.5", "time.end=1500", "time.output=20", "tether.strain=green",
                                    "tether.damping=0.01"]),
}
#: The rank owning node c of a tether of n nodes, for each "n:c" argument (rank 0 prints a list).
OWNER_PROBE = """
import json, sys
import numpy as np
import petsc4py; petsc4py.init([])
from mpi4py import MPI
from tts_petsc.layout import CLIMBER, MAIN, NORMAL, SUB, NodeList
from tts_petsc.mesh import TetherMesh
owners = []
for arg in sys.argv[1:]:
    n, c = map(int, arg.split(":"))
    kind = np.full(n, NORMAL); kind[0], kind[-1], kind[c] = MAIN, SUB, CLIMBER
    climber = np.full(n, -1); climber[c] = 0
    mesh = TetherMesh(NodeList(material=np.linspace(0.0, 1e4, n), kind=kind, climber=climber))
    mine = MPI.COMM_WORLD.rank if c in mesh.owned_nodes.tolist() else -1
    owners.append(MPI.COMM_WORLD.allreduce(mine, op=MPI.MAX))
if MPI.COMM_WORLD.rank == 0:
    print(json.dumps(owners))
"""


def climber_nodes(data, outputs):
    """(node count, the climber's node) at each of ``outputs`` (indices) of a result's datasets."""
    offsets, material = data["tether/node_offset"], data["tether/material_coordinate"]
    found = []
    for k in outputs:
        nodes = material[offsets[k]:offsets[k + 1]]
        found.append((len(nodes), int(np.argmin(np.abs(nodes - data["climbers/material_coordinate"][k, 0])))))
    return found


@pytest.mark.parametrize("case", sorted(CLIMBER_CASES))
def test_a_climber_crossing_the_rank_boundary_gives_the_one_rank_answer(case, tmp_path):
    """The climber's node changes rank (at a remesh, which rebuilds the windows) and every dataset
    of the run (drive force and work, tensions, energies, remesh events) is the one-rank one."""
    ranks, overrides = CLIMBER_CASES[case]
    (one, attrs1), (many, attrs_many) = (program_run(tmp_path / f"np{r}", overrides, r, scene=DISCRETIZATION)
                                         for r in (1, ranks))
    assert attrs1["status"] == attrs_many["status"] == "completed"
    assert len(one["remesh/time"]) >= 2
    where = climber_nodes(one, (0, len(one["time"]) - 1))
    owners = json.loads(checked([sys.executable, "-c", OWNER_PROBE, *(f"{n}:{c}" for n, c in where)],
                                ranks).splitlines()[-1])
    assert owners[0] > owners[-1] >= 0, (where, owners)          # the climber's node changed rank
    assert np.abs(one["climbers/drive_force"]).max() > 0.1       # the drive force, not a leftover 0
    failures = differences(one, many)
    assert not failures, f"{case}: 1 rank vs {ranks} ranks:\n" + "\n".join(failures)


def test_climbers_on_ranks_of_fewer_than_three_nodes_are_refused(tmp_path):
    """A climber's step reaches two nodes out: ranks of 2 nodes are one line, exit 2 on every rank."""
    done = run(program(DISCRETIZATION, "-o", tmp_path / "out", "tether.mass=lumped", "tether.elements=4",
                       "time.end=10"), ranks=3)
    line = one_error_line(done, ranks=3)
    assert "at least 3 a rank" in line and "fewer ranks" in line, line


def test_ranks_that_disagree_on_the_sub_steps_end_with_one_line(tmp_path):
    """Past t = 1 s rank 1 takes one sub-step more an interval (tests/helpers/lumped_rank_fault.py):
    without the ranks' check of the count they wait on each other's exchanges for ever or, as here
    (57 and 58 sub-steps in 6 blocks of up to 10 each), exchange alike and write a wrong answer with
    exit 0; with it both end with the solver failure's one line, exit 3."""
    out = tmp_path / "out"
    done = run(script("lumped_rank_fault.py", "substep", 1, 1.0, "run", SWING, "-o", out, "--quiet",
                      "time.end=3"), ranks=2)
    line = one_error_line(done, code=3, ranks=2)
    assert "the ranks disagree on the sub-steps" in line and "t = 1 s" in line, line


def test_rk4_on_two_ranks_is_refused(tmp_path):
    """The RK4 comparison steps run on one rank: -ts_type rk on two is one line, exit 2."""
    done = run(program(SWING, "-o", tmp_path / "out", "time.end=1", "-ts_type", "rk"), ranks=2)
    line = one_error_line(done, ranks=2)
    assert "-ts_type rk" in line and "on 2 MPI ranks" in line, line
