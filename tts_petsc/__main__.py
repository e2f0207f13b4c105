"""``python -m tts_petsc``: the command line."""

from .cli import main

main()
