"""``tts-petsc bench scaling``: cost per time step, set-up time and peak memory from 1e2 to 1e5
elements on 1 and 2 ranks (a Case 2 tether without climbers), each point a fresh process
(``mpiexec -n 2`` for 2 ranks)."""
from __future__ import annotations

import os
import sys
import time as wallclock

import numpy as np

from ..driver import Simulation
from ..hooks import Hook
from ..scene import load_scene, scene_from_dict
from .runs import CASE2_SCENE, event_totals, time_scale
from .tables import machine_lines, print_rank0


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
            self.after_first = event_totals(self.events)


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
    after = event_totals(SCALING_EVENTS)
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
    sim.close()
    return point


_POINT_SCRIPT = """
import json, sys
import petsc4py; petsc4py.init([])
from petsc4py import PETSc
from tts_petsc.bench.scaling_bench import scaling_point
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
    print_rank0("tts-petsc bench scaling")
    for line in machine_lines():
        print_rank0(line)
    print_rank0("scene: Case 2 tether (runs/paper/case2_up.toml) without its climber, pitched 5 deg, BDF2, "
           "dt = 1 s, outputs at the start and the end; each point a fresh process (its own peak memory), "
           "one thread a rank (OPENBLAS_NUM_THREADS=1 unless set)")
    print_rank0("per step: mean wall time of the steps after the first (which also orders and factors the "
           "matrix symbolically), hooks included; set-up: building the simulation (initial state, mesh, "
           "consistent multipliers, solvers); memory: peak resident set (ru_maxrss) of the largest rank, "
           "and of all ranks")
    head = (f"{'ranks':>5} {'elements':>8} {'steps':>5} {'set-up s':>8} {'1st step s':>10} {'per step ms':>11} "
            f"{'us/step/el':>10} {'cpu ms':>8} {'Newton':>6} {'resid':>5} {'Jac':>5} {'LU':>5} {'solve':>5} "
            f"{'MiB max':>8} {'MiB sum':>8}")
    print_rank0("(cpu ms: CPU time of the process per step, the largest rank: less sensitive than wall time to "
           "other jobs on the machine; resid, Jac, LU, solve: % of a step in the residual and Jacobian "
           "callbacks, MatLUFactorNum, MatSolve; Newton: iterations per step)")
    print_rank0(head)
    points = []
    for r in ranks:
        for n in elements:
            point = run_scaling_point(n, scaling_steps(n, scale), r)
            point.setdefault("ranks", r)
            point.setdefault("elements", n)
            points.append(point)
            if "error" in point:
                print_rank0(f"{r:>5} {n:>8}   FAILED: {point['error']}")
                continue
            per = point["per_step_s"]
            ev = point["events_per_step_s"]
            share = [100.0 * ev[k] / per for k in SCALING_EVENTS]
            print_rank0(f"{r:>5} {n:>8} {point['steps']:>5} {point['setup_s']:>8.2f} {point['first_step_s']:>10.3f} "
                   f"{1e3 * per:>11.3f} {1e6 * per / n:>10.2f} {1e3 * point['cpu_per_step_s']:>8.3f} "
                   f"{point['newton_per_step']:>6.2f} "
                   + " ".join(f"{x:>5.0f}" for x in share)
                   + f" {point['rss_max_bytes'] / 2 ** 20:>8.0f} {point['rss_sum_bytes'] / 2 ** 20:>8.0f}")
    print_rank0(f"bench scaling: {wallclock.perf_counter() - started:.1f} s in all")
    return points

