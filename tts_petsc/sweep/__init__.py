"""Parameter sweeps: many variants of a scene in one MPI job (README "Sweeps").

``tts-petsc sweep SWEEP.toml -o DIR`` runs every member of a sweep file; the pieces, one
responsibility each:

* :mod:`.spec`: the sweep file (TOML) -> numbered, named members, each a base scene and its
  ``section.key=value`` overrides (no PETSc, no MPI);
* :mod:`.figures`: the hook that computes a member's summary figures while it runs (no PETSc);
* :mod:`.summary`: the member records (``members/<name>/member.json``) and the summary files
  (``summary.csv``, ``summary.h5``) built from them (no PETSc);
* :mod:`.schedule`: ``COMM_WORLD`` split into groups, members handed to groups as they become
  free, one member run as ``tts-petsc run`` runs it.
"""
from .spec import Member, Sweep, SweepError, load_sweep

__all__ = ["Member", "Sweep", "SweepError", "load_sweep"]
