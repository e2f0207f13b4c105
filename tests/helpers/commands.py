"""Running the program as a user does: the repository, its command lines, ``mpiexec``, and the
one-line refusal every error path must end with.

Every test that starts a process goes through :func:`run` or builds its command with
:func:`program`, :func:`script` and :func:`mpiexec`, and gives it :func:`program_env`:

- the process runs from the repository root with this repository's ``tts_petsc`` first on its
  path (``PYTHONPATH``: a script under tests/helpers would otherwise import whichever copy is
  installed);
- under Open MPI as root, ``OMPI_ALLOW_RUN_AS_ROOT`` and ``..._CONFIRM`` are set, and 2 ranks may
  share fewer cores (``OMPI_MCA_rmaps_base_oversubscribe``);
- a test that starts ``mpiexec`` is marked ``mpi``; tests/conftest.py skips those where there is
  no ``mpiexec`` and fails any unmarked test that starts one.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

#: The repository root (the checkout these tests belong to).
REPO = Path(__file__).resolve().parents[2]
HELPERS = Path(__file__).resolve().parent
DATA = REPO / "tests" / "data"
#: Scenes the program tests run: the paper's Case 2 (one climber up a 2-element 10 km tether), a
#: 4-element tether librating without a climber, a tether falling under uniform gravity.
CASE2 = REPO / "runs" / "paper" / "case2_up.toml"
LIBRATION = DATA / "libration_4el.toml"
FREE_FALL = DATA / "free_fall.toml"
#: Seconds one program may take before the test fails (a hang, not a slow machine).
TIMEOUT = 180
#: The one prefix of every error line of the program.
ERROR = "tts-petsc: error: "


def program(*args, command="run"):
    """``python -m tts_petsc COMMAND ARGS``; arguments may be paths, numbers or bytes."""
    return [sys.executable, "-m", "tts_petsc", command, *(a if isinstance(a, bytes) else str(a) for a in args)]


def script(path, *args):
    """``python PATH ARGS``; a bare name is a script in tests/helpers."""
    path = Path(path)
    return [sys.executable, str(path if path.is_absolute() else HELPERS / path), *map(str, args)]


def mpiexec(command, ranks=2):
    """``command`` under ``mpiexec -n RANKS``; unchanged for one rank."""
    return ["mpiexec", "-n", str(ranks), *command] if ranks > 1 else list(command)


def program_env(**extra):
    """The environment of a process a test starts: the test's own, this repository's package first
    on the path, Open MPI allowed to run as root and to oversubscribe, and ``extra``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    if os.geteuid() == 0:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    env.update({key: str(value) for key, value in extra.items()})
    return env


def run(command, ranks=1, timeout=TIMEOUT, env=None, **kwargs):
    """Run ``command`` (on ``ranks`` ranks) to its end from the repository root: a
    CompletedProcess with text stdout and stderr. ``env``: variables added to :func:`program_env`."""
    kwargs.setdefault("cwd", REPO)
    return subprocess.run(mpiexec(command, ranks), capture_output=True, text=True, timeout=timeout,
                          env=program_env(**(env or {})), **kwargs)


def checked(command, ranks=1, **kwargs):
    """:func:`run` that fails the test unless ``command`` exits 0; its standard output, without
    terminal colour codes (a colour reset may come on a line of its own under mpiexec)."""
    done = run(command, ranks, **kwargs)
    assert done.returncode == 0, f"{' '.join(mpiexec(command, ranks))} failed:\n{done.stdout}\n{done.stderr}"
    return re.sub(r"\x1b\[[0-9;]*m", "", done.stdout)


def run_program(*args, ranks=1, command="run", **kwargs):
    """``tts-petsc COMMAND ARGS`` to its end (see :func:`run`)."""
    return run(program(*args, command=command), ranks=ranks, **kwargs)


def error_lines(stderr, ranks=1):
    """The program's error lines: no traceback or PETSc error stack, and on one rank nothing else
    (mpiexec adds its own banner about the job's exit code)."""
    assert "Traceback" not in stderr and "PETSC ERROR" not in stderr, stderr[-3000:]
    lines = [line for line in stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith(ERROR)]
    if ranks == 1:
        assert lines == errors, stderr[-3000:]
    return errors


def one_error_line(done, code=2, ranks=1):
    """The single error line of a refused program (exit ``code``, printed once however many ranks)."""
    assert done.returncode == code, done.stderr[-3000:]
    errors = error_lines(done.stderr, ranks)
    assert len(errors) == 1, done.stderr[-3000:]
    return errors[0]
