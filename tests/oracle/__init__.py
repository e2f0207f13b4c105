"""The independent oracle: the same physics as the package's compiled kernels, written again in
vectorised numpy (complex-step Jacobian of the inertia instead of the hand-derived one; the
numpy field and profile formulas instead of the compiled point functions).  The parity tests
hold the compiled passes to it at round-off, and ``tests/test_regression.py`` runs it against the
regression files (with which they were made).  Nothing in the package imports it.

* :mod:`.element`: the element's kinetic, strain and gravity terms (vectorised over elements);
* :mod:`.frame`: the rotating frame's shifted motion, frame potential, point masses;
* :mod:`.gravity`: the numpy fields of the gravity models (:data:`FIELDS`, by model name);
* :mod:`.profiles`: the numpy climber paths (:data:`PATHS`, by profile name) and the impulse;
* :mod:`.problem`: :class:`OracleProblem`, the DAE's callbacks in numpy, and
  :class:`OracleSimulation`, a Simulation that runs them.
"""
