"""The command line's parser and its help texts (``tts-petsc --help``, ``tts-petsc COMMAND
--help``), written so that the help explains the program: the subcommands, scene overrides,
PETSc options, restarts and checkpoints, the exit codes (:mod:`tts_petsc.exit_codes`) and the
benchmarks (:data:`BENCHMARKS`).  Imports nothing of PETSc: ``--help`` and ``--version`` answer
at once."""

import argparse

from . import __version__
from .cli_agree import Refusal
from .exit_codes import exit_code_lines

DESCRIPTION = """\
Simulate tether transportation systems: a tether between two satellites in orbit, with climbers
moving along it, by the NPFEM-ALE method (finite elements whose nodes follow the climbers), on
PETSc's time steppers and solvers."""

TOP_EPILOG = """\
'tts-petsc COMMAND --help' explains a command: its scene overrides, PETSc options, restarts and
exit codes.  Example:
  tts-petsc run runs/paper/case2_up.toml -o results/case2_up
  tts-petsc run runs/paper/case2_up.toml -o results/short time.end=600 -ts_type beuler"""

OVERRIDES = """\
scene overrides:
  An argument section.key=value changes one key of the scene for this run (a list entry by its
  index); the value is read as TOML, or else as a string:
    time.end=600  time.dt=0.5  tether.elements=20  climbers.0.speed=2  climbers=[]  tether.strain=engineering
  An unknown key or a value out of its limits is refused (exit 2)."""

PETSC = """\
PETSc options:
  An argument with one dash goes to PETSc's options database, e.g.
    -ts_type beuler  -snes_rtol 1e-10  -snes_monitor  -ksp_view  -log_view  -options_file FILE
  The command line wins over the scene's [petsc] table, which wins over the program's defaults.
  An option that no solver object reads (a typo, or an option of a type not in use) is refused
  with the closest real name (exit 2); --allow-unused-options lets it pass."""

RESTART = """\
checkpoints and --restart:
  A run writes DIR/checkpoint.h5 after its first step, every --checkpoint-every seconds of wall
  time, at the end and when it is interrupted (Ctrl-C, SIGTERM: the run stops after the current
  step).  'tts-petsc run --restart DIR' continues it from there, appending to DIR's files, with
  the run's own scene and PETSc options (a different PETSc option is refused); time.end=T
  sets a new end, to extend a run that has completed."""

OUTPUTS = """\
outputs (DIR):
  result.h5 (every output time: tether, satellites, climbers, libration, energy; provenance),
  tether.h5 with tether.xdmf (ParaView's Xdmf3 readers) and tether_xdmf2.xdmf (its XDMFReader),
  checkpoint.h5.  --quiet prints nothing on success (warnings and errors still print)."""

SWEEP = """\
the sweep file (TOML):
  scene = "BASE.toml" (the base scene), [set] (keys of every member), [grid] (lists of values:
  every combination is a member), [[zip]] (lists varied together), [[variants]] (explicit
  members), group_size = N (MPI ranks per member), member_time_limit = SECONDS.  Under
  'mpiexec -n P tts-petsc sweep ...' the members run P / group_size at a time, each into
  DIR/members/NAME/; DIR/summary.csv and DIR/summary.h5 gather their figures.  The same command
  again runs only the members not yet completed (an interrupted sweep continues);
  --retry-failed also the failed ones."""

SWEEP_OPTIONS = """\
scene overrides and PETSc options:
  section.key=value applies to every member (as [set] in the sweep file).  -petsc_options
  (-ts_type beuler, -snes_rtol 1e-10, ...) apply to every member's run and win over its scene's
  [petsc] table; an option that no solver object reads is refused (exit 2) unless
  --allow-unused-options."""

#: name -> (what it measures, its run time at TTS_BENCH_SCALE=1 as measured on a 2-core machine
#: that other jobs loaded (load average 6-13): alone it is several times shorter.
BENCHMARKS = {
    "case2": ("the paper's Case 2 (9,800 s, BDF2, dt = 1 s, no files): wall time, Newton "
              "iterations, where the time goes (PETSc log events), the libration error against a "
              "converged run, and error-controlled steps beside it", "about 4 min"),
    "tradeoff": ("libration and position error against wall time over the time step (fixed and "
                 "error-controlled), the integrator and the element count", "about 4 min"),
    "sweep": ("'tts-petsc sweep' of 8 Case 2 members on 1 and on 2 ranks: wall times and the "
              "speed-up", "about 30 min"),
    "scaling": ("set-up time, cost per step, cost of one output and peak memory from 1e2 to 1e6 "
                "elements on 1 to 4 ranks (oversubscribed ones labelled), each point a fresh process",
                "about 20 min"),   # summed from its points' measured set-up and step times (1e6: ~6 min set-up)
    "hanging": ("a 20-element tether swinging under uniform gravity, files written: wall time per "
                "step and per output, and where a step's time goes", "about 1 min"),
    "fidelity": ("cost and error of each fidelity level (elastic Green or engineering strain, "
                 "rigid massive or massless) on six scenes, against a finer run", "about 11 min"),
    "peers": ("a swinging tether by tts-petsc's configurations and, when installed, MoorDyn's: the "
              "fastest configuration of each at each error level", "about 4 min"),
    "ranks": ("the lumped-mass explicit steps of a 1e5-element swinging tether on 1 and on 2 MPI "
              "ranks, each run a fresh mpiexec process: time a sub-step and the ratio", "about 3 min"),
}

#: The benchmarks whose tables ``--markdown FILE`` writes.
MARKDOWN_BENCHMARKS = ("case2", "tradeoff", "sweep", "hanging", "fidelity", "peers", "ranks")


def bench_epilog(width: int = 96) -> str:
    """Each benchmark's purpose and run time, the scale variable and ``--markdown``."""
    import textwrap
    lines = ["benchmarks (run times measured on a 2-core machine shared with other jobs; alone they are",
             "several times shorter):"]
    for name, (purpose, minutes) in BENCHMARKS.items():
        lines += textwrap.wrap(f"{purpose} ({minutes})", width, initial_indent=f"  {name:<10}",
                               subsequent_indent=" " * 12)
    lines.append("")
    lines += textwrap.wrap(
        "TTS_BENCH_SCALE=F (default 1) multiplies every simulated time span (and the steps of scaling): "
        "'TTS_BENCH_SCALE=0.1 tts-petsc bench case2' runs a tenth of it.  PETSc options given on the "
        "command line apply to every run except what a study sets (the integrator).  --markdown FILE "
        "writes the tables as a Markdown fragment to FILE (bench " + ", ".join(MARKDOWN_BENCHMARKS) + ").",
        width)
    return "\n".join(lines)


def _exit_codes(command: str) -> str:
    return "\n".join([f"exit codes ({command}):"] + exit_code_lines())


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors that `agree` prints once (not usage text and an exit)."""

    def error(self, message):
        raise Refusal(f"{message} (see {self.prog} --help)")


def _sub(commands, name, help_text, description, epilog_parts):
    return commands.add_parser(name, help=help_text, description=description,
                               epilog="\n\n".join(epilog_parts),
                               formatter_class=argparse.RawDescriptionHelpFormatter)


def parser() -> argparse.ArgumentParser:
    """The ``tts-petsc`` parser: ``run``, ``sweep`` and ``bench`` (PETSc options are split off
    before it sees the arguments: :func:`tts_petsc.cli.split_petsc_arguments`)."""
    top = Parser(prog="tts-petsc", description=DESCRIPTION, epilog=TOP_EPILOG,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    top.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = top.add_subparsers(dest="command", required=True, title="commands")
    _run_arguments(_sub(commands, "run", "simulate one scene (a TOML file) into an output directory",
                        "Simulate one scene into an output directory, or continue a run from its checkpoint.",
                        [OVERRIDES, PETSC, RESTART, OUTPUTS, _exit_codes("run")]))
    _sweep_arguments(_sub(commands, "sweep", "run the variants of a scene in a sweep file, side by side",
                          "Run every member of a sweep file: variations of one scene, side by side "
                          "under MPI.", [SWEEP, SWEEP_OPTIONS, _exit_codes("sweep")]))
    bench = _sub(commands, "bench", "benchmarks: cost and accuracy on this machine",
                 "Measure the program's cost and accuracy on this machine; prints a report.", [bench_epilog()])
    bench.add_argument("which", choices=list(BENCHMARKS), metavar="WHICH",
                       help="which benchmark: " + ", ".join(BENCHMARKS))
    bench.add_argument("--markdown", metavar="FILE", action="append",
                       help="also write the benchmark's tables as a Markdown fragment to FILE (again for "
                            "more files); a FILE with the benchmark's markers (README.md) gets its summary "
                            "between them")
    return top


def _run_arguments(run) -> None:
    run.add_argument("scene", nargs="?", help="scene file (TOML); not with --restart")
    run.add_argument("-o", "--output", metavar="DIR", help="output directory (required unless --restart)")
    run.add_argument("--restart", metavar="DIR",
                     help="continue the run in DIR from its checkpoint.h5, appending to its files "
                          "(only time.end=T may be overridden, to extend the run)")
    run.add_argument("--checkpoint-every", type=float, default=60.0, metavar="SECONDS",
                     help="wall time between checkpoints (default 60; 0: none in between: only after "
                          "the first step, at the end and on an interrupt)")
    run.add_argument("--force", action="store_true", help="overwrite an existing result in DIR")
    run.add_argument("--quiet", action="store_true",
                     help="print nothing on success (no start, progress or completion lines)")
    run.add_argument("--allow-unused-options", action="store_true",
                     help="do not refuse PETSc options that no solver object reads "
                          "(the -tts_allow_unused_options option)")
    run.add_argument("overrides", nargs="*", metavar="section.key=value",
                     help="scene overrides, e.g. time.dt=0.5 climbers.0.speed=2")


def _sweep_arguments(sweep) -> None:
    sweep.add_argument("sweep_file", help="sweep file (TOML): a base scene and its variations")
    sweep.add_argument("-o", "--output", metavar="DIR", help="output directory (required unless --list)")
    sweep.add_argument("--list", action="store_true",
                       help="print the members (and, with -o, their status) without running them")
    sweep.add_argument("--group-size", type=int, metavar="N",
                       help="MPI ranks per member (default: the sweep file's group_size, or 1)")
    sweep.add_argument("--member-time-limit", type=float, metavar="SECONDS",
                       help="wall time a member may take before it fails (default: the sweep file's "
                            "member_time_limit, or none)")
    sweep.add_argument("--retry-failed", action="store_true",
                       help="run the members that failed in an earlier run again")
    sweep.add_argument("--force", action="store_true",
                       help="run every member again, also into a directory of another sweep")
    sweep.add_argument("--quiet", action="store_true",
                       help="print nothing on success (no plan or progress lines)")
    sweep.add_argument("--allow-unused-options", action="store_true",
                       help="do not refuse PETSc options that no solver object reads")
    sweep.add_argument("overrides", nargs="*", metavar="section.key=value",
                       help="scene overrides for every member (as [set] in the sweep file)")
