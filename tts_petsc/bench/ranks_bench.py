"""``tts-petsc bench ranks``: the lumped-mass explicit steps on 1 and on 2 MPI ranks, back to back.

The swinging tether of ``runs/swing_lumped.toml`` at :data:`ELEMENTS` elements, each run a fresh
``mpiexec -n R python -m tts_petsc run`` process (files written, ``--checkpoint-every 0``) over
one output interval of :data:`END` s (``time.end = time.dt = time.output``: the outputs at 0 and
at the end), the rank counts alternating, :data:`ROUNDS` rounds.  A run's figure is its own wall
time (``wall_time`` of its ``result.h5``: the loop, both outputs and their files; not the set-up
nor the imports) over its sub-steps; beside it the same net of a run of one sub-step (its
outputs, files and loop set-up: what does not divide by the ranks), and the process's wall time.  The
sub-steps of a time.dt are the chain's (:meth:`tts_petsc.explicit.chain.LumpedChain.substeps`
of the scene's chain, computed here: the same on any number of ranks).  ``TTS_BENCH_SCALE``
multiplies :data:`END` (the tests run a few sub-steps); ``--markdown FILE`` writes the table."""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time as wallclock
from pathlib import Path

import numpy as np

from .fidelity_bench import REPO
from .runs import time_scale
from .sweep_bench import _mpi_environment
from .tables import machine_lines, print_rank0, summary_follows, table_line

SCENE = REPO / "runs" / "swing_lumped.toml"
#: The element count of the benchmark.
ELEMENTS = 100_000
#: The simulated time of a run, s: ~2,500 sub-steps at 1e5 elements (~5 s on one rank).
END = 9e-4
#: Rounds of (1 rank, 2 ranks).
ROUNDS = 3
RANKS = (1, 2)
#: The longest a run may take, s.
TIMEOUT = 600.0
COLUMNS = ("round", "ranks", "sub-steps", "run wall s", "us a sub-step", "1-sub-step run wall s",
           "us a sub-step net", "process wall s")


def overrides(elements: int, end: float) -> list[str]:
    """The scene overrides of a run: ``elements`` elements, one output interval of ``end`` s."""
    return [f"tether.elements={elements}", f"time.end={end!r}", f"time.dt={end!r}", f"time.output={end!r}"]


def substeps(elements: int, end: float) -> tuple[int, float]:
    """(n, h): the explicit sub-steps of the run and the chain's step, s (:meth:`LumpedChain.substeps`
    of its chain, no climbers: the stable step of its lengths and masses)."""
    from ..explicit.chain import LumpedChain
    from ..physics.frame import RotatingFrame
    from ..physics.kernels.element import params_for
    from ..scene import load_scene
    scene = load_scene(SCENE, overrides(elements, end))
    n = elements + 1
    p = np.linspace(0.0, scene.tether.length, n)
    x = np.zeros((n, 3))
    x[:, 0] = p                                     # unstretched (the stable step needs no more)
    point_mass = np.zeros(n)
    point_mass[0], point_mass[-1] = scene.main.mass or 0.0, scene.sub.mass or 0.0
    fixed = np.zeros(n, bool)
    fixed[0] = bool(scene.main.fixed)
    chain = LumpedChain(x, np.zeros((n, 3)), np.c_[np.arange(n - 1), np.arange(1, n)], np.diff(p), point_mass,
                        fixed, params_for(scene, RotatingFrame(np.zeros(3), 0.0)), p=p)
    return chain.substeps(end)[0], chain.stable_step()


def run_once(ranks: int, elements: int, end: float, mpiexec: str) -> dict:
    """One run in a fresh ``mpiexec -n ranks`` process: {"wall" (the run's own, s), "process" (s),
    "steps" (TS steps)}, or {"error": the reason}."""
    import h5py
    with tempfile.TemporaryDirectory(prefix="tts-bench-ranks-") as folder:
        out = Path(folder) / "out"
        command = [mpiexec, "-n", str(ranks), sys.executable, "-m", "tts_petsc", "run", str(SCENE), "-o", str(out),
                   *overrides(elements, end), "--checkpoint-every", "0", "--quiet"]
        env = _mpi_environment()
        env.setdefault("OPENBLAS_NUM_THREADS", "1")      # one core a rank
        env.setdefault("OMP_NUM_THREADS", "1")
        started = wallclock.perf_counter()
        try:
            done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=REPO, timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            return {"error": f"timed out after {TIMEOUT:g} s"}
        process = wallclock.perf_counter() - started
        if done.returncode != 0 or not (out / "result.h5").exists():
            tail = (done.stderr.strip().splitlines() or done.stdout.strip().splitlines() or ["no output"])[-1]
            return {"error": f"exit code {done.returncode}: {tail}"}
        with h5py.File(out / "result.h5", "r") as result:
            status, wall, steps = str(result.attrs["status"]), float(result.attrs["wall_time"]), int(result.attrs["steps"])
    if status != "completed":
        return {"error": f"status {status}"}
    return {"wall": wall, "process": process, "steps": steps}


def _line(cells) -> str:
    widths = (5, 5, 9, 10, 13, 21, 17, 14)
    return "  ".join(f"{c:>{w}}" for c, w in zip(cells, widths))


def _pair(k: int, elements: int, ends, n: int, mpiexec: str) -> tuple[list, dict]:
    """The run of ``n`` sub-steps and the run of one on ``k`` ranks, back to back: the table's
    cells and {"us", "net"} (us a sub-step, and net of the one-sub-step run: the set-up of the
    loop and the two outputs), or {"error"}."""
    long, short = (run_once(k, elements, end, mpiexec) for end in ends)
    failed = long.get("error") or short.get("error")
    if failed:
        return ["failed", failed, "-", "-", "-"], {"error": failed}
    total = n * long["steps"]
    us = 1e6 * long["wall"] / total
    net = 1e6 * (long["wall"] - short["wall"]) / (total - 1) if total > 1 else float("nan")
    return [f"{long['wall']:.3f}", f"{us:.1f}", f"{short['wall']:.3f}", f"{net:.1f}",
            f"{long['process']:.2f}"], dict(long, us=us, net=net)


def ranks(scale: float | None = None, elements: int = ELEMENTS, rounds: int = ROUNDS, counts=RANKS) -> dict:
    """Run the rank counts ``counts`` alternating, ``rounds`` rounds, each a run of the interval
    and a run of one sub-step back to back; print each, the best of each count and the ratios of
    the bests.  Returns {"runs": [(round, ranks, dict)], "best": {ranks: (us a sub-step, net)},
    "substeps": int} (``{"error": ...}`` without mpiexec)."""
    from petsc4py import PETSc
    from ..scene import SceneError
    if PETSc.COMM_WORLD.size > 1:
        raise SceneError("bench ranks starts mpiexec itself: run it as one process (tts-petsc bench ranks)")
    mpiexec = shutil.which("mpiexec")
    if mpiexec is None:
        print_rank0("bench ranks: mpiexec is not on the PATH (apt-get install openmpi-bin): nothing measured")
        return {"error": "mpiexec not found"}
    end = END * (time_scale() if scale is None else scale)
    n, h = substeps(elements, end)
    for line in machine_lines():
        print_rank0(line)
    print_rank0(f"scene: {SCENE.name}, {elements} elements, one output interval of {end:g} s ({n} kick-drift-kick "
                f"sub-steps of {h:.4g} s), files written, no checkpoint; each run a fresh mpiexec process, beside a "
                f"run of one sub-step (time.end = {h:.4g} s); {rounds} rounds of {' and '.join(map(str, counts))} "
                f"rank(s) alternating")
    print_rank0(table_line(_line(COLUMNS), COLUMNS, header=True))
    runs, per = [], {k: [] for k in counts}
    for r in range(1, rounds + 1):
        for k in counts:
            cells, got = _pair(k, elements, (end, h), n, mpiexec)
            runs.append((r, k, got))
            if "error" not in got:
                per[k].append((got["us"], got["net"]))
            cells = [r, k, n] + cells
            print_rank0(table_line(_line(cells), cells))
    best = {k: (min(u for u, _ in v), min(m for _, m in v)) for k, v in per.items() if v}
    print_rank0("")
    summary_follows()
    heading = ("ranks", f"best of {rounds}: us a sub-step", "net of the 1-sub-step run")
    print_rank0(table_line(f"{heading[0]:>5}  {heading[1]:>24}  {heading[2]:>25}", heading, header=True))
    for k, (us, net) in best.items():
        print_rank0(table_line(f"{k:>5}  {us:>24.1f}  {net:>25.1f}", (k, f"{us:.1f}", f"{net:.1f}")))
    if len(best) == len(counts) > 1:
        first, last = best[counts[0]], best[counts[-1]]
        print_rank0(f"\nbench ranks: {counts[-1]} ranks {first[0] / last[0]:.2f}x faster a sub-step than {counts[0]} "
                    f"(ratio of the bests; a run's wall includes its two outputs with their files, which do not "
                    f"divide by the ranks), {first[1] / last[1]:.2f}x net of the one-sub-step run")
    return {"runs": runs, "best": best, "substeps": n}
