"""The output directory: a missing one is created (parents too), an unwritable one is refused
before anything runs.  (The other refusals -- empty name, a file, result files that are
directories or links, an existing result without --force -- are in test_bad_inputs.py, on one
rank and under mpiexec -n 2.)"""
import os
from pathlib import Path

import pytest

from commands import CASE2, run_program


def run(out, *extra):
    return run_program(CASE2, "-o", out, "--quiet", "time.end=2", *extra)


@pytest.mark.slow
def test_missing_parents_are_created(tmp_path):
    out = tmp_path / "a" / "b" / "c"
    proc = run(out)
    assert proc.returncode == 0, proc.stderr
    assert (out / "result.h5").is_file() and (out / "tether.xdmf").is_file()


def unwritable_directory(tmp_path):
    """An existing directory this process cannot write into, or None.

    Not root: a directory with mode 0555.  Root ignores permission bits (os.access and open both
    succeed), so a chmod test would be meaningless: then a directory of a read-only or
    pseudo file system (/proc/1) serves, if there is one."""
    if os.geteuid() != 0:
        d = tmp_path / "locked"
        d.mkdir()
        d.chmod(0o555)
        return d
    for candidate in ("/proc/1", "/sys/fs"):
        if os.path.isdir(candidate) and not os.access(candidate, os.W_OK):
            return Path(candidate)
    return None


@pytest.mark.slow
@pytest.mark.parametrize("below", [False, True])
def test_unwritable_directory_is_refused(tmp_path, below):
    locked = unwritable_directory(tmp_path)
    if locked is None:
        pytest.skip("running as root and no read-only directory found: root writes everywhere")
    out = locked / "new" if below else locked
    before = sorted(os.listdir(locked))
    try:
        proc = run(out)
    finally:
        if os.geteuid() != 0:
            locked.chmod(0o755)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("tts-petsc: error: ")
    assert "not writable" in lines[0] and "Traceback" not in proc.stderr
    assert sorted(os.listdir(locked)) == before
