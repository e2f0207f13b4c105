"""Every rank, one verdict: the command line's refusals under MPI.

Each check of the program runs on every rank (`agree`); a refusal on any rank ends every rank
with exit code 2, and rank 0 prints the lowest rank's message once, as one line
``tts-petsc: error: ...`` (`fail`, which raises :class:`Ended`; :func:`tts_petsc.cli.main` turns
it into the exit code).  Used by :mod:`tts_petsc.cli` and :mod:`tts_petsc.cli_output`.
"""

import sys

from .exit_codes import BAD_INPUT
from .scene import SceneError


class Refusal(Exception):
    """Bad input found by the program (command line, output directory): a one-line message."""


class Ended(BaseException):
    """The command ends with exit code ``code``, its message printed (:func:`fail`).  A
    BaseException, as SystemExit is: no ``except Exception`` on the way takes it."""

    def __init__(self, code):
        super().__init__(code)
        self.code = code


class World:
    """MPI_COMM_WORLD (mpi4py), or a stand-in for one process when mpi4py is missing."""

    def __init__(self):
        try:
            from mpi4py import MPI
        except ImportError:
            self.comm, self.rank, self.size = None, 0, 1
        else:
            self.comm = MPI.COMM_WORLD
            self.rank, self.size = self.comm.rank, self.comm.size

    def first_refusal(self, refusal):
        """The lowest rank's refusal (or None), on every rank."""
        if self.size == 1:
            return refusal
        return next((r for r in self.comm.allgather(refusal) if r is not None), None)

    def abort(self, code):
        """End every rank with exit code ``code`` (MPI_Abort); nothing on one process."""
        if self.comm is not None and self.size > 1:
            self.comm.Abort(code)


def one_line(text) -> str:
    """``text`` with its line breaks made spaces, stripped."""
    return " ".join(str(text).split("\n")).strip()


#: Options PETSc acts on at exit (PetscFinalize): a refused run does not print their reports.
_AT_EXIT = ("log_view", "log_view_memory", "log_view_gpu_time", "log_summary", "log_all",
            "options_left", "options_view", "malloc_dump", "malloc_view", "memory_view",
            "objects_dump", "citations", "get_total_flops")


def fail(world, message, code):
    """Print the error once (rank 0) and end the command with ``code``: raises :class:`Ended`
    (every rank calls it).  A refusal
    (code 2) also drops the options PETSc would act on at exit: a run that did not start has
    nothing to report, and a bad value there (-log_view :/no/such/dir/f) would print PETSc's
    error stack after this message."""
    petsc = sys.modules.get("petsc4py.PETSc")
    if code == BAD_INPUT and petsc is not None and petsc.Sys.isInitialized():
        options = petsc.Options()
        for name in _AT_EXIT:
            options.delValue(name)
    if world.rank == 0:
        print("tts-petsc: error: " + one_line(message), file=sys.stderr)
        sys.stderr.flush()
    raise Ended(code)


def agree(world, check):
    """Run ``check()`` on every rank and share the verdicts: if it refused the input on any rank
    (SceneError, OptionsError, Refusal), every rank ends with code 2 (:func:`fail`) and rank 0 prints the
    lowest rank's message.  Returns what ``check`` returned."""
    try:
        value, refusal = check(), None
    except (SceneError, Refusal) as error:
        value, refusal = None, one_line(error)
    refusal = world.first_refusal(refusal)
    if refusal is not None:
        fail(world, refusal, BAD_INPUT)
    return value
