"""Faults (README "What survives a fault"): kill -9 at random times, repeated signals, a full disk,
a dead run told from a live one, restart on another number of ranks, failures under MPI.

Each case runs the program as a user would (a subprocess), and checks the files it leaves."""
import os
import random
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

from tts_petsc.io.results import open_result

from commands import CASE2, LIBRATION, TIMEOUT, mpiexec, program, program_env
from commands import error_lines as our_errors
from events import wait_for_heartbeat_after, wait_for_outputs, wait_until

CASE2, LIBRATION = str(CASE2), str(LIBRATION)


def kill_everything_writing(proc, out):
    """SIGKILL mpiexec's process group and every process whose command line names ``out``
    (Open MPI may start the ranks outside mpiexec's group), and wait until none is left."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    for _ in range(100):
        found = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
        if not found:
            return
        for pid in found:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)
    raise AssertionError(f"processes writing {out} survived SIGKILL")


def check_consistent(path, climbers=True):
    """Readable; every per-output dataset holds at least len(/time) rows, /time strictly
    increasing and finite (no garbage rows), the committed rows finite.  Returns (file attrs, time)."""
    with open_result(path) as f:
        t = f["time"][()]
        assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0), t[-5:]
        n = len(t)
        for name in ("libration/alpha", "energy/total", "cm/radius") + (("climbers/drive_force",) if climbers else ()):
            rows = f[name][:n]
            assert len(rows) == n and np.all(np.isfinite(rows)), name
        offsets = f["tether/node_offset"][()]
        assert len(offsets) >= n + 1 and f["tether/material_coordinate"].shape[0] >= offsets[n]
        return dict(f.attrs), t, f["heartbeat"][()]


@pytest.mark.timeout(600)
@pytest.mark.slow
def test_kill_9_at_random_times_leaves_readable_files_and_restart_completes(tmp_path):
    rng = random.Random(20261215)
    for trial in range(4):
        out = tmp_path / f"run{trial}"
        # The kill comes once a random number of the 9,801 outputs are committed, at a random
        # moment of the writer's cycle after that (the first output: a file as young as it gets).
        proc = subprocess.Popen(program(CASE2, "-o", out, "--quiet", "time.output=1", "--checkpoint-every", "0.5"),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wait_for_outputs(out / "result.h5", proc, outputs=1 if trial == 0 else rng.randint(1, 5000))
        time.sleep(rng.uniform(0.0, 0.05))
        if proc.poll() is not None:
            pytest.fail(f"the run ended before the kill: {proc.stderr.read()}")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        attrs, t, heartbeat = check_consistent(out / "result.h5")
        if attrs["status"] == "completed":                          # the run ended before the kill
            continue
        assert attrs["status"] == "running" and heartbeat[1] <= t[-1] + 1.0
        done = subprocess.run(program("--restart", out, "--quiet"), capture_output=True, text=True, timeout=TIMEOUT)
        if not (out / "checkpoint.h5").exists():                   # killed before the first one
            assert done.returncode == 2 and "no checkpoint.h5" in done.stderr
            continue
        assert done.returncode == 0, done.stderr
        attrs, t, _ = check_consistent(out / "result.h5")
        assert attrs["status"] == "completed"
        np.testing.assert_allclose(t, np.arange(9801.0), rtol=0, atol=1e-6)   # every output, once
        with h5py.File(out / "tether.h5", "r") as f:                # recovered, then appended
            assert len(f["time"]) == 9801


@pytest.mark.slow
def test_a_live_run_beats_and_a_killed_one_does_not(tmp_path):
    out = tmp_path / "run"
    # 490,000 steps (~50 s with the compiled assembly, ~0.1 ms a step): still running at the kill.
    proc = subprocess.Popen(program(CASE2, "-o", out, "--quiet", "time.dt=0.02", "time.output=500"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        first = wait_for_outputs(out / "result.h5", proc)
        second = wait_for_heartbeat_after(out / "result.h5", proc, first)   # wall clock and simulated time advance
        check_consistent(out / "result.h5")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    attrs, _, beat = check_consistent(out / "result.h5")
    assert attrs["status"] == "running" and beat[0] >= second[0]
    time.sleep(1.0)                                           # the writer is dead: any wait will do
    np.testing.assert_array_equal(check_consistent(out / "result.h5")[2], beat)   # no longer beating
    assert time.time() - beat[0] >= 1.0


@pytest.mark.slow
def test_repeated_signals_leave_a_consistent_interrupted_result(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(program(CASE2, "-o", out, "--quiet", "time.output=1", "time.dt=0.05"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_outputs(out / "result.h5", proc)                 # the run has started its outputs
    for _ in range(5):                                        # an impatient user, or a batch system
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.count("tts-petsc: error:") == 1 and "--restart" in stderr and "Traceback" not in stderr
    with h5py.File(out / "result.h5", "r") as f:              # closed cleanly: a plain open works
        n = len(f["time"])
        assert f.attrs["status"] == "interrupted"
        assert all(f[name].shape[0] == n for name in ("libration/alpha", "energy/total", "cm/radius"))
        assert f["tether/node_offset"].shape[0] == n + 1
    with h5py.File(out / "checkpoint.h5", "r") as f:
        assert f.attrs["outputs"] == n


@pytest.mark.slow
@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_full_disk_gives_one_line_exit_4_and_keeps_what_was_written(small_disk, ranks):
    out = small_disk / "run"
    # 400 elements, an output every step: ~70 kB an output, the disk is full after ~100 outputs.
    command = mpiexec(program(LIBRATION, "-o", out, "--quiet", "time.output=1", "tether.elements=400"), ranks)
    done = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT, env=program_env())
    assert done.returncode == 4, done.stderr[-2000:]
    errors = our_errors(done.stderr, ranks)
    assert len(errors) == 1, done.stderr[-2000:]
    assert "disk full" in errors[0] or "No space" in errors[0]
    attrs, t, _ = check_consistent(out / "result.h5", climbers=False)
    assert len(t) > 10 and t[-1] < 200.0
    assert attrs["status"] in ("failed", "running")          # "failed" when the attribute fitted


@pytest.mark.slow
@pytest.mark.mpi
def test_two_ranks_then_restart_on_one_rank(tmp_path):
    """A run on 2 ranks that ends at 300 s, extended on 1 rank to 600 s, equals a 1-rank run to
    600 s (backward Euler: to the Newton tolerance)."""
    scene = LIBRATION
    common = ["--quiet", "-ts_type", "beuler", "time.output=10"]
    first = subprocess.run(mpiexec(program(scene, "-o", tmp_path / "cut", *common, "time.end=300")),
                           capture_output=True, text=True, timeout=TIMEOUT, env=program_env())
    assert first.returncode == 0, first.stderr
    second = subprocess.run(program("--restart", tmp_path / "cut", "--quiet", "time.end=600", "-ts_type", "beuler"),
                            capture_output=True, text=True, timeout=TIMEOUT)
    assert second.returncode == 0, second.stderr
    whole = subprocess.run(program(scene, "-o", tmp_path / "whole", *common, "time.end=600"),
                           capture_output=True, text=True, timeout=TIMEOUT)
    assert whole.returncode == 0, whole.stderr
    with h5py.File(tmp_path / "cut" / "result.h5", "r") as a, h5py.File(tmp_path / "whole" / "result.h5", "r") as b:
        np.testing.assert_array_equal(a["time"][()], b["time"][()])
        assert a.attrs["mpi_size"] == 1                       # the last writer's provenance
        alpha_a, alpha_b = a["libration/alpha"][()], b["libration/alpha"][()]
        assert np.abs(alpha_a - alpha_b).max() <= 1e-9 * np.abs(alpha_b).max()
        assert np.abs(alpha_b).max() > 1e-3                    # a librating tether, not a constant


@pytest.mark.slow
@pytest.mark.mpi
def test_solver_failure_under_mpi_ends_both_ranks_with_one_line(tmp_path):
    done = subprocess.run(mpiexec(program(CASE2, "-o", tmp_path / "run", "--quiet", "-snes_max_it", "1")),
                          capture_output=True, text=True, timeout=60, env=program_env())
    assert done.returncode == 3, done.stderr
    errors = our_errors(done.stderr, 2)
    assert len(errors) == 1 and "DIVERGED_MAX_IT" in errors[0], done.stderr


@pytest.mark.slow
@pytest.mark.mpi
def test_sigterm_to_an_mpi_job_stops_both_ranks_after_the_same_step(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(mpiexec(program(CASE2, "-o", out, "--quiet", "time.output=1",
                                                     "time.dt=0.25")),          # ~39,000 steps: still running at 4 s
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=program_env(),
                            start_new_session=True)
    wait_for_outputs(out / "result.h5", proc)
    # SIGTERM to the ranks, as a batch system signals its tasks (signalling mpiexec too lets Open
    # MPI SIGKILL ranks that are still finishing their step).
    ranks = [int(pid) for pid in subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "--", f"-o {out}"],
                                                capture_output=True, text=True).stdout.split()]
    assert len(ranks) == 2, ranks
    for pid in ranks:
        os.kill(pid, signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    # The ranks exit 130; Open MPI's mpiexec, signalled itself, reports 1 for the job.
    assert proc.returncode in (130, 1), stderr[-2000:]
    errors = our_errors(stderr, 2)
    assert len(errors) == 1 and "interrupted at t =" in errors[0]
    with h5py.File(out / "result.h5", "r") as f:
        assert f.attrs["status"] == "interrupted"
        n = len(f["time"])
    with h5py.File(out / "checkpoint.h5", "r") as f:
        assert f.attrs["outputs"] == n


@pytest.mark.slow
@pytest.mark.mpi
def test_kill_9_of_an_mpi_job_leaves_readable_files(tmp_path):
    """Every rank killed at once (a node lost): result.h5 and, after recover, every XDMF grid
    readable by plain h5py."""
    from tts_petsc.io.xdmf import recover
    out = tmp_path / "run"
    proc = subprocess.Popen(mpiexec(program(CASE2, "-o", out, "--quiet", "time.output=1",
                                                     "time.dt=0.25")),          # ~39,000 steps: still running at 4 s
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=program_env(),
                            start_new_session=True)
    wait_for_outputs(out / "result.h5", proc)
    wait_until(lambda: (out / "tether.xdmf").exists(), "tether.xdmf", proc)
    kill_everything_writing(proc, out)
    _, t, _ = check_consistent(out / "result.h5")
    recover(out)
    with h5py.File(out / "tether.h5", "r") as f:
        steps = len(f["time"])
    grids = (out / "tether.xdmf").read_text().count('GridType="Uniform"')
    assert steps >= 1 and grids == steps and steps >= len(t) - 1


@pytest.mark.slow
def test_full_disk_then_free_space_then_restart_completes(small_disk):
    """The disk fills within seconds (long before the 60 s checkpoint interval): the checkpoint
    written after the first step is there, so freeing space (here: a larger tmpfs) and
    --restart finishes the run with every output once."""
    out = small_disk / "run"
    scene = LIBRATION
    common = ["time.output=1", "tether.elements=400"]
    done = subprocess.run(program(scene, "-o", out, "--quiet", *common), capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert done.returncode == 4, done.stderr[-2000:]
    assert (out / "checkpoint.h5").exists()
    grown = subprocess.run(["mount", "-o", "remount,size=256m", str(small_disk)], capture_output=True, text=True)
    assert grown.returncode == 0, grown.stderr
    done = subprocess.run(program("--restart", out, "--quiet"), capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr[-2000:]
    attrs, t, _ = check_consistent(out / "result.h5", climbers=False)
    assert attrs["status"] == "completed"
    np.testing.assert_array_equal(t, np.arange(201.0))
