"""The compiled (numba) physics: the one definition of every per-element and per-node term the
run evaluates.

* :mod:`.jit`: how the kernels are compiled and cached (and where, when numba finds no place);
* :mod:`.tuples`: 3-vectors and symmetric 3x3 matrices as tuples;
* :mod:`.inertia`: the element's inertia with its exact gradient, mass matrix, frame chain rule,
  kinetic energy;
* :mod:`.gravity`: each gravity model's point function, the one dispatch on the model's code,
  the element's gravity by quadrature;
* :mod:`.element`: the parameter vector, elastic, frame-potential and damping terms, the fused
  element pass, and the element quantities of the set-up and the outputs;
* :mod:`.climbers`: each climber profile's path, the one dispatch on the profile's code, the
  speed jumps' impulse.

The assembly over the mesh (the DAE's residual and Jacobian) is :mod:`tts_petsc.compiled_assembly`.
An independent numpy version of the same physics is kept as the tests' oracle (``tests/oracle``).
"""
