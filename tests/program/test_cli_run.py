"""The program as a user runs it: outputs are never silently overwritten, and an interrupted run
(SIGTERM from a batch system's time limit, or Ctrl-C) leaves readable outputs."""
import os
import signal
import subprocess
import xml.etree.ElementTree as ET

import h5py
import pytest

from commands import CASE2, REPO, program
from events import wait_for_outputs


def command(out, *extra):
    return program(CASE2, "-o", out, "--quiet", *extra)


@pytest.mark.slow
def test_existing_result_is_not_overwritten_without_force(tmp_path):
    out = tmp_path / "run"
    first = subprocess.run(command(out, "time.end=20"), capture_output=True, text=True, timeout=120, cwd=REPO)
    assert first.returncode == 0, first.stderr
    stamp = (out / "result.h5").stat().st_mtime_ns
    second = subprocess.run(command(out, "time.end=20"), capture_output=True, text=True, timeout=120, cwd=REPO)
    assert second.returncode == 2
    assert "--force" in second.stderr and "Traceback" not in second.stderr
    assert (out / "result.h5").stat().st_mtime_ns == stamp
    third = subprocess.run(command(out, "time.end=10", "--force"), capture_output=True, text=True, timeout=120, cwd=REPO)
    assert third.returncode == 0, third.stderr
    with h5py.File(out / "result.h5") as f:
        assert f["time"][-1] == 10.0


@pytest.mark.slow
def test_sigterm_leaves_readable_outputs(tmp_path):
    out = tmp_path / "run"
    # An output every second, committed in batches; 196,000 steps of 0.05 s.  The signal comes
    # once more than ten outputs are committed (so the run is well past its set-up).
    proc = subprocess.Popen(command(out, "time.output=1", "time.dt=0.05"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, cwd=REPO)
    wait_for_outputs(out / "result.h5", proc, outputs=11)
    os.killpg(proc.pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    with h5py.File(out / "result.h5") as f:
        assert f.attrs["status"] == "interrupted"
        t = f["time"][:]
        assert len(t) > 10 and t[-1] < 9800.0
        assert f["libration/alpha"].shape[0] == len(t)
        assert f["tether/node_offset"][-1] == f["tether/material_coordinate"].shape[0]
    grids = ET.parse(out / "tether.xdmf").getroot().iter("Grid")
    assert sum(1 for g in grids if g.get("GridType") == "Uniform") >= len(t) - 1
