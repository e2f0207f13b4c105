"""Waiting for what a running program does, not for a guess at how long it takes.

A test that signals or kills a run waits for an event first: a file appearing, ``result.h5``
committing its outputs up to a simulated time (its ``/heartbeat``).  A limit on the wait is only
a safety net against a hang (generous, so that a loaded machine passes); the run being waited for
ending first fails the test with its standard error.  In-process runs stop at a simulated
time with :class:`StopAt`.
"""
import time
from pathlib import Path

import numpy as np

from tts_petsc import Hook

#: Seconds any single wait may take before the test fails (a hang, not a slow machine).
WAIT_LIMIT = 300.0
POLL = 0.02


def _stderr_of(proc):
    stream = getattr(proc, "stderr", None)
    if stream is None:
        return ""
    try:
        return stream.read() or ""
    except (OSError, ValueError):
        return ""


def wait_until(predicate, what, proc=None, limit=WAIT_LIMIT):
    """Poll ``predicate()`` until it returns something other than None or False, and return that.
    Fails when ``proc`` (a Popen) ends first, or after ``limit`` seconds."""
    deadline = time.monotonic() + limit
    while True:
        value = predicate()
        if value is not None and value is not False:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the run ended (exit {proc.returncode}) before {what}: "
                                 f"{_stderr_of(proc)[-2000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"waited {limit:g} s for {what}")
        time.sleep(POLL)


def wait_for_file(path, proc, limit=WAIT_LIMIT):
    """Wait until ``path`` exists."""
    return wait_until(lambda: True if Path(path).exists() else None, f"{path} to appear", proc, limit)


def committed(path):
    """``(heartbeat, outputs)`` of a ``result.h5`` being written: the heartbeat (wall-clock time,
    simulated time) and the number of committed outputs; None while the file cannot be read yet
    (absent, being created)."""
    import h5py

    from tts_petsc.io.results import open_result
    try:
        with open_result(path) as f:
            beat = f["heartbeat"][()] if "heartbeat" in f else None
            outputs = len(f["time"]) if "time" in f else 0
    except (OSError, KeyError, RuntimeError):
        return None
    if beat is None:
        return None
    return np.asarray(beat, dtype=float), outputs


def wait_for_outputs(path, proc, outputs=1, limit=WAIT_LIMIT):
    """Wait until ``result.h5`` at ``path`` holds at least ``outputs`` committed outputs; returns
    its heartbeat then."""
    def enough():
        state = committed(path)
        return state[0] if state is not None and state[1] >= outputs else None
    return wait_until(enough, f"{outputs} committed outputs in {path}", proc, limit)


def wait_for_heartbeat_after(path, proc, beat, limit=WAIT_LIMIT):
    """Wait until the heartbeat of ``result.h5`` moves past ``beat`` in wall-clock and simulated
    time; returns the new heartbeat."""
    def moved():
        state = committed(path)
        if state is None:
            return None
        new = state[0]
        return new if new[0] > beat[0] and new[1] > beat[1] else None
    return wait_until(moved, f"the heartbeat of {path} to advance", proc, limit)


class StopAt(Hook):
    """Ask the run to stop (as SIGTERM does: outputs flushed, a checkpoint) after the first step
    that reaches simulated time ``t`` (s)."""

    def __init__(self, t):
        self.t = t

    def step(self, view):
        if view.time >= self.t:
            view.request_stop()
