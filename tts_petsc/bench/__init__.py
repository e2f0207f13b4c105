"""Benchmarks: ``tts-petsc bench case2``, ``tradeoff``, ``sweep``, ``scaling``, ``hanging``,
``fidelity``, ``peers`` and ``ranks`` (README "Benchmarks").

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
    Set-up time, cost per time step, cost of an output (both files written) and peak memory from
    1e2 to 1e6 elements on 1 to 4 ranks (a Case 2 tether without climbers; rank counts above the
    cores run oversubscribed, labelled so; a point the memory estimate refuses is skipped with its
    reason), each point a fresh process (``mpiexec -n RANKS``); the figure to
    ``docs/images/scaling.png``.

``hanging``
    A small scene's step, outputs and files included: a 20-element tether hanging from a fixed
    point under uniform gravity, swinging (BDF2, dt = 0.02 s, an output every 0.1 s); wall time
    per step and per output, and where a step's time goes.

``fidelity``
    Wall time and error (libration, positions, tension) of each fidelity level (elastic Green or
    engineering strain, rigid massive or massless) and its numerics knobs on Case 1 up and down,
    Case 2, three climbers up, a swinging tether under uniform gravity and a 1e4-element tether,
    against an elastic, Green-strain run on a finer mesh at a 4x smaller step; a markdown table.

``peers``
    The swinging tether (1 km, 10 kg end mass, released horizontal, 60 s) with tts-petsc's
    configurations and, when installed, MoorDyn's, back to back: the end-mass error against a
    converged lumped-mass reference and the fastest configuration of each code at each error level
    (markdown tables).

``ranks``
    The lumped-mass explicit steps on 1 and on 2 MPI ranks: the swinging tether at 1e5 elements
    over one output interval (~2,500 sub-steps), each run a fresh ``mpiexec`` process, the rank
    counts alternating, 3 rounds, each beside a run of one sub-step: the run's wall time a
    sub-step, the same net of the one-sub-step run, and the ratios of the bests.

The environment variable ``TTS_BENCH_SCALE`` (default 1) multiplies every simulated time span
(and the steps of ``scaling``; the tests run a tiny version).  Output times are common to all runs of a study, so errors are
differences at equal times.  PETSc options given on the command line apply to every run except
the ones a study sets (the integrator).  ``--markdown FILE`` writes what a benchmark prints as a
Markdown fragment, its tables as tables (:func:`.tables.markdown_report`; not ``scaling``).  The
help text of ``tts-petsc bench`` (each benchmark's purpose and run time) is
:data:`tts_petsc.cli_help.BENCHMARKS`.

The pieces: :mod:`.runs` (one run in memory, its error measures), :mod:`.tables` (what is
printed: machine lines, table rows), and one module a benchmark: :mod:`.case2_bench`,
:mod:`.tradeoff_bench`, :mod:`.sweep_bench`, :mod:`.scaling_bench`, :mod:`.hanging_bench`,
:mod:`.fidelity_bench`, :mod:`.peers_bench` (with :mod:`.peers_reference` and :mod:`.peers_moordyn`),
:mod:`.ranks_bench`.
"""
from __future__ import annotations

import sys

from ..cli_agree import Refusal
from .case2_bench import CASE2_NEAR_MAIN, CASE2_TOLERANCE, LOG_EVENTS, case2
from .hanging_bench import HANGING_SCENE, hanging
from .fidelity_bench import LEVELS, Case, Level, fidelity
from .peers_bench import peers
from .ranks_bench import ranks
from .runs import (CASE2_SCENE, INTEGRATORS, SCALE_ENV, Run, alpha_error, position_error, run_scene,
                   time_scale)
from .scaling_bench import (SCALING_ELEMENTS, SCALING_EVENTS, SCALING_RANKS, run_scaling_point, scaling,
                            scaling_point, scaling_steps)
from .sweep_bench import SWEEP_DT, SWEEP_ENDS, sweep
from .tables import (ADAPT_COLUMNS, COLUMNS, adapt_header, adapt_row, machine_lines, markdown_paths, markdown_report,
                     table_header, table_row)
from .tradeoff_bench import ADAPT_DT_MAX, TRADEOFF_TOLERANCES, tradeoff

__all__ = ["case2", "tradeoff", "sweep", "scaling", "hanging", "fidelity", "peers", "ranks", "main", "LEVELS", "Level", "Case",
           "Run", "run_scene", "alpha_error", "HANGING_SCENE",
           "position_error", "time_scale", "machine_lines", "table_header", "table_row", "adapt_header",
           "adapt_row", "scaling_point", "run_scaling_point", "scaling_steps", "SCALE_ENV", "CASE2_SCENE",
           "INTEGRATORS", "COLUMNS", "ADAPT_COLUMNS", "LOG_EVENTS", "CASE2_NEAR_MAIN", "CASE2_TOLERANCE",
           "TRADEOFF_TOLERANCES", "ADAPT_DT_MAX", "SWEEP_ENDS", "SWEEP_DT", "SCALING_ELEMENTS",
           "SCALING_RANKS", "SCALING_EVENTS"]


def main(which: str, markdown=None) -> None:
    """Entry point of ``tts-petsc bench WHICH [--markdown FILE ...]`` (PETSc already initialised;
    ``markdown`` a file name or a list of them)."""
    from ..cli_help import MARKDOWN_BENCHMARKS
    studies = {"case2": case2, "tradeoff": tradeoff, "sweep": sweep, "scaling": scaling, "hanging": hanging,
               "fidelity": fidelity, "peers": peers, "ranks": ranks}
    if which not in studies:
        raise Refusal(f"bench {which!r}: choose {', '.join(studies)}")
    files = markdown_paths(markdown)
    if files and which not in MARKDOWN_BENCHMARKS:
        raise Refusal(f"bench {which} --markdown: only bench {', '.join(MARKDOWN_BENCHMARKS)} write Markdown; "
                      f"run it without --markdown")
    command = f"tts-petsc bench {which}" + "".join(f" --markdown {f}" for f in files)
    with markdown_report(files, command, which):
        studies[which]()
    sys.stdout.flush()
