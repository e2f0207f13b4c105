"""``tts-petsc bench peers``: tts-petsc (implicit, and lumped-mass explicit where the program has
it) and MoorDyn (when installed: ``pip install moordyn``, the ``peers`` extra) on the same
swinging tether, back to back, each configuration's end-mass error against a converged reference.

The scene (:mod:`.peers_reference`): a 1 km tether (rho A = 2.88e-3 kg/m, EA = 1.44e5 N, tension
only, engineering strain, no damping) fixed at its top, a 10 kg end mass, released at rest,
straight and horizontal under uniform gravity g = 9.81 m/s^2, 60 s, an output every 0.1 s.  The
error of a run is the largest distance |X - X_ref| of its end mass from the reference's over the
outputs of 10-30 s, m.  The reference is the lumped-mass ODE at N = 800 by an independent RK4
(:mod:`.peers_reference`, cached in ``peers_reference.csv`` with its convergence figures; with
``TTS_BENCH_SCALE`` != 1 it is computed at run time at :data:`RUNTIME_REFERENCE_ELEMENTS`).

A configuration is an entry of :data:`CONFIGS`: scene overrides and PETSc options (MoorDyn's: a
segment count and a step).  One whose keys the scene loader refuses is ``n/a (not available)``
(:func:`.fidelity_bench.level_scene`).  The table: for each error level of :data:`LEVELS`, the
fastest configuration of each code that reaches it (the run's own wall time), the cost per
integration step at N = 20 (:data:`STEP_NOTES`: a kick-drift-kick sub-step, a TS step, an RK4
step), the whole process at N = 20 and N = 100, and a one-step run's whole process
(``--markdown FILE`` writes the report to FILE: :func:`.tables.markdown_report`)."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..hooks import Hook
from . import peers_moordyn, peers_reference
from ..sweep.spec import toml_value
from .fidelity_bench import REPO, level_scene, merged
from .runs import run_scene, time_scale
from .tables import machine_lines, markdown_row, print_rank0, summary_follows

#: Error levels of the summary, m (the issue's).
LEVELS = (0.05, 0.1, 0.37, 0.55)
#: The reference's segment count when it is computed at run time (a scaled run).
RUNTIME_REFERENCE_ELEMENTS = 100
#: MoorDyn's step: this fraction of a segment's axial wave transit time h / c.
MOORDYN_COURANT = 0.5
OUTPUT = peers_reference.OUTPUT
END = 60.0


def scene(scale: float = 1.0) -> dict:
    """The swinging tether as a tts-petsc scene dict (BDF2 defaults: 20 elements, dt = 0.02 s)."""
    return {"name": "swing_peers", "gravity": {"model": "uniform", "g": peers_reference.G},
            "main": {"fixed": True}, "sub": {"mass": peers_reference.END_MASS},
            "tether": {"length": peers_reference.LENGTH, "elements": 20, "area": 1e-6,
                       "density": peers_reference.LINEAR_DENSITY / 1e-6,
                       "youngs_modulus": peers_reference.AXIAL_STIFFNESS / 1e-6, "strain": "engineering"},
            "initial": {"state": "unstretched", "roll_deg": 90.0},
            "time": {"end": OUTPUT * _outputs(scale), "dt": 0.02, "output": OUTPUT}}


@dataclass(frozen=True)
class Config:
    """One configuration of a code: ``overrides`` merged into :func:`scene` (tts-petsc) or
    {"segments", "dt"} (MoorDyn), and the run's PETSc ``options``."""
    code: str
    name: str
    overrides: dict
    options: dict = field(default_factory=dict)


IMPLICIT = "tts-petsc implicit"
EXPLICIT = "tts-petsc explicit"
MOORDYN = "MoorDyn"
BDF2 = {"ts_type": "bdf", "ts_bdf_order": "2"}


MIDPOINT = {"ts_type": "theta", "ts_theta_theta": "0.5"}


def _implicit(n: int, dt: float, options: dict = BDF2) -> Config:
    name = "BDF2" if options is BDF2 else "midpoint"
    return Config(IMPLICIT, f"N = {n}, {name} dt {dt:g}", {"tether": {"elements": n}, "time": {"dt": dt}}, options)


def _explicit(n: int) -> Config:
    """The lumped-mass level: velocity Verlet sub-stepped at its stable step (README "Lumped mass
    and explicit steps"), one output interval a TS step."""
    return Config(EXPLICIT, f"N = {n}, lumped, velocity Verlet at the stable step",
                  {"tether": {"elements": n, "mass": "lumped"}, "time": {"dt": OUTPUT}}, {})


def _moordyn(n: int) -> Config:
    per_output = int(np.ceil(OUTPUT / (MOORDYN_COURANT * peers_reference.LENGTH / n / _wave_speed())))
    return Config(MOORDYN, f"N = {n}, RK4 dt {OUTPUT / per_output * 1e3:.3g} ms",
                  {"segments": n, "dt": OUTPUT / per_output})


def _outputs(scale: float) -> int:
    """The number of outputs of a run of ``END`` times ``scale``."""
    return max(1, round(END * scale / OUTPUT))


def _wave_speed() -> float:
    return float(np.sqrt(peers_reference.AXIAL_STIFFNESS / peers_reference.LINEAR_DENSITY))


#: The configurations, cheapest first within a code.  Adding one is one entry.
CONFIGS = (
    *(_implicit(n, dt) for n, dt in ((20, 0.02), (40, 0.02), (40, 0.01), (80, 0.01), (80, 0.005), (160, 0.005),
                                     (160, 0.0025))),
    *(_implicit(n, dt, MIDPOINT) for n, dt in ((40, 0.01), (80, 0.005))),
    *(_explicit(n) for n in (20, 50, 100, 200, 400)),
    *(_moordyn(n) for n in (10, 20, 50, 100, 200)),
)


@dataclass
class Row:
    """One configuration's outcome: cost, error (m), or why there is none (``note``)."""
    config: Config
    wall: float = float("nan")         # the run's own wall time, s
    steps: int = 0
    per_step: float = float("nan")     # s
    error: float = float("nan")       # over 10-30 s, m
    early: float = float("nan")       # over 10-16 s (where the reference converges), m
    note: str = ""


def window_error(times, track, ref_times, ref_track) -> float:
    """max over ``ref_times`` of |track - ref_track| (m); ``times`` must hold every ``ref_times``."""
    k = np.searchsorted(times, ref_times - 1e-9)
    k = np.clip(k, 0, len(times) - 1)
    if not np.allclose(times[k], ref_times, rtol=0, atol=1e-6):
        return float("nan")
    return float(np.linalg.norm(track[k] - ref_track, axis=1).max())


def reference(scale: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(times, end-mass track, lines on how it was made) of the reference over the error window."""
    if scale == 1.0 and peers_reference.CACHE.exists():
        times, track, notes = peers_reference.load_cache()
        return times, track, [f"reference: {notes[0]} (cached, {peers_reference.CACHE.name})"] + notes[1:]
    times = peers_reference.window_times(scale)
    track = peers_reference.end_mass_track(RUNTIME_REFERENCE_ELEMENTS, times)
    return times, track, [f"reference: lumped-mass RK4, N = {RUNTIME_REFERENCE_ELEMENTS} (computed at run time)"]


def _early(ref, scale: float):
    """The reference's times and track over :data:`.peers_reference.CONVERGED` times ``scale``."""
    keep = ref[0] <= peers_reference.CONVERGED[1] * scale + 1e-9
    return ref[0][keep], ref[1][keep]


class EndMass(Hook):
    """Collects the end mass's (the last node's) inertial position at each output, m."""

    def __init__(self):
        self.positions = []

    def output(self, view, rows):
        if rows is not None:
            self.positions.append(np.array(rows["tether/position_inertial"][-1]))


def run_tts(config: Config, ref, scale: float) -> Row:
    """One tts-petsc configuration: ``n/a`` if the loader refuses it, else its cost and error."""
    row = Row(config)
    data, why = level_scene(scene(scale), config)
    if data is None:
        row.note = why
        return row
    end = EndMass()
    run = run_scene(data, config.options, {"config": config.name}, hooks=(end,))
    if run.error:
        row.note = f"failed: {run.error}"
        return row
    row.wall, row.steps = run.wall, run.substeps
    row.per_step = run.wall / max(run.substeps, 1)
    row.error = window_error(run.times, np.array(end.positions), *ref[:2])
    row.early = window_error(run.times, np.array(end.positions), *_early(ref, scale))
    return row


def run_moordyn(config: Config, ref, scale: float) -> Row:
    """One MoorDyn configuration (MoorDyn installed)."""
    row = Row(config)
    times = OUTPUT * np.arange(1, _outputs(scale) + 1)
    try:
        out = peers_moordyn.run(config.overrides["segments"], config.overrides["dt"], times)
    except RuntimeError as error:
        row.note = f"failed: {error}"
        return row
    row.wall, row.steps = out["wall"], out["steps"]
    row.per_step = out["stepping"] / max(out["steps"], 1)
    row.error = window_error(times, out["track"], *ref[:2])
    row.early = window_error(times, out["track"], *_early(ref, scale))
    return row


def _cell(row: Row) -> str:
    """``config: wall s`` of a summary cell."""
    return f"{row.config.name}: {row.wall:.2f} s"


def summary(rows: list[Row], codes: dict, levels=LEVELS) -> list[list[str]]:
    """For each error level, the fastest row of each code in ``codes`` (code -> heading or a note
    for all its cells, e.g. "MoorDyn not installed") reaching it."""
    table = []
    for level in levels:
        cells = [f"{level:g} m"]
        for code, note in codes.items():
            mine = [r for r in rows if r.config.code == code]
            if note:
                cells.append(note)
            elif mine and all(r.note.startswith("n/a") for r in mine):
                cells.append(mine[0].note)
            else:
                reached = [r for r in mine if np.isfinite(r.error) and r.error <= level]
                cells.append(_cell(min(reached, key=lambda r: r.wall)) if reached else "not reached")
        table.append(cells)
    return table


def per_step(rows: list[Row], codes: dict, elements: int = 20) -> list[str]:
    """The summary's row of the cost per integration step of each code's cheapest run at N = ``elements``."""
    cells = [f"per step at N = {elements}"]
    for code, note in codes.items():
        mine = [r for r in rows if r.config.code == code and np.isfinite(r.per_step)
                and f"N = {elements}," in r.config.name]
        cells.append(note or (f"{min(r.per_step for r in mine) * 1e6:.0f} us" if mine else "-"))
    return cells


#: A fresh Python process stepping MoorDyn to the end of the run (what a MoorDyn user runs).
MOORDYN_PROCESS = """import moordyn
system = moordyn.Create({path!r})
moordyn.Init_NoIC(system, [], [])
for i in range({outputs}):
    moordyn.Step(system, [], [], i * {output!r}, {output!r})
moordyn.Close(system)
"""


def toml_text(data: dict) -> str:
    """A scene dict as TOML text (top-level values, then one table a section)."""
    lines = [f"{key} = {toml_value(value)}" for key, value in data.items() if not isinstance(value, dict)]
    for key, value in data.items():
        if isinstance(value, dict):
            lines += [f"[{key}]"] + [f"{k} = {toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


def whole_process(config: Config, scale: float, outputs: int | None = None) -> float:
    """Wall time, s, of a fresh process running ``config`` to the end: ``tts-petsc run`` of its
    scene (outputs written into a temporary folder) or a Python process stepping MoorDyn; NaN if
    it fails.  ``outputs``: the output intervals of a MoorDyn process (default: the run's)."""
    with tempfile.TemporaryDirectory() as folder:
        if config.code == MOORDYN:
            path = Path(folder) / "swing.txt"
            path.write_text(peers_moordyn.input_file(config.overrides["segments"], config.overrides["dt"]))
            outputs = _outputs(scale) if outputs is None else outputs
            command = [sys.executable, "-c", MOORDYN_PROCESS.format(path=str(path), outputs=outputs, output=OUTPUT)]
        else:
            data, _ = level_scene(scene(scale), config)
            if data is None:
                return float("nan")
            path = Path(folder) / "scene.toml"
            path.write_text(toml_text(merged(data, {"petsc": dict(config.options)})))
            command = [sys.executable, "-m", "tts_petsc", "run", str(path), "-o", str(Path(folder) / "out"),
                       "--quiet"]
        return process_wall(command, folder if config.code == MOORDYN else REPO)


def process_wall(command: list[str], cwd) -> float:
    """Wall time, s, of the process ``command`` run in ``cwd``; NaN if it fails."""
    started = wallclock.perf_counter()
    done = subprocess.run(command, cwd=cwd, capture_output=True)
    wall = wallclock.perf_counter() - started
    return wall if done.returncode == 0 else float("nan")


def whole_processes(rows: list[Row], codes: dict, scale: float, elements: int = 20) -> list[str]:
    """The summary's row of the whole process at N = ``elements``: each code's cheapest run there."""
    cells = [f"whole process, N = {elements}, {END * scale:g} s"]
    for code, note in codes.items():
        mine = [r for r in rows if r.config.code == code and np.isfinite(r.wall)
                and f"N = {elements}," in r.config.name]
        wall = whole_process(min(mine, key=lambda r: r.wall).config, scale) if mine and not note else None
        cells.append(note or (f"{wall:.2f} s" if wall is not None and np.isfinite(wall) else "-"))
    return cells


#: The scene of the one-step run: the swinging tether of the explicit level, one output interval.
ONE_STEP_SCENE = REPO / "runs" / "swing_lumped.toml"
#: The one-step run's repeats (best and median of these).
ONE_STEP_REPEATS = 5


def one_step(codes: dict, repeats: int = ONE_STEP_REPEATS) -> list[str]:
    """The summary's row of the one-step run, each a fresh process, best and median of ``repeats``:
    ``tts-petsc run runs/swing_lumped.toml -o DIR time.end=0.1 --quiet`` (N = 20, one output
    interval of 0.1 s; implicit: the same with ``tether.mass=consistent``) and a MoorDyn process
    stepping its N = 20 configuration over one output interval."""
    base = [sys.executable, "-m", "tts_petsc", "run", str(ONE_STEP_SCENE), "time.end=0.1", "--quiet"]
    commands = {EXPLICIT: base, IMPLICIT: base + ["tether.mass=consistent"]}
    walls = {code: [] for code in codes}
    for _ in range(repeats):                   # the codes alternate, each repeat back to back
        for code, note in codes.items():
            if note:
                continue
            if code == MOORDYN:
                walls[code].append(whole_process(_moordyn(20), 1.0, outputs=1))
                continue
            with tempfile.TemporaryDirectory() as folder:
                walls[code].append(process_wall(commands[code] + ["-o", str(Path(folder) / "out")], REPO))
    cells = ["one-step run (whole process)"]
    for code, note in codes.items():
        ok = [w for w in walls[code] if np.isfinite(w)]
        cells.append(note or (f"best {min(ok):.2f} s, median {np.median(ok):.2f} s" if ok else "-"))
    return cells


#: What a step and a run's wall time are for each code (printed under the summary).
STEP_NOTES = [
    "A step is one integration step: for tts-petsc explicit one kick-drift-kick sub-step at the "
    "stable step (each output interval of 0.1 s holds many, taken in one compiled call), for "
    "tts-petsc implicit one TS step of time.dt, for MoorDyn one RK4 step of dtM.  \"per step\" is the "
    "run's wall time over its steps: for tts-petsc the run's own wall time (the loop with its "
    "outputs: diagnostics and hooks, no files; not the set-up), for MoorDyn the time of its steps "
    "and of reading the end mass at each output (its set-up, Create and Init, left out; it writes "
    "no output files).  \"whole process\": a fresh process from start to exit, tts-petsc writing "
    "its output files; \"one-step run\": the same over one output interval (best and median of "
    f"{ONE_STEP_REPEATS} processes)."]

RUN_COLUMNS = ("code", "configuration", "run wall s", "steps", "per step us", "end-mass error m",
               "error 10-16 s m")


def run_cells(row: Row) -> list[str]:
    """The cells of a run in the table of every run."""
    if row.note:
        return [row.config.code, row.config.name, row.note, "-", "-", "-", "-"]
    return [row.config.code, row.config.name, f"{row.wall:.3f}", f"{row.steps}", f"{row.per_step * 1e6:.1f}",
            f"{row.error:.3g}", f"{row.early:.3g}"]


def peers(scale: float | None = None, configs=CONFIGS, levels=LEVELS, repeats: int = ONE_STEP_REPEATS) -> dict:
    """Run every configuration back to back (MoorDyn's when installed); print the table of every
    run and the summary (markdown); ``repeats``: the one-step run's processes a code.  Returns
    {"rows": [Row], "summary": [[str]], "reference": the reference's own error (0)}."""
    scale = time_scale() if scale is None else scale
    started, cpu, load = wallclock.perf_counter(), wallclock.process_time(), os.getloadavg()[0]
    version = peers_moordyn.available()
    ref = reference(scale)
    self_error = window_error(ref[0], ref[1], *ref[:2])
    lines = machine_lines() + ref[2] + [f"the reference's error against itself: {self_error:g} m", ""]
    for line in lines:
        print_rank0(line)
    print_rank0(markdown_row(RUN_COLUMNS))
    print_rank0(markdown_row(["---"] * len(RUN_COLUMNS)))
    rows = []
    for config in configs:
        if config.code == MOORDYN:
            if version is None:
                continue
            rows.append(run_moordyn(config, ref, scale))
        else:
            rows.append(run_tts(config, ref, scale))
        print_rank0(markdown_row(run_cells(rows[-1])))
    moordyn = f"MoorDyn {version} (RK4)" if version else "MoorDyn"
    codes = {IMPLICIT: "", EXPLICIT: "", MOORDYN: "" if version else "not installed (pip install moordyn)"}
    heading = ["end-mass error (max over 10-30 s)", IMPLICIT, EXPLICIT, moordyn]
    table = summary(rows, codes, levels) + [per_step(rows, codes), whole_processes(rows, codes, scale),
                                            whole_processes(rows, codes, scale, 100), one_step(codes, repeats)]
    if version is None:
        print_rank0("\nMoorDyn is not installed (pip install moordyn, or the project's 'peers' extra): "
                    "its rows are left out")
    text = [markdown_row(heading), markdown_row(["---"] * len(heading))] + [markdown_row(r) for r in table]
    print_rank0("")
    summary_follows()
    for line in text + [""] + STEP_NOTES:
        print_rank0(line)
    total = wallclock.perf_counter() - started
    print_rank0(f"\nbench peers: {total:.1f} s in all ({wallclock.process_time() - cpu:.1f} s CPU of this "
                f"process; load average {load:.1f} at the start)")
    return {"rows": rows, "summary": table, "reference": self_error}
