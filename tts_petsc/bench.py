"""Benchmarks: ``tts-petsc bench case2``, ``tradeoff``, ``sweep`` and ``scaling`` (README "Benchmarks").

``case2``
    The paper's Case 2 scene (``runs/paper/case2_up.toml``: BDF2, dt = 1 s, 9,800 s) without
    outputs written: wall time, steps, Newton iterations, time per step, where the time goes
    (PETSc log events, and the time outside ``TSStep``: monitors and outputs), and the libration
    error against a converged run (dt = 0.25 s) per line, over the whole run and over t < 9000 s;
    then the same scene with error-controlled steps (``time.tolerance`` = :data:`CASE2_TOLERANCE`)
    beside it: steps, wall time, libration and position errors.

``tradeoff``
    Libration (and position) error against wall time over (a) the time step, fixed and
    error-controlled (``time.tolerance``), (b) the integrator, (c) the element count (a tether
    without climbers: a fixed mesh cannot let a climber cross a normal node).

``sweep``
    ``tts-petsc sweep`` of 8 Case 2 members of unequal cost on 1 and on 2 ranks (groups of 1):
    wall times and the speed-up.

``scaling``
    Cost per time step, set-up time and peak memory from 1e2 to 1e5 elements on 1 and 2 ranks (a
    Case 2 tether without climbers), each point a fresh process (``mpiexec -n 2`` for 2 ranks).

The environment variable ``TTS_BENCH_SCALE`` (default 1) multiplies every simulated time span
(and the steps of ``scaling``; the tests run a tiny version).  Output times are common to all runs of a study, so errors are
differences at equal times.  PETSc options given on the command line apply to every run except
the ones a study sets (the integrator).
"""
from __future__ import annotations

import os
import platform
import sys
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from .driver import Simulation
from .hooks import Hook
from .scene import load_scene, scene_from_dict

SCALE_ENV = "TTS_BENCH_SCALE"
CASE2_SCENE = Path(__file__).resolve().parent.parent / "runs" / "paper" / "case2_up.toml"
CASE2_NEAR_MAIN = 9000.0        # s: after this the climber is within 900 m of the main satellite
LOG_EVENTS = ("TSStep", "SNESSolve", "SNESFunctionEval", "SNESJacobianEval", "KSPSetUp", "KSPSolve",
              "PCSetUp", "MatLUFactorSym", "MatLUFactorNum", "MatSolve")
INTEGRATORS = {
    "beuler": {"ts_type": "beuler"},
    "bdf2": {"ts_type": "bdf", "ts_bdf_order": "2"},
    "theta0.6": {"ts_type": "theta", "ts_theta_theta": "0.6"},
    "midpoint": {"ts_type": "theta", "ts_theta_theta": "0.5"},
}
COLUMNS = ("study", "integrator", "dt s", "elements", "wall s", "steps", "max|d alpha| deg",
           "|E-E0-W| J", "max|dX| m")
_WIDTHS = (10, 10, 6, 8, 8, 7, 16, 11, 10)
#: Columns of the error-controlled rows (``time.tolerance``): the tolerance promises max|dX|.
ADAPT_COLUMNS = ("study", "integrator", "tol m", "dt_max s", "wall s", "steps", "rejected", "max|dX| m",
                 "max|d alpha| deg", "|E-E0-W| J")
_ADAPT_WIDTHS = (10, 10, 6, 8, 8, 7, 8, 10, 16, 11)
#: Tolerances of the error-controlled rows of ``bench tradeoff`` (m) and their largest step (s).
TRADEOFF_TOLERANCES = (0.3, 0.1, 0.03, 0.01)
ADAPT_DT_MAX = 5.0
#: ``bench case2``'s error-controlled run: the tolerance (m) that gives 0.01 deg against the
#: converged run (README "Benchmarks"), its largest step (s, the output interval).
CASE2_TOLERANCE = 0.07


def _print(*args):
    if PETSc.COMM_WORLD.rank == 0:
        print(*args, flush=True)


def time_scale() -> float:
    """``TTS_BENCH_SCALE`` as a positive float (default 1)."""
    text = os.environ.get(SCALE_ENV, "1.0")
    try:
        scale = float(text)
    except ValueError:
        scale = -1.0
    if not (scale > 0 and np.isfinite(scale)):
        raise SystemExit(f"tts-petsc: error: {SCALE_ENV}={text!r}: must be a positive number")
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
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    alpha: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))    # (nt, lines), rad
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))  # (nt, bodies, 3), m
    rejections: int = 0                                                    # adaptive steps rejected
    energy_residual: float = float("nan")                                  # max |E - E0 - W|, J
    events: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)                            # in force for the run
    timers: dict = field(default_factory=dict)                             # name -> [calls, s]
    error: str | None = None


def _perf(names):
    info = {}
    for name in names:
        p = PETSc.Log.Event(name).getPerfInfo()
        info[name] = (int(p["count"]), float(p["time"]))
    return info


def run_scene(data: dict, options: dict, label: dict, events=(), force=True) -> Run:
    """Run the scene ``data`` (a ``Scene.to_dict()``-style dict) with the PETSc ``options`` as its
    ``[petsc]`` table; with ``force`` they are also this run's options, winning over the command
    line (:class:`~tts_petsc.driver.Simulation` ``options``).  No files are written."""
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
        before = _perf(events)
        result = sim.run(None, progress=False, raise_on_failure=False)
        if not result.ok:
            run.error = result.reason
            run.steps = result.steps
            return run
        after = _perf(events)
        run.events = {k: (after[k][0] - before[k][0], after[k][1] - before[k][1]) for k in events}
        run.wall, run.steps, run.newton = result.wall_time, result.steps, result.newton_iterations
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
        sim.ts.destroy()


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


# ---------------------------------------------------------------------------------------------
# Printing
# ---------------------------------------------------------------------------------------------


def machine_lines() -> list[str]:
    """nproc, CPU model and library versions, one item a line."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:
        nproc = os.cpu_count()
    import petsc4py
    petsc = ".".join(str(v) for v in PETSc.Sys.getVersion())
    return [f"machine: {nproc} cores available ({os.cpu_count()} online), {cpu}, {platform.machine()}, "
            f"{platform.system()} {platform.release()}",
            f"software: Python {platform.python_version()}, numpy {np.__version__}, PETSc {petsc}, "
            f"petsc4py {petsc4py.__version__}, {PETSc.COMM_WORLD.size} MPI rank(s)"]


def _fmt(value, spec):
    if value is None:
        return "-"
    if isinstance(value, float) and not np.isfinite(value):
        return "-"
    return format(value, spec)


def table_header() -> str:
    return "  ".join(name.rjust(w) if i >= 2 else name.ljust(w)
                     for i, (name, w) in enumerate(zip(COLUMNS, _WIDTHS)))


def table_row(run: Run, error_deg, note: str = "", position_m=None) -> str:
    lab = run.label
    cells = [lab["study"], lab["integrator"], _fmt(float(lab["dt"]), "g"), str(lab["elements"]),
             _fmt(run.wall, ".2f"), str(run.steps) if not run.error else f"{run.steps}!",
             note or _fmt(float(error_deg), ".3e"), _fmt(run.energy_residual, ".3e"),
             "-" if note else _fmt(position_m, ".3e")]
    line = "  ".join(c.rjust(w) if i >= 2 else c.ljust(w) for i, (c, w) in enumerate(zip(cells, _WIDTHS)))
    if run.error:
        line += f"   FAILED: {run.error}"
    return line


def adapt_header() -> str:
    return "  ".join(name.rjust(w) if i >= 2 else name.ljust(w)
                     for i, (name, w) in enumerate(zip(ADAPT_COLUMNS, _ADAPT_WIDTHS)))


def adapt_row(run: Run, ref: Run) -> str:
    """A row of an error-controlled run (``run.label``: tolerance, dt_max) against ``ref``."""
    lab = run.label
    cells = [lab["study"], lab["integrator"], _fmt(float(lab["tolerance"]), "g"), _fmt(float(lab["dt_max"]), "g"),
             _fmt(run.wall, ".2f"), str(run.steps) if not run.error else f"{run.steps}!", str(run.rejections),
             _fmt(position_error(run, ref), ".3e"), _fmt(float(alpha_error(run, ref).max()), ".3e"),
             _fmt(run.energy_residual, ".3e")]
    line = "  ".join(c.rjust(w) if i >= 2 else c.ljust(w) for i, (c, w) in enumerate(zip(cells, _ADAPT_WIDTHS)))
    if run.error:
        line += f"   FAILED: {run.error}"
    return line


def _scaled_time(data: dict, end: float, dt: float, output: float, tolerance=None, dt_max=None) -> dict:
    time = {"end": end, "dt": dt, "output": output}
    if tolerance is not None:
        time.update(tolerance=tolerance, dt_max=dt_max)
    return dict(data, time=time)


# ---------------------------------------------------------------------------------------------
# bench case2
# ---------------------------------------------------------------------------------------------


def case2(scale: float | None = None, dt_ref: float = 0.25, scene_path=CASE2_SCENE):
    """The paper's Case 2 run: cost, where the time goes, libration error against dt_ref."""
    scale = time_scale() if scale is None else scale
    started = wallclock.perf_counter()
    scene = load_scene(str(scene_path))
    data = scene.to_dict()
    end = scene.time.end * scale
    data = _scaled_time(data, end, scene.time.dt, scene.time.output)
    options = scene.petsc_options()
    _print("tts-petsc bench case2")
    for line in machine_lines():
        _print(line)
    _print(f"scene: {scene_path.name if hasattr(scene_path, 'name') else scene_path}: "
           f"{scene.tether.elements} elements, {len(scene.climbers)} climber(s), t = 0 .. {end:g} s, "
           f"dt = {scene.time.dt:g} s, output every {scene.time.output:g} s (kept in memory, no files)")
    PETSc.Log.begin()
    label = {"study": "case2", "integrator": "bdf2", "dt": scene.time.dt, "elements": scene.tether.elements}
    run = run_scene(data, options, label, events=LOG_EVENTS, force=False)
    if run.error:
        _print(f"FAILED after {run.steps} steps: {run.error}")
        return run, None
    _print("PETSc options in force: " + " ".join(f"-{k} {v}".rstrip() for k, v in sorted(run.options.items())))
    _print("")
    _print(f"wall time            {run.wall:9.3f} s")
    _print(f"steps                {run.steps:9d}")
    _print(f"Newton iterations    {run.newton:9d}   ({run.newton / max(run.steps, 1):.3f} per step)")
    _print(f"time per step        {1e3 * run.wall / max(run.steps, 1):9.4f} ms")
    _print("")
    _print("where the time goes (PETSc log events over the run, indented under the event that "
           "contains them)")
    _print(f"  {'event':<30}{'count':>8}{'time s':>10}{'% wall':>8}{'us/call':>10}")
    ev = run.events

    def row(name, depth, seconds=None, count=None, note=""):
        if seconds is None:
            count, seconds = ev[name]
        calls = f"{count:>8d}" if count else f"{'':>8}"
        per = f"{1e6 * seconds / count:>10.1f}" if count else f"{'':>10}"
        _print(f"  {'  ' * depth + name:<30}{calls}{seconds:>10.3f}{100 * seconds / run.wall:>8.1f}{per}{note}")

    row("TSStep", 0)
    row("SNESSolve", 1)
    for name in ("SNESFunctionEval", "SNESJacobianEval", "KSPSetUp", "PCSetUp"):
        row(name, 2)
    for name in ("MatLUFactorSym", "MatLUFactorNum"):
        row(name, 3)
    row("KSPSolve", 2)
    row("MatSolve", 3)
    inner = sum(ev[k][1] for k in ("SNESFunctionEval", "SNESJacobianEval", "KSPSetUp", "PCSetUp", "KSPSolve"))
    row("rest of SNESSolve", 2, ev["SNESSolve"][1] - inner, note="   (line search, norms, options)")
    row("rest of TSStep", 1, ev["TSStep"][1] - ev["SNESSolve"][1], note="   (BDF history, predictor)")
    row("outside TSStep", 0, run.wall - ev["TSStep"][1], note="   (hooks, outputs)")
    steps, outputs = run.timers["step"], run.timers["outputs"]
    row("state copies, norm", 1, steps[1] - ev["TSStep"][1], count=steps[0],
        note="   (the loop's step around TSStep)")
    row("outputs", 1, outputs[1], count=outputs[0], note="   (diagnostics gathered, output hooks)")
    row("step hooks, loop", 1, run.wall - steps[1] - outputs[1], note="   (statistics, drive work, ...)")
    _print(f"  ({'%.0f' % (1e6 * (ev['SNESFunctionEval'][1] + ev['SNESJacobianEval'][1]) / max(run.steps, 1))} us "
           f"per step in the Python residual and Jacobian callbacks)")

    ref_label = dict(label, dt=dt_ref)
    ref = run_scene(_scaled_time(data, end, dt_ref, scene.time.output), options, ref_label)
    _print("")
    if ref.error:
        _print(f"reference run (dt = {dt_ref:g} s) FAILED after {ref.steps} steps: {ref.error}")
        return run, ref
    whole = alpha_error(run, ref)
    early = alpha_error(run, ref, CASE2_NEAR_MAIN)
    lines = ["main-climber", "climber-sub"] if run.alpha.shape[1] == 2 else \
        [f"line {i}" for i in range(run.alpha.shape[1])]
    _print(f"accuracy: libration angle alpha against a converged run (BDF2, dt = {dt_ref:g} s: "
           f"{ref.steps} steps, {ref.wall:.1f} s wall), max over the {len(run.times)} output times")
    _print(f"  {'line':<14}{'whole run':>14}{'t < %g s' % CASE2_NEAR_MAIN:>14}")
    for i, name in enumerate(lines):
        _print(f"  {name:<14}{whole[i]:>10.2e} deg{early[i]:>10.2e} deg")
    _print(f"  energy residual max |E - E0 - W|: {run.energy_residual:.3e} J "
           f"(reference: {ref.energy_residual:.3e} J)")
    _print(f"(the last {9800 - CASE2_NEAR_MAIN:g} s have the climber within 900 m of the main "
           f"satellite, where the short line's angle is very sensitive)")
    _print("")
    adaptive = run_scene(_scaled_time(data, end, scene.time.dt, scene.time.output, CASE2_TOLERANCE,
                                      scene.time.output), options,
                         dict(label, study="case2:tol", tolerance=CASE2_TOLERANCE, dt_max=scene.time.output),
                         force=False)
    _print(f"error-controlled steps (time.tolerance = {CASE2_TOLERANCE:g} m, first step {scene.time.dt:g} s, "
           f"time.dt_max = {scene.time.output:g} s), against the same converged run:")
    _print(f"  {'run':<26}{'steps':>8}{'rejected':>10}{'wall s':>9}{'max|d alpha| deg':>18}{'max|dX| m':>12}")
    for name, r in ((f"fixed dt = {scene.time.dt:g} s", run), (f"tolerance {CASE2_TOLERANCE:g} m", adaptive)):
        if r.error:
            _print(f"  {name:<26}FAILED after {r.steps} steps: {r.error}")
            continue
        _print(f"  {name:<26}{r.steps:>8d}{r.rejections:>10d}{r.wall:>9.2f}{alpha_error(r, ref).max():>18.2e}"
               f"{position_error(r, ref):>12.2e}")
    _print(f"bench case2: {wallclock.perf_counter() - started:.1f} s in all")
    return run, ref


# ---------------------------------------------------------------------------------------------
# bench tradeoff
# ---------------------------------------------------------------------------------------------


def tradeoff(scale: float | None = None, dts=(0.5, 1.0, 2.0, 5.0, 10.0), integrators=tuple(INTEGRATORS),
             dt_ref=0.125, elements=(2, 4, 8, 16), elements_ref=32, dt_elements=0.25,
             dt_element_error=(0.5, 1.0), end=3000.0, output=10.0, scene_path=CASE2_SCENE,
             tolerances=TRADEOFF_TOLERANCES, dt_max=ADAPT_DT_MAX):
    """Speed against accuracy over the time step (fixed, and error-controlled at ``tolerances``),
    the integrator and the element count."""
    scale = time_scale() if scale is None else scale
    started = wallclock.perf_counter()
    end = end * scale
    base = load_scene(str(scene_path)).to_dict()
    _print("tts-petsc bench tradeoff")
    for line in machine_lines():
        _print(line)
    _print(f"error: max over output times (every {output:g} s) of |alpha - alpha_ref| over all lines, "
           f"degrees; energy: max over output times of |E - E0 - W|, J")
    runs = {}

    # (a), (b): Case 2 with its climber
    climb = _scaled_time(base, end, dt_ref, output)
    _print("")
    _print(f"(a) time step and (b) integrator: Case 2 (2 elements, climber going up at 1 m/s from "
           f"p = 9900 m), t = 0 .. {end:g} s; reference BDF2 dt = {dt_ref:g} s")
    _print(table_header())
    ref = run_scene(climb, INTEGRATORS["bdf2"], {"study": "ref", "integrator": "bdf2", "dt": dt_ref,
                                                 "elements": base["tether"]["elements"]})
    _print(table_row(ref, 0.0, note="(reference)"))
    if ref.error:
        _print("reference failed: studies (a) and (b) have no error measure")
    _print("")
    _print("(a) time step, BDF2")
    _print(table_header())
    for dt in dts:
        r = run_scene(_scaled_time(base, end, dt, output), INTEGRATORS["bdf2"],
                      {"study": "a:dt", "integrator": "bdf2", "dt": dt, "elements": base["tether"]["elements"]})
        runs[("bdf2", dt)] = r
        _print(table_row(r, alpha_error(r, ref).max(), position_m=position_error(r, ref)))
    _print("")
    _print(f"(a) error-controlled steps, BDF2 (time.tolerance: the position error allowed by the end "
           f"of the run, against max|dX| over the satellites and the climber; first step time.dt = 1 s, "
           f"at most time.dt_max)")
    _print(adapt_header())
    for tolerance in tolerances:
        r = run_scene(_scaled_time(base, end, 1.0, output, tolerance, dt_max), INTEGRATORS["bdf2"],
                      {"study": "a:tol", "integrator": "bdf2", "tolerance": tolerance, "dt_max": dt_max,
                       "elements": base["tether"]["elements"]})
        runs[("tolerance", tolerance)] = r
        _print(adapt_row(r, ref))
    _print("")
    _print("(b) integrator (bdf2 rows repeated from (a))")
    _print(table_header())
    for name in integrators:
        for dt in dts:
            r = runs.get((name, dt))
            if r is None:
                r = run_scene(_scaled_time(base, end, dt, output), INTEGRATORS[name],
                              {"study": "b:integr", "integrator": name, "dt": dt,
                               "elements": base["tether"]["elements"]})
                runs[(name, dt)] = r
            else:
                r = Run(**{**r.__dict__, "label": dict(r.label, study="b:integr")})
            _print(table_row(r, alpha_error(r, ref).max(), position_m=position_error(r, ref)))

    # (c): no climber, librating tether
    free = dict(base, name="case2_libration", climbers=[],
                initial=dict(base["initial"], pitch_deg=5.0))
    _print("")
    _print(f"(c) element count: Case 2 tether with no climber, initial pitch 5 deg, t = 0 .. {end:g} s, "
           f"BDF2 dt = {dt_elements:g} s; reference {elements_ref} elements at the same dt")
    _print(table_header())

    def free_run(n, dt, study):
        return run_scene(_scaled_time(dict(free, tether=dict(free["tether"], elements=n)), end, dt, output),
                         INTEGRATORS["bdf2"], {"study": study, "integrator": "bdf2", "dt": dt, "elements": n})

    eref = free_run(elements_ref, dt_elements, "ref")
    _print(table_row(eref, 0.0, note="(reference)"))
    for n in elements:
        r = free_run(n, dt_elements, "c:elems")
        _print(table_row(r, alpha_error(r, eref).max(), position_m=position_error(r, eref)))
    _print("")
    _print(f"(c) time-step error of the element study: {elements_ref} elements at larger dt against "
           f"dt = {dt_elements:g} s")
    _print(table_header())
    dt_err = {}
    for dt in dt_element_error:
        r = free_run(elements_ref, dt, "c:dt")
        dt_err[dt] = alpha_error(r, eref).max()
        _print(table_row(r, dt_err[dt], position_m=position_error(r, eref)))
    if dt_err:
        dt0 = min(dt_err)
        ratio = dt0 / dt_elements
        _print(f"estimated time-step error of the dt = {dt_elements:g} s runs (BDF2, second order, "
               f"Richardson from dt = {dt0:g} s): {dt_err[dt0] / (ratio ** 2 - 1):.3e} deg")
    _print("")
    _print(f"bench tradeoff: {wallclock.perf_counter() - started:.1f} s in all")
    return runs


# ---------------------------------------------------------------------------------------------
# bench sweep
# ---------------------------------------------------------------------------------------------

#: ``time.end`` of the 8 members of ``bench sweep`` (s of Case 2): costs from 1 to 9.8.
SWEEP_ENDS = (1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0, 8000.0, 9800.0)
#: Time step of the members (s): a sweep resolved to ~1e-5 deg (``bench tradeoff``), whose members
#: cost 0.5-6 s, so that the job's fixed start-up (~1 s: mpiexec, imports of petsc4py and numba)
#: is not most of what is measured (README "Sweeps: tts-petsc bench sweep").
SWEEP_DT = 0.1


def _mpi_environment() -> dict:
    """The environment of a child ``mpiexec``: Open MPI refuses root without its two variables,
    and 2 ranks on fewer cores without oversubscription."""
    env = dict(os.environ)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    return env


def _summary(path: Path) -> list[dict]:
    import csv
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def sweep(scale: float | None = None, ranks=(1, 2), ends=SWEEP_ENDS, scene_path=CASE2_SCENE):
    """``tts-petsc sweep`` of 8 Case 2 members of unequal cost (``time.end`` = ``ends``), run as
    a user runs it (``mpiexec -n N tts-petsc sweep``, groups of 1 rank, files written) on each
    number of ``ranks``: wall time of the whole command, the sum of the members' own wall times,
    the speed-up over the first, and whether the summaries' figures agree."""
    import shutil
    import subprocess
    import tempfile
    from .scene import SceneError
    from .sweep.spec import toml_value
    if PETSc.COMM_WORLD.size > 1:
        raise SceneError("bench sweep starts mpiexec itself: run it as one process (tts-petsc bench sweep)")
    mpiexec = shutil.which("mpiexec")
    if mpiexec is None:
        raise SceneError("bench sweep needs mpiexec on the PATH (apt-get install openmpi-bin)")
    scale = time_scale() if scale is None else scale
    ends = [round(end * scale, 6) for end in ends]
    _print("tts-petsc bench sweep")
    for line in machine_lines():
        _print(line)
    _print(f"sweep: {len(ends)} members of {Path(scene_path).name} (BDF2, dt = {SWEEP_DT:g} s, outputs every 10 s "
           f"written), time.end = {', '.join(f'{e:g}' for e in ends)} s (costs 1 : {ends[-1] / ends[0]:.1f}), "
           f"groups of 1 rank")
    walls, summaries = {}, {}
    with tempfile.TemporaryDirectory(prefix="tts-bench-sweep-") as folder:
        folder = Path(folder)
        sweep_file = folder / "bench.toml"
        sweep_file.write_text(f"scene = {toml_value(str(Path(scene_path).resolve()))}\nname = \"bench\"\n"
                              f"[set]\ntime.dt = {SWEEP_DT!r}\ntime.output = 10.0\n[grid]\ntime.end = {toml_value(ends)}\n")
        for n in ranks:
            out = folder / f"ranks{n}"
            command = [mpiexec, "-n", str(n), sys.executable, "-m", "tts_petsc", "sweep", str(sweep_file),
                       "-o", str(out), "--quiet"]
            started = wallclock.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True, env=_mpi_environment())
            walls[n] = wallclock.perf_counter() - started
            if done.returncode != 0:
                _print(f"{n} rank(s): FAILED (exit {done.returncode}): {done.stderr.strip()[-2000:]}")
                return walls
            summaries[n] = _summary(out / "summary.csv")
    first = ranks[0]
    _print("")
    _print(f"{'ranks':>5}  {'wall s':>8}  {'members':>7}  {'sum of member walls s':>21}  {'longest member s':>16}  "
           f"{'speed-up':>8}")
    for n in ranks:
        rows = summaries[n]
        member_walls = [float(r["wall_time_s"]) for r in rows]
        _print(f"{n:>5}  {walls[n]:>8.2f}  {len(rows):>7}  {sum(member_walls):>21.2f}  {max(member_walls):>16.2f}  "
               f"{walls[first] / walls[n]:>8.2f}")
    figures = [k for k in summaries[first][0] if k.endswith(("_deg", "_N", "_W", "_J", "_m")) or ".line" in k]
    worst = 0.0
    for n in ranks[1:]:
        for a, b in zip(summaries[first], summaries[n]):
            for key in figures:
                x, y = float(a[key] or "nan"), float(b[key] or "nan")
                if np.isfinite(x) and np.isfinite(y):
                    worst = max(worst, abs(x - y) / max(abs(x), 1e-300))
    _print(f"figures of the summaries (every member on one rank in each): max relative difference {worst:.1e}")
    _print(f"bench sweep: speed-up on {ranks[-1]} ranks {walls[first] / walls[ranks[-1]]:.2f}x")
    return walls
# bench scaling
# ---------------------------------------------------------------------------------------------

#: Element counts and rank counts of ``bench scaling``.
SCALING_ELEMENTS = (100, 1000, 10000, 100000)
SCALING_RANKS = (1, 2)
#: Events whose time per step the table shows (the rest of a step is PETSc's own TS/SNES work,
#: vector operations, and the hooks).
SCALING_EVENTS = ("SNESFunctionEval", "SNESJacobianEval", "MatLUFactorNum", "MatSolve")
_POINT_TIMEOUT = 1800.0         # s for one subprocess


def scaling_steps(elements: int, scale: float = 1.0) -> int:
    """Time steps of one ``bench scaling`` point: ~2e5 element-steps (1-5 s a point on one core),
    at least 10, times ``TTS_BENCH_SCALE``, at least 3 (the first is not counted)."""
    return max(3, int(round(scale * min(2000, max(10, 200000 // elements)))))


class _StepClock(Hook):
    """The wall-clock time at the end of every step (the first step also orders and factors the
    matrix symbolically; the cost per step is taken from the others), and the PETSc ``events``
    after the first step."""

    def __init__(self, events=()):
        self.times = []
        self.events = events
        self.after_first = {}       #: PETSc event counts and times after the first step

    def start(self, sim):
        self.times = [wallclock.perf_counter()]
        self.cpu = [wallclock.process_time()]

    def step(self, sim):
        self.times.append(wallclock.perf_counter())
        self.cpu.append(wallclock.process_time())
        if len(self.times) == 2:
            self.after_first = _perf(self.events)


def scaling_point(elements: int, steps: int, scene_path=CASE2_SCENE) -> dict:
    """One point of ``bench scaling`` in this process (all ranks of COMM_WORLD): the Case 2
    tether without its climber, ``elements`` elements, librating (pitched 5 deg), BDF2 at
    dt = 1 s, outputs at the start and the end only.  Returns (on every rank) the set-up time
    (Simulation built: initial state, mesh, consistent multipliers, solvers), the first step, the
    mean of the others, Newton iterations, PETSc event times per step and the peak resident
    memory (``ru_maxrss``) of the largest rank and of all ranks together."""
    import resource
    from mpi4py import MPI
    base = load_scene(str(scene_path)).to_dict()
    data = dict(base, name=f"scaling_{elements}", climbers=[], initial=dict(base["initial"], pitch_deg=5.0),
                tether=dict(base["tether"], elements=elements),
                time={"end": float(steps), "dt": 1.0, "output": float(steps)})
    comm = MPI.COMM_WORLD
    comm.Barrier()
    started = wallclock.perf_counter()
    sim = Simulation(scene_from_dict(data))
    comm.Barrier()
    setup = wallclock.perf_counter() - started
    clock = _StepClock(SCALING_EVENTS)
    result = sim.run(None, progress=False, hooks=[clock])
    after = _perf(SCALING_EVENTS)
    dts = np.diff(clock.times)
    rest = dts[1:]
    cpu = (clock.cpu[-1] - clock.cpu[1]) / len(rest)         # this process's CPU time per step
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0        # bytes (Linux: kB)
    events = {k: (after[k][1] - clock.after_first[k][1]) / len(rest) for k in SCALING_EVENTS}
    point = {"ranks": comm.size, "elements": elements, "dofs": sim.U.getSize(), "steps": result.steps,
             "setup_s": comm.allreduce(setup, MPI.MAX), "first_step_s": comm.allreduce(float(dts[0]), MPI.MAX),
             "per_step_s": comm.allreduce(float(rest.mean()), MPI.MAX),
             "cpu_per_step_s": comm.allreduce(cpu, MPI.MAX),
             "newton_per_step": result.newton_iterations / max(result.steps, 1),
             "events_per_step_s": {k: comm.allreduce(v, MPI.MAX) for k, v in events.items()},
             "rss_max_bytes": comm.allreduce(rss, MPI.MAX), "rss_sum_bytes": comm.allreduce(rss, MPI.SUM),
             "status": result.status}
    sim.ts.destroy()
    return point


_POINT_SCRIPT = """
import json, sys
import petsc4py; petsc4py.init([])
from petsc4py import PETSc
from tts_petsc.bench import scaling_point
PETSc.Log.begin()
point = scaling_point(int(sys.argv[1]), int(sys.argv[2]))
if PETSc.COMM_WORLD.rank == 0:
    print("POINT " + json.dumps(point), flush=True)
"""


def run_scaling_point(elements: int, steps: int, ranks: int) -> dict:
    """:func:`scaling_point` in a fresh process (its own peak memory), under ``mpiexec -n ranks``
    for ranks > 1; ``{"error": ...}`` if it fails."""
    import json
    import shutil
    import subprocess
    command = [sys.executable, "-c", _POINT_SCRIPT, str(elements), str(steps)]
    if ranks > 1:
        mpiexec = shutil.which("mpiexec")
        if mpiexec is None:
            return {"error": "mpiexec not found"}
        command = [mpiexec, "-n", str(ranks), *command]
    env = dict(os.environ)
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    # One core a rank: Debian's PETSc calls OpenBLAS (pthreads) for its vector operations.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    if os.geteuid() == 0:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    try:
        proc = subprocess.run(command, capture_output=True, text=True, env=env, timeout=_POINT_TIMEOUT)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {_POINT_TIMEOUT:g} s"}
    for line in proc.stdout.splitlines():
        if "POINT " in line:
            # (raw_decode: under mpiexec a rank may print an ANSI colour reset after it)
            return json.JSONDecoder().raw_decode(line.split("POINT ", 1)[1])[0]
    tail = (proc.stderr.strip().splitlines() or proc.stdout.strip().splitlines() or ["no output"])[-1]
    return {"error": f"exit code {proc.returncode}: {tail}"}


def scaling(scale: float | None = None, elements=SCALING_ELEMENTS, ranks=SCALING_RANKS):
    """Cost per time step, set-up time and peak memory against the element count, per rank count."""
    scale = time_scale() if scale is None else scale
    started = wallclock.perf_counter()
    _print("tts-petsc bench scaling")
    for line in machine_lines():
        _print(line)
    _print("scene: Case 2 tether (runs/paper/case2_up.toml) without its climber, pitched 5 deg, BDF2, "
           "dt = 1 s, outputs at the start and the end; each point a fresh process (its own peak memory), "
           "one thread a rank (OPENBLAS_NUM_THREADS=1 unless set)")
    _print("per step: mean wall time of the steps after the first (which also orders and factors the "
           "matrix symbolically), hooks included; set-up: building the simulation (initial state, mesh, "
           "consistent multipliers, solvers); memory: peak resident set (ru_maxrss) of the largest rank, "
           "and of all ranks")
    head = (f"{'ranks':>5} {'elements':>8} {'steps':>5} {'set-up s':>8} {'1st step s':>10} {'per step ms':>11} "
            f"{'us/step/el':>10} {'cpu ms':>8} {'Newton':>6} {'resid':>5} {'Jac':>5} {'LU':>5} {'solve':>5} "
            f"{'MiB max':>8} {'MiB sum':>8}")
    _print("(cpu ms: CPU time of the process per step, the largest rank: less sensitive than wall time to "
           "other jobs on the machine; resid, Jac, LU, solve: % of a step in the residual and Jacobian "
           "callbacks, MatLUFactorNum, MatSolve; Newton: iterations per step)")
    _print(head)
    points = []
    for r in ranks:
        for n in elements:
            point = run_scaling_point(n, scaling_steps(n, scale), r)
            point.setdefault("ranks", r)
            point.setdefault("elements", n)
            points.append(point)
            if "error" in point:
                _print(f"{r:>5} {n:>8}   FAILED: {point['error']}")
                continue
            per = point["per_step_s"]
            ev = point["events_per_step_s"]
            share = [100.0 * ev[k] / per for k in SCALING_EVENTS]
            _print(f"{r:>5} {n:>8} {point['steps']:>5} {point['setup_s']:>8.2f} {point['first_step_s']:>10.3f} "
                   f"{1e3 * per:>11.3f} {1e6 * per / n:>10.2f} {1e3 * point['cpu_per_step_s']:>8.3f} "
                   f"{point['newton_per_step']:>6.2f} "
                   + " ".join(f"{x:>5.0f}" for x in share)
                   + f" {point['rss_max_bytes'] / 2 ** 20:>8.0f} {point['rss_sum_bytes'] / 2 ** 20:>8.0f}")
    _print(f"bench scaling: {wallclock.perf_counter() - started:.1f} s in all")
    return points


def main(which: str) -> None:
    """Entry point of ``tts-petsc bench WHICH`` (PETSc already initialised)."""
    if which == "case2":
        case2()
    elif which == "tradeoff":
        tradeoff()
    elif which == "sweep":
        sweep()
    elif which == "scaling":
        scaling()
    else:
        raise SystemExit(f"tts-petsc: error: bench {which!r}: choose case2, tradeoff, sweep or scaling")
    sys.stdout.flush()
