"""One benchmark run in memory and its error measures: `Run`, `run_scene`, the libration and
position errors against a reference run at common output times, and the timers a run's cost is
split with.  Shared by every ``tts-petsc bench`` study."""
from __future__ import annotations

import os
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from ..cli_agree import Refusal
from ..driver import Simulation
from ..scene import scene_from_dict

SCALE_ENV = "TTS_BENCH_SCALE"
CASE2_SCENE = Path(__file__).resolve().parents[2] / "runs" / "paper" / "case2_up.toml"
INTEGRATORS = {
    "beuler": {"ts_type": "beuler"},
    "bdf2": {"ts_type": "bdf", "ts_bdf_order": "2"},
    "theta0.6": {"ts_type": "theta", "ts_theta_theta": "0.6"},
    "midpoint": {"ts_type": "theta", "ts_theta_theta": "0.5"},
}


def time_scale() -> float:
    """``TTS_BENCH_SCALE`` as a positive float (default 1)."""
    text = os.environ.get(SCALE_ENV, "1.0")
    try:
        scale = float(text)
    except ValueError:
        scale = -1.0
    if not (scale > 0 and np.isfinite(scale)):
        raise Refusal(f"{SCALE_ENV}={text!r}: must be a positive number (1: the full benchmark)")
    return scale


# ---------------------------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------------------------


@dataclass
class Run:
    """One benchmark run: cost, output-time series, or the failure message."""
    label: dict
    wall: float = float("nan")
    steps: int = 0
    newton: int = 0
    substeps: int = 0                  # integration steps: a lumped run's explicit sub-steps, else ``steps``
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    alpha: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))    # (nt, lines), rad
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))  # (nt, bodies, 3), m
    rejections: int = 0                                                    # adaptive steps rejected
    energy_residual: float = float("nan")                                  # max |E - E0 - W|, J
    tension: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (nt, points), N; if measured
    events: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)                            # in force for the run
    timers: dict = field(default_factory=dict)                             # name -> [calls, s]
    error: str | None = None


def event_totals(names) -> dict:
    """PETSc log event name -> (calls, s) so far, for the events ``names``."""
    info = {}
    for name in names:
        p = PETSc.Log.Event(name).getPerfInfo()
        info[name] = (int(p["count"]), float(p["time"]))
    return info


def run_scene(data: dict, options: dict, label: dict, events=(), force=True, hooks=()) -> Run:
    """Run the scene ``data`` (a ``Scene.to_dict()``-style dict) with the PETSc ``options`` as its
    ``[petsc]`` table; with ``force`` they are also this run's options, winning over the command
    line (:class:`~tts_petsc.driver.Simulation` ``options``); ``hooks``: user hooks of the run
    (:meth:`~tts_petsc.driver.Simulation.run`).  No files are written."""
    run = Run(label=label)
    data = dict(data, petsc=dict(options))
    sim = Simulation(scene_from_dict(data), options=options if force else None)
    if events:
        # Where the time outside TSStep goes: the loop's step (TSStep and the state's copies and
        # norm around it) and its outputs (diagnostics and output hooks), timed on this instance.
        for name, attr in (("step", "step"), ("outputs", "_output")):
            setattr(sim, attr, _timed(run.timers, name, getattr(sim, attr)))
    try:
        run.options = dict(sim.options)
        before = event_totals(events)
        result = sim.run(None, progress=False, raise_on_failure=False, hooks=hooks)
        if not result.ok:
            run.error = result.reason
            run.steps = result.steps
            return run
        after = event_totals(events)
        run.events = {k: (after[k][0] - before[k][0], after[k][1] - before[k][1]) for k in events}
        run.wall, run.steps, run.newton = result.wall_time, result.steps, result.newton_iterations
        run.substeps = integration_steps(sim, result.steps)
        run.rejections = int(result.figures.get("step_rejections", 0))
        if len(result.times):
            run.times = result.times
            run.alpha = result.alpha
            # The satellites and the climbers, orbital frame: what time.tolerance promises.
            run.positions = np.concatenate([result.series["satellites/position_orbital"],
                                            result.series["climbers/position_orbital"]], axis=1)
            energy, work = result.energy_total, result.drive_work
            run.energy_residual = float(np.max(np.abs(energy - energy[0] - work)))
        return run
    finally:
        sim.close()


def integration_steps(sim, steps: int) -> int:
    """The integration steps of ``sim``'s run: on the lumped-mass level the explicit sub-steps its
    chain counted (:attr:`tts_petsc.explicit.chain.LumpedChain.steps`: those since the chain was
    last built, so a run with divides or merges counts from its last one), else ``steps`` (the
    TS steps)."""
    chain = getattr(getattr(getattr(sim, "stepper", None), "context", None), "chain", None)
    return int(chain.steps) if chain is not None else int(steps)


def _timed(timers: dict, name: str, function):
    """``function`` counting its calls and wall time into ``timers[name]``."""
    timers[name] = [0, 0.0]

    def timed(*args, **kwargs):
        started = wallclock.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            timers[name][0] += 1
            timers[name][1] += wallclock.perf_counter() - started
    return timed


def _common_times(run: Run, ref: Run, t_max: float | None = None):
    """(keep, k): the outputs of ``run`` at a time ``ref`` has too (t < t_max if given), and the
    index of that time in ``ref``; None if either run has none."""
    if run.error or ref.error or not len(run.times) or not len(ref.times):
        return None
    k = np.clip(np.searchsorted(ref.times, run.times), 0, len(ref.times) - 1)
    k_low = np.clip(k - 1, 0, len(ref.times) - 1)
    k = np.where(np.abs(ref.times[k_low] - run.times) < np.abs(ref.times[k] - run.times), k_low, k)
    keep = np.abs(ref.times[k] - run.times) <= 1e-6 * np.maximum(1.0, np.abs(run.times))
    if t_max is not None:
        keep &= run.times < t_max
    return (keep, k) if keep.any() else None


def position_error(run: Run, ref: Run) -> float:
    """Max over common output times and over the satellites and climbers of |X - X_ref| (orbital
    frame), m: the measure ``time.tolerance`` promises."""
    common = _common_times(run, ref)
    if common is None:
        return float("nan")
    keep, k = common
    return float(np.abs(run.positions[keep] - ref.positions[k[keep]]).max())


def alpha_error(run: Run, ref: Run, t_max: float | None = None) -> np.ndarray:
    """Per-line max over common output times (t < t_max if given) of |alpha - alpha_ref|, degrees."""
    common = _common_times(run, ref, t_max)
    if common is None:
        return np.full(max(run.alpha.shape[1] if run.alpha.ndim == 2 else 0, 1), np.nan)
    keep, k = common
    d = run.alpha[keep] - ref.alpha[k[keep]]
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return np.degrees(np.abs(d).max(axis=0))


def tension_error(run: Run, ref: Run) -> float:
    """Max over common output times and over the measured points of |T - T_ref| (``Run.tension``), N."""
    common = _common_times(run, ref)
    if common is None or run.tension.shape[1:] != ref.tension.shape[1:] or not run.tension.size:
        return float("nan")
    keep, k = common
    return float(np.abs(run.tension[keep] - ref.tension[k[keep]]).max())


def with_time_grid(data: dict, end: float, dt: float, output: float, tolerance=None, dt_max=None) -> dict:
    """The scene dict ``data`` with its ``[time]`` table replaced (s; ``tolerance`` m: adaptive)."""
    time = {"end": end, "dt": dt, "output": output}
    if tolerance is not None:
        time.update(tolerance=tolerance, dt_max=dt_max)
    return dict(data, time=time)

