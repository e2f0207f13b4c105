"""Command line: ``tts-petsc run SCENE -o DIR [--force] [section.key=value ...]``.

Minimal placeholder (scene loading and error reporting only); the run itself is added by the
driver. Library code raises exceptions; only this module turns them into exit codes.
"""

import argparse
import sys

from .scene import SceneError, load_scene


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tts-petsc", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="simulate one scene")
    run.add_argument("scene", help="scene file (TOML)")
    run.add_argument("-o", "--output", required=True, help="output directory")
    run.add_argument("--force", action="store_true", help="overwrite an existing result")
    run.add_argument("overrides", nargs="*", metavar="section.key=value",
                     help="scene overrides, e.g. time.dt=0.5 climbers.0.speed=2")
    return parser


def _error(message: str, code: int) -> None:
    print("tts-petsc: error: " + message, file=sys.stderr)
    sys.exit(code)


def main(argv=None) -> None:
    """Entry point of the ``tts-petsc`` program."""
    parser = _parser()
    # Overrides may come before or after -o DIR: argparse leaves the later ones unparsed.
    args, extra = parser.parse_known_args(argv)
    unknown = [arg for arg in extra if arg.startswith("-")]
    if unknown:
        parser.error("unrecognized arguments: " + " ".join(unknown))
    if args.command == "run":
        try:
            scene = load_scene(args.scene, list(args.overrides) + extra)
        except SceneError as error:
            _error(str(error), 2)
        _error(f"scene {scene.name!r} is valid, but running it is not implemented yet", 1)
