"""Command line: ``tts-petsc run SCENE -o DIR [--force] [section.key=value ...] [-petsc_option ...]``.

Arguments of the form ``section.key=value`` override scene keys; arguments starting with a single
dash (``-ts_type bdf``, ``-log_view``) go to the PETSc options database and win over the scene's
``[petsc]`` table.  Library code raises exceptions; only this module turns them into exit codes:
0 success, 2 bad input (scene, overrides, output directory), 3 solver failure, 130 interrupted.
"""

import argparse
import signal
import sys
from pathlib import Path

from .scene import SceneError, load_scene

RESULT_FILES = ("result.h5", "tether.xdmf", "tether_xdmf2.xdmf", "tether.h5")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tts-petsc", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="simulate one scene")
    run.add_argument("scene", help="scene file (TOML)")
    run.add_argument("-o", "--output", required=True, help="output directory")
    run.add_argument("--force", action="store_true", help="overwrite an existing result")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument("overrides", nargs="*", metavar="section.key=value",
                     help="scene overrides, e.g. time.dt=0.5 climbers.0.speed=2")
    bench = commands.add_parser("bench", help="benchmarks (see README 'Benchmarks')")
    bench.add_argument("which", choices=["case2", "tradeoff"], help="which benchmark")
    return parser


def _error(message: str, code: int) -> None:
    print("tts-petsc: error: " + message, file=sys.stderr)
    sys.exit(code)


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


def _check_output(directory: Path, force: bool):
    existing = [name for name in RESULT_FILES if (directory / name).exists()]
    if existing and not force:
        _error(f"{directory}/{existing[0]} exists: choose another -o directory, or add --force to "
               f"overwrite it", 2)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        _error(f"-o {directory}: cannot create the output directory ({error.strerror})", 2)


def main(argv=None) -> None:
    """Entry point of the ``tts-petsc`` program."""
    argv = sys.argv[1:] if argv is None else list(argv)
    own, petsc_args = split_petsc_arguments(argv)
    parser = _parser()
    args, extra = parser.parse_known_args(own)
    unknown = [arg for arg in extra if arg.startswith("-")]
    if unknown:
        parser.error("unrecognized arguments: " + " ".join(unknown))
    if args.command == "bench":
        _init_petsc(petsc_args)
        from . import bench
        bench.main(args.which)
        return
    try:
        scene = load_scene(args.scene, list(args.overrides) + extra)
    except SceneError as error:
        _error(str(error), 2)
    _init_petsc(petsc_args)
    from petsc4py import PETSc
    from .driver import SolverError, Simulation
    output = Path(args.output)
    if PETSc.COMM_WORLD.rank == 0:
        _check_output(output, args.force)
    try:
        sim = Simulation(scene)
    except SceneError as error:
        _error(str(error), 2)
    PETSc.Sys.Print(f"tts-petsc: {scene.name}: {sim.state.nodes.count - 1} elements, {len(scene.climbers)} "
                    f"climber(s), t = 0 .. {scene.time.end:g} s, dt = {scene.time.dt:g} s, "
                    f"{PETSc.COMM_WORLD.size} rank(s), TS {sim.ts.getType()}")
    # A batch system's SIGTERM (time limit) ends the run like Ctrl-C: outputs flushed, status
    # "interrupted".
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = sim.run(output, progress=not args.quiet)
    except SolverError as error:
        _error(str(error).splitlines()[0], 3)
    except KeyboardInterrupt:
        _error(f"interrupted; {output}/result.h5 holds the outputs written so far", 130)
    PETSc.Sys.Print(f"tts-petsc: {result.summary()}; outputs in {output}/")


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _init_petsc(petsc_args):
    import petsc4py
    petsc4py.init([sys.argv[0]] + petsc_args)
