"""Command line: ``tts-petsc run SCENE -o DIR [--force] [--allow-unused-options] [section.key=value ...] [-petsc_option ...]``,
``tts-petsc run --restart DIR [time.end=T] [-petsc_option ...]``, ``tts-petsc sweep SWEEP.toml -o DIR
[--list] [--group-size N] [--retry-failed] [--force] ...`` or ``tts-petsc bench WHICH [--markdown FILE]``
(the parser and its help texts: :mod:`tts_petsc.cli_help`).

Arguments of the form ``section.key=value`` override scene keys; arguments starting with a single
dash (``-ts_type bdf``, ``-log_view``) go to the PETSc options database and win over the scene's
``[petsc]`` table.  Library code raises exceptions; only this module turns them into the exit
codes of :mod:`tts_petsc.exit_codes` (on an interrupt the run stops after the current step,
flushes its outputs and writes a checkpoint; further signals are ignored while it does).  A
refusal is one line on stderr, ``tts-petsc: error: ...``.

Under MPI every rank takes the same decision at each check (:func:`tts_petsc.cli_agree.agree`):
the command line, the scene and the PETSc options are checked on every rank, the output directory
on rank 0, and the verdicts are shared before the program goes on, so that a refusal on any rank
ends every rank with the same exit code and is printed once (by rank 0).  Nothing is written
before every check has passed.

One owner per directory (:mod:`tts_petsc.io.ownership`; the checks in :mod:`tts_petsc.cli_output`):
rank 0 takes the output directory's lock before it creates, truncates or removes anything there (a
run: after the set-up, then checks the directory again under the lock; ``--restart``: first of
all; a sweep: before its plan), and holds it until the process ends; a directory a live process
owns is refused.  SIGINT and SIGTERM during the set-up end the program with one line and exit 130,
an output directory it had just made removed again (:func:`main`).
"""

import os
import signal
import sys
import traceback
from pathlib import Path

from .cli_agree import Ended, Refusal, World, agree, fail, one_line
from .cli_help import parser as _parser
from .cli_output import (check_output, check_restart_directory, clear_undo, own_sweep_directory,
                         take_output, undo_setup)
from .exit_codes import INTERRUPTED, OUTPUT_FAILED, SOLVER_FAILED, UNEXPECTED
from .io.ownership import shown
from .scene import SceneError, load_scene


def split_petsc_arguments(argv):
    """Separate PETSc options (``-name [value]``) from the program's own arguments."""
    own, petsc = [], []
    i = 0
    known = {"-o", "--output", "--force", "--quiet", "-h", "--help"}
    while i < len(argv):
        arg = argv[i]
        if arg.startswith("-") and not arg.startswith("--") and arg not in known and len(arg) > 2:
            petsc.append(arg)
            if i + 1 < len(argv) and "=" not in argv[i + 1] and \
                    (not argv[i + 1].startswith("-") or _is_number(argv[i + 1])):
                petsc.append(argv[i + 1])
                i += 1
        else:
            own.append(arg)
        i += 1
    return own, petsc


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


# ---------------------------------------------------------------------------------------------
# PETSc
# ---------------------------------------------------------------------------------------------


def _init_petsc(petsc_args, allow_unused=False):
    """Initialise PETSc with the command line's options; a start-up failure is a `Refusal`.

    PETSc prints its own error stack for a bad start-up option (before petsc4py's error handler
    is in place): standard error is captured during start-up, replayed if it succeeds, and
    reduced to PETSc's one-line reason if it fails.
    """
    args = list(petsc_args) + (["-tts_allow_unused_options"] if allow_unused else [])
    for i, arg in enumerate(args):
        if arg == "-options_file":
            path = args[i + 1] if i + 1 < len(args) else ""
            if not os.path.isfile(path):
                raise Refusal(f"-options_file {path}: no such file".replace("  ", " "))
    import petsc4py
    with _captured_stderr() as captured, _signals_held():
        try:
            petsc4py.init([sys.argv[0]] + args)
            from petsc4py import PETSc  # noqa: F401  (PETSc starts here)
            failure = None
        except Exception as error:                # PETSc.Error, whose class may not import
            failure = error
    if failure is None:
        sys.stderr.write(captured.text)
        return
    lines = [line.split("PETSC ERROR:", 1)[1].strip() for line in captured.text.splitlines()
             if "PETSC ERROR:" in line]
    reasons = [line for line in lines[1:3] if line and not line.startswith("See ")]
    reason = reasons[-1] if reasons else one_line(failure)
    raise Refusal(f"PETSc could not start with the options {' '.join(petsc_args)}: {reason}")


class _captured_stderr:
    """File descriptor 2 into a temporary file (C libraries write there, not to sys.stderr)."""

    def __enter__(self):
        import tempfile
        sys.stderr.flush()
        self.text = ""
        self._file = tempfile.TemporaryFile()
        self._saved = os.dup(2)
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        sys.stderr.flush()
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode(errors="replace")
        self._file.close()
        return False


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------


def main(argv=None) -> None:
    """Entry point of the ``tts-petsc`` program."""
    argv = sys.argv[1:] if argv is None else list(argv)
    _interrupt_during_setup()
    world = None
    try:
        with _signals_held():
            world = World()
        _main(world, argv)
    except KeyboardInterrupt:
        # Ctrl-C or SIGTERM before the run started (the run's own handlers stop it between steps).
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)         # a further one (MPI_Abort's) ends it quietly
        undo_setup()
        message = "tts-petsc: error: interrupted before the run started; nothing was written"
        if world is not None and world.size > 1:
            # Every rank is signalled (mpiexec forwards the signal): rank 0 says it and ends the
            # job; another rank waits for that, and says it itself only if it came alone.
            if world.rank != 0:
                import time
                time.sleep(2.0)
            print(message, file=sys.stderr, flush=True)
            world.abort(INTERRUPTED)
        print(message, file=sys.stderr, flush=True)
        try:
            sys.stdout.flush()
        except Exception:
            pass
        os._exit(INTERRUPTED)              # no PETSc finalisation reports, no exit handlers to interrupt
    except Ended as ended:                 # a refusal or a failure, its line printed (cli_agree.fail)
        undo_setup()
        sys.exit(ended.code)
    except SystemExit:
        undo_setup()
        raise
    except BaseException:
        undo_setup()
        # An unexpected error on one rank must not leave the others waiting in a collective.
        if world is not None and world.size > 1:
            traceback.print_exc()
            sys.stderr.flush()
            world.abort(UNEXPECTED)
        raise


class _signals_held:
    """SIGINT and SIGTERM blocked while MPI or PETSc starts (and the threads they start inherit
    the mask): a signal that arrives then is delivered when the block ends, to this thread's
    handler; without it, one in ~10 was lost during MPI_Init."""

    _SIGNALS = {signal.SIGINT, signal.SIGTERM}

    def __enter__(self):
        self._old = signal.pthread_sigmask(signal.SIG_BLOCK, self._SIGNALS)
        return self

    def __exit__(self, *exc):
        signal.pthread_sigmask(signal.SIG_SETMASK, self._old)
        return False


def _raise_interrupt(signum, _stack_frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _interrupt_during_setup():
    """SIGINT and SIGTERM raise KeyboardInterrupt until the run installs its own handlers
    (:func:`_stop_on_signals`): the set-up stops where it is, with one line and exit 130."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _raise_interrupt)


def _main(world, argv):
    own, petsc_args = split_petsc_arguments(argv)
    parser = _parser()

    def parse():
        args, extra = parser.parse_known_args(own)
        unknown = [arg for arg in extra if arg.startswith("-")]
        if unknown:
            parser.error("unrecognized arguments: " + " ".join(unknown))
        return args, extra

    args, extra = agree(world, parse)
    if args.command == "sweep":
        _sweep(world, args, extra, petsc_args)
        return
    if args.command == "run":
        agree(world, lambda: _check_run_arguments(args, extra))
    if args.command == "bench":
        agree(world, lambda: _init_petsc(petsc_args))
        from . import bench
        agree(world, lambda: bench.main(args.which, args.markdown))   # an OptionsError ends it with exit 2
        return
    restart = args.restart is not None
    if restart:
        output = agree(world, lambda: check_restart_directory(args.restart) if world.rank == 0 else Path(args.restart))
    else:
        scene = agree(world, lambda: load_scene(args.scene, list(args.overrides) + extra))
        output = agree(world, lambda: check_output(args.output, args.force)
                        if world.rank == 0 else Path(args.output))
    agree(world, lambda: _init_petsc(petsc_args, args.allow_unused_options))
    _interrupt_during_setup()                    # again: PETSc's start-up may have set its own
    from petsc4py import PETSc
    from .driver import SolverError, Simulation, restart as restart_from
    from .io.results import OutputError
    if restart:
        sim = agree(world, lambda: restart_from(output, _end_time(args.overrides + extra), prefix=""))
        scene = sim.scene
    else:
        sim = agree(world, lambda: Simulation(scene, prefix=""))       # no options prefix: the process is the run's
        agree(world, lambda: take_output(output, args.force) if world.rank == 0 else None)
    start = f"t = {sim.state.time:g} (restart)" if restart else "t = 0"
    if not args.quiet:
        PETSc.Sys.Print(f"tts-petsc: {shown(scene.name)}: {sim.state.nodes.count - 1} elements, {len(scene.climbers)} "
                        f"climber(s), {start} .. {scene.time.end:g} s, {_steps_text(scene.time, sim)}, "
                        f"{PETSc.COMM_WORLD.size} rank(s), TS {sim.ts.getType()}")
    _stop_on_signals(sim)
    clear_undo()                                # from here on the run owns what it wrote
    try:
        result = sim.run(output, progress=not args.quiet, resume=restart,
                         checkpoint_seconds=args.checkpoint_every if args.checkpoint_every > 0 else float("inf"))
    except SolverError as error:
        fail(world, str(error).splitlines()[0], SOLVER_FAILED)
    except OutputError as error:
        fail(world, str(error), OUTPUT_FAILED)
    except KeyboardInterrupt:
        fail(world, f"interrupted at t = {sim.state.time:g} s; {output}/result.h5 holds the outputs so far; "
                     f"continue with: tts-petsc run --restart {output}", INTERRUPTED)
    if not args.quiet:
        PETSc.Sys.Print(f"tts-petsc: {result.summary()}; outputs in {output}/")


def _sweep(world, args, extra, petsc_args):
    """``tts-petsc sweep SWEEP.toml -o DIR``: every refusal on every rank (exit 2) before any
    member runs; then the members (tts_petsc/sweep/schedule.py); exit 0 all completed, 3 a member
    failed (the others ran), 4 the summary cannot be written, 130 interrupted."""
    from .sweep import load_sweep
    from .sweep.summary import listing
    sweep = agree(world, lambda: load_sweep(args.sweep_file, list(args.overrides) + extra))
    if args.list:
        text = agree(world, lambda: listing(sweep, args.output) if world.rank == 0 else "")
        if world.rank == 0:
            try:
                print(text, flush=True)
            except BrokenPipeError:          # --list | head
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return

    def check_arguments():
        if args.output is None:
            raise Refusal("sweep needs -o/--output DIR (or --list to print the members)")
        if world.comm is None:
            raise Refusal("sweep needs mpi4py (apt-get install python3-mpi4py, or pip install mpi4py)")
        size = args.group_size if args.group_size is not None else sweep.group_size or 1
        where = "--group-size" if args.group_size is not None else "group_size"
        if size < 1:
            raise Refusal(f"{where} {size}: must be at least 1 (MPI ranks per member)")
        if size > world.size:
            raise Refusal(f"{where} {size}: the job has {world.size} MPI rank(s); choose at most {world.size} "
                           f"or run on more ranks (mpiexec -n {size} ...)")
        limit = args.member_time_limit if args.member_time_limit is not None else sweep.member_time_limit
        if limit is not None and not limit > 0:
            raise Refusal(f"--member-time-limit {limit:g}: must be a positive number of seconds")
        return size, limit

    group_size, limit = agree(world, check_arguments)
    directory = agree(world, lambda: own_sweep_directory(args.output, sweep, args.force)
                       if world.rank == 0 else Path(args.output))
    agree(world, lambda: _init_petsc(petsc_args, args.allow_unused_options))
    from .sweep.schedule import SweepRun
    runner = SweepRun(sweep, directory, world.comm, group_size=group_size, member_time_limit=limit,
                      retry_failed=args.retry_failed, force=args.force, progress=not args.quiet)
    start = agree(world, lambda: runner.plan() if world.rank == 0 else "")
    if world.rank == 0 and not args.quiet:
        print(start, flush=True)

    def handler(signum, _stack_frame):
        runner.request_stop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    clear_undo()
    code, message = runner.run()
    if code:
        fail(world, message, code)


def _check_run_arguments(args, extra):
    """``run SCENE -o DIR ...`` or ``run --restart DIR [time.end=T]``."""
    every = args.checkpoint_every
    if not (every >= 0 and every == every):                  # negative, NaN
        raise Refusal(f"--checkpoint-every {every:g}: must be 0 (checkpoints only after the first step, at "
                       f"the end and on an interrupt) or a positive number of seconds of wall time")
    if args.restart is None:
        if args.scene is None or args.output is None:
            raise Refusal("run needs a scene file and -o/--output DIR (or --restart DIR to continue a run)")
        return
    if args.scene is not None and "=" in args.scene:          # an override, not a scene file
        args.overrides.insert(0, args.scene)
        args.scene = None
    if args.scene is not None:
        raise Refusal(f"--restart {args.restart}: the scene comes from the checkpoint; drop {args.scene}")
    if args.output is not None and Path(args.output).resolve() != Path(args.restart).resolve():
        raise Refusal(f"--restart {args.restart} writes to the same directory; drop -o {args.output}")
    for text in args.overrides + extra:
        if not text.startswith("time.end="):
            raise Refusal(f"--restart: {text!r}: only time.end=T may be overridden when a run continues")


def _steps_text(time, sim):
    """The time steps of a run, for its opening line."""
    if time.tolerance is None:
        return f"dt = {time.dt:g} s"
    return (f"error-controlled steps (time.tolerance = {time.tolerance:g} m; first {time.dt:g} s, "
            f"at most {sim.planner.dt_max:g} s)")


def _end_time(overrides):
    """The ``time.end=T`` of a restart's overrides, or None."""
    for text in overrides:
        value = text.partition("=")[2]
        try:
            end = float(value)
        except ValueError:
            end = float("nan")
        if not (end > 0 and end < float("inf")):
            raise SceneError(f"time.end = {value!r}: must be a positive number of seconds") from None
        return end
    return None


def _stop_on_signals(sim):
    """SIGINT and SIGTERM (a batch system's time limit) stop the run after the current step:
    outputs flushed, a checkpoint written, status "interrupted".  Later signals are ignored, so
    that a second Ctrl-C cannot break the final flush (kill -9 still ends it; files survive)."""
    def handler(signum, _stack_frame):
        sim.stop_requested = True
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
