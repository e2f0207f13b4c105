"""Hooks that keep and show what the steps cost: :class:`SolverStatistics` (the per-step records
of ``/solver``) and :class:`Progress` (a line every 10 s of wall time)."""
from __future__ import annotations

import time as wallclock

from .base import Hook


class SolverStatistics(Hook):
    """The per-step records of ``/solver`` (time, dt, Newton and linear iterations, converged
    reason, wall time), from each step's :class:`~tts_petsc.stepping.StepRecord`, kept until
    taken (:meth:`take`)."""

    FIELDS = ("time", "dt", "newton_iterations", "linear_iterations", "converged_reason", "wall_time")

    def __init__(self):
        self.records = {k: [] for k in self.FIELDS}
        self._start = wallclock.perf_counter()

    def start(self, view):
        self._start = wallclock.perf_counter()

    def step(self, view):
        step = view.step
        r = self.records
        r["time"].append(step.end)
        r["dt"].append(step.length)
        r["newton_iterations"].append(step.newton_iterations)
        r["linear_iterations"].append(step.linear_iterations)
        r["converged_reason"].append(step.converged_reason)
        r["wall_time"].append(wallclock.perf_counter() - self._start)

    def take(self) -> dict:
        """The records since the last call (and forget them)."""
        taken = {k: list(v) for k, v in self.records.items()}
        for v in self.records.values():
            v.clear()
        return taken


class Progress(Hook):
    """One line every ``seconds`` of wall time (rank 0)."""

    def __init__(self, seconds=10.0):
        self.seconds = seconds
        self._start = self._last = wallclock.perf_counter()

    def start(self, view):
        self._start = self._last = wallclock.perf_counter()

    def step(self, view):
        now = wallclock.perf_counter()
        if now - self._last <= self.seconds:
            return
        self._last = now
        t, end = view.time, view.scene.time.end
        step = f" (dt {view.step.length:.3g} s, {view.step_rejections} rejected)" if view.error_controlled else ""
        view.print(f"  t = {t:10.2f} s / {end:g} s ({100 * t / end:5.1f} %), step {view.steps}{step}, "
                   f"{view.nodes.count - 1} elements, {len(view.remesh_events)} remesh events, "
                   f"{now - self._start:7.1f} s wall")
