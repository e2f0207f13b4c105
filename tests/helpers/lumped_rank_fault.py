"""The program with a fault that one rank of a lumped-mass run meets (tests/mpi/test_lumped_ranks.py),
past t = T_S s on rank RANK only:

- ``nan``: its nodes of the explicit chain become NaN after a block of sub-steps (as a blow-up that
  starts in one rank's part of the tether would);
- ``substep``: its chain takes one sub-step more an interval than the others' (as an error that
  made one rank's copy of the chain differ would).

Usage: mpiexec -n 2 python tests/helpers/lumped_rank_fault.py {nan,substep} RANK T_S run SCENE -o DIR ...
"""
import sys

from mpi4py import MPI

import tts_petsc.cli as cli

KIND, RANK, T_S = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
start_petsc = cli._init_petsc


def one_more_substep(chain):
    """Make ``chain`` take one sub-step more an interval than it would."""
    own = chain.substeps

    def substeps(interval, eps_max=None):
        n, _ = own(interval, eps_max)
        return n + 1, interval / (n + 1)
    chain.substeps = substeps


def init_petsc(*args, **kwargs):
    """PETSc started as the program does, then the window's advance patched (its module imports PETSc)."""
    start_petsc(*args, **kwargs)
    import tts_petsc.explicit.ranks as ranks
    original = ranks.RankWindow.advance

    def advance(self, interval):
        if MPI.COMM_WORLD.rank == RANK and self.chain.t >= T_S:
            if KIND == "nan":
                self.x[self.own] = float("nan")
            elif "substeps" not in vars(self.chain):
                one_more_substep(self.chain)
        return original(self, interval)
    ranks.RankWindow.advance = advance


cli._init_petsc = init_petsc
cli.main(sys.argv[4:])
