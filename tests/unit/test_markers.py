"""The markers are true (tests/conftest.py): a test that starts mpiexec without the ``mpi`` marker,
or pvbatch without ``paraview``, fails, however it starts it (an argument list, a shell line, under
xvfb-run); marked, or starting neither, it passes.  Run in a pytest of its own on stand-in programs
of those names (they do nothing), with this conftest.py."""
import os
import sys

import pytest

from commands import REPO, run

PROBES = '''
import subprocess

import pytest


def test_unmarked_mpiexec():
    subprocess.run(["mpiexec", "-n", "2", "true"], check=True)


def test_unmarked_mpiexec_in_a_shell_line():
    subprocess.run("ulimit -v 4000000 && mpiexec -n 2 true", shell=True, check=True)


def test_unmarked_pvbatch():
    subprocess.run(["xvfb-run", "-a", "pvbatch", "probe.py"], check=True)


@pytest.mark.mpi
def test_marked_mpiexec():
    subprocess.run(["mpiexec", "-n", "2", "true"], check=True)


@pytest.mark.paraview
def test_marked_pvbatch():
    subprocess.run(["xvfb-run", "-a", "pvbatch", "probe.py"], check=True)


def test_neither():
    subprocess.run(["true"], check=True)
'''


@pytest.mark.slow
def test_a_test_that_starts_mpiexec_or_pvbatch_unmarked_fails(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name in ("mpiexec", "pvbatch", "xvfb-run"):
        stand_in = bin_dir / name
        stand_in.write_text("#!/bin/sh\nexit 0\n")
        stand_in.chmod(0o755)
    (tmp_path / "conftest.py").write_text((REPO / "tests" / "conftest.py").read_text())
    (tmp_path / "test_probes.py").write_text(PROBES)
    done = run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-W", "ignore::pytest.PytestUnknownMarkWarning",
                "--rootdir", tmp_path, "test_probes.py"], cwd=tmp_path,
               env={"PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"})
    out = done.stdout
    assert "3 failed, 3 passed" in out, out + done.stderr
    for name in ("test_unmarked_mpiexec ", "test_unmarked_mpiexec_in_a_shell_line", "test_unmarked_pvbatch"):
        assert f"FAILED test_probes.py::{name.strip()}" in out, out
    assert out.count("is not marked mpi") == 2 and out.count("is not marked paraview") == 1, out
