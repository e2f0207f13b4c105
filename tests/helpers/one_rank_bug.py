"""The program with a bug that one rank of a sweep group meets (tests/program/test_sweep.py): the
figures hook of every member raises past t = 20 s on world rank 0 only (``rank0``) or on both
ranks (``both``), so that rank 1 is left waiting for rank 0 inside the member in the first case.

Usage: mpiexec -n 2 python tests/helpers/one_rank_bug.py WAIT_S {rank0,both} sweep SWEEP.toml -o DIR ...
(WAIT_S: how long a group waits for a rank that failed, ``schedule.GROUP_ERROR_WAIT_SECONDS``).
"""
import sys

from mpi4py import MPI

import tts_petsc.sweep.schedule as schedule
from tts_petsc.sweep.figures import SweepFigures

schedule.GROUP_ERROR_WAIT_SECONDS = float(sys.argv[1])
original = SweepFigures.output


def output(self, view, rows):
    if MPI.COMM_WORLD.rank == 0 and view.time > 20.0 and sys.argv[2] in ("rank0", "both") \
            or MPI.COMM_WORLD.rank == 1 and view.time > 20.0 and sys.argv[2] == "both":
        raise RuntimeError("injected bug")
    return original(self, view, rows)


SweepFigures.output = output
from tts_petsc.cli import main  # noqa: E402 (after the patch, as a user's own wrapper would)

main(sys.argv[3:])
