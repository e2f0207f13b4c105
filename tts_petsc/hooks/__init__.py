"""Hooks: what happens around the time steps of a run, each with its own cadence; hooks observe
the run and do not change it.

The time loop (:meth:`tts_petsc.driver.Simulation.run`) calls, on every rank and in list order,

* ``start(view)`` once, after set-up and before the first output;
* ``step(view)`` after every accepted time step (``view.step``: its
  :class:`~tts_petsc.stepping.StepRecord`);
* ``output(view, rows)`` at output times (``time.output``), with ``rows`` the output's
  diagnostics of README "Outputs" (a read-only mapping of read-only arrays) on rank 0 and None
  on the other ranks;
* ``remesh(view, event)`` after a divide or merge (``event``: a record of ``/remesh``);
* ``after_step(view)`` at the end of each step's work (outputs written, remeshing done): the run
  state is then complete (checkpoints);
* ``finish(view, result)`` once at the end, whatever the status (completed, failed,
  interrupted); hooks fill the result's figures, series and warnings.

``view`` is the run's :class:`~tts_petsc.hooks.view.RunView`: time, scene, step record, counters,
node list and masses, rank and communicator, the gathered state on request; read-only (its
arrays cannot be written, its attributes not assigned).  A user hook subclasses :class:`Hook`; a
plain callable ``f(view, rows)`` is an output hook.

The run's own hooks, by concern (a scene pays only for those it needs: no files without an
output directory):

* :mod:`~tts_petsc.hooks.statistics`: :class:`SolverStatistics` (``/solver``), :class:`Progress`;
* :mod:`~tts_petsc.hooks.series`: :class:`Series` (the result's series and figures);
* :mod:`~tts_petsc.hooks.energy`: :func:`visible_energy`, :class:`EnergyBalance`;
* :mod:`~tts_petsc.hooks.accuracy`: :class:`AccuracyWatch` (the run's warnings);
* :mod:`~tts_petsc.hooks.files`: :class:`OutputFiles`, :class:`Checkpoints`, :func:`provenance`.

The run's bookkeeping (step counters, drive work, the remesh decision, the initial energy) is
the driver's, not a hook's.
"""
from .accuracy import AccuracyWatch
from .base import Hook, OutputFunction, as_hook
from .energy import EnergyBalance, visible_energy
from .files import Checkpoints, OutputFiles, RankZeroWrites, provenance
from .series import Series
from .statistics import Progress, SolverStatistics
from .view import Integrator, RunView, readonly, readonly_rows

__all__ = ["Hook", "OutputFunction", "as_hook", "RunView", "Integrator", "readonly", "readonly_rows",
           "SolverStatistics", "Progress", "Series", "EnergyBalance", "visible_energy", "AccuracyWatch",
           "OutputFiles", "Checkpoints", "RankZeroWrites", "provenance"]
