"""Shared test set-up (README "Tests").

- tests/helpers is on ``sys.path``: the tests import ``commands`` (the repository, the program's
  command lines, mpiexec, the one-line refusal), ``events`` (waiting for what a run does),
  ``scenes`` (small scenes) from there; tests/ too (``reference``, the dumbbell oracle).
- PETSc is initialised once, without the test runner's arguments.
- The markers are true: a test that starts ``mpiexec`` must be marked ``mpi`` and one that starts
  ``pvbatch`` ``paraview``, or it fails (every process a test or its fixtures start is seen, as
  :class:`subprocess.Popen` is watched); ``mpi`` tests are skipped where there is no mpiexec,
  ``paraview`` ones where there is no pvbatch or xvfb-run.  ``slow`` is for every test over ~2 s
  here (2 cores, loaded): ``--slow-limit SECONDS`` lists the tests not marked ``slow`` that took
  longer (a report, not a failure: a loaded machine is not a wrong program).
- Every test has a time limit: pytest-timeout, ``timeout`` in pyproject.toml, and
  ``@pytest.mark.timeout(SECONDS)`` on the few that need more.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
for path in (TESTS / "helpers", TESTS):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import petsc4py  # noqa: E402

petsc4py.init([])

#: Programs whose start needs a marker, and the marker.
NEEDS_MARKER = {"mpiexec": "mpi", "mpirun": "mpi", "pvbatch": "paraview"}
#: What each marker needs on PATH (the test is skipped without it).
NEEDS_PROGRAM = {"mpi": ("mpiexec",), "paraview": ("pvbatch", "xvfb-run")}

_started = None     # the programs of NEEDS_MARKER started in the current test, or None


def _programs_named(args):
    """The programs of NEEDS_MARKER that ``args`` (a Popen argument) starts: any word of the command
    line naming one (so ``bash -c "... mpiexec ..."`` and ``xvfb-run pvbatch`` count)."""
    words = [args] if isinstance(args, (str, bytes, os.PathLike)) else list(args)
    found = set()
    for word in words:
        word = os.fsdecode(word) if isinstance(word, (bytes, os.PathLike)) else str(word)
        found.update(name for name in map(os.path.basename, word.split()) if name in NEEDS_MARKER)
    return found


class _WatchedPopen(subprocess.Popen):
    """subprocess.Popen that notes the programs of NEEDS_MARKER it starts."""

    def __init__(self, args, *rest, **kwargs):
        if _started is not None:
            _started.update(_programs_named(args))
        super().__init__(args, *rest, **kwargs)


subprocess.Popen = _WatchedPopen


def pytest_addoption(parser):
    parser.addoption("--slow-limit", type=float, default=None, metavar="SECONDS",
                     help="list the tests not marked slow whose set-up and call took longer than SECONDS")


def pytest_collection_modifyitems(config, items):
    for marker, programs in NEEDS_PROGRAM.items():
        missing = [name for name in programs if shutil.which(name) is None]
        if missing:
            skip = pytest.mark.skip(reason=f"{' and '.join(missing)} not found")
            for item in items:
                if marker in item.keywords:
                    item.add_marker(skip)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    global _started
    _started = set()
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    yield
    unmarked = sorted(name for name in _started or () if item.get_closest_marker(NEEDS_MARKER[name]) is None)
    if unmarked:
        pytest.fail(f"this test starts {unmarked[0]} but is not marked {NEEDS_MARKER[unmarked[0]]}: "
                    f"add @pytest.mark.{NEEDS_MARKER[unmarked[0]]}", pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item):
    yield
    global _started
    _started = None


_durations = {}


def pytest_runtest_logreport(report):
    if report.when in ("setup", "call") and "slow" not in report.keywords:
        _durations[report.nodeid] = _durations.get(report.nodeid, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter, config):
    limit = config.getoption("--slow-limit")
    if limit is None:
        return
    over = sorted(((t, nodeid) for nodeid, t in _durations.items() if t > limit), reverse=True)
    terminalreporter.section(f"not marked slow, over {limit:g} s")
    for t, nodeid in over:
        terminalreporter.write_line(f"{t:8.2f} s  {nodeid}")
    if not over:
        terminalreporter.write_line("none")


@pytest.fixture
def small_disk(tmp_path):
    """An 8 MiB tmpfs (root can mount one here); skipped where mounting is not allowed."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", str(mount)], check=False)
