"""tts-petsc."""
