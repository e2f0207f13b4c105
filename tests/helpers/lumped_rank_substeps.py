"""The program with an inconsistency between the ranks of a lumped-mass run
(tests/mpi/test_lumped_ranks.py): past t = T_S s, rank RANK's chain takes one sub-step more in an
interval than the others (as an error that made one rank's copy of the chain differ would), so
that the ranks would wait on each other's exchanges.

Usage: mpiexec -n 2 python tests/helpers/lumped_rank_substeps.py RANK T_S run SCENE -o DIR ...
"""
import sys

from mpi4py import MPI

import tts_petsc.cli as cli

RANK, T_S = int(sys.argv[1]), float(sys.argv[2])
start_petsc = cli._init_petsc


def init_petsc(*args, **kwargs):
    """PETSc started as the program does, then the window's advance patched (its module imports PETSc)."""
    start_petsc(*args, **kwargs)
    import tts_petsc.explicit.ranks as ranks
    original = ranks.RankWindow.advance

    def advance(self, interval):
        chain = self.chain
        if MPI.COMM_WORLD.rank == RANK and chain.t >= T_S and "substeps" not in vars(chain):
            own = chain.substeps

            def substeps(interval, eps_max=None):
                n, _ = own(interval, eps_max)
                return n + 1, interval / (n + 1)
            chain.substeps = substeps
        return original(self, interval)
    ranks.RankWindow.advance = advance


cli._init_petsc = init_petsc
cli.main(sys.argv[3:])
