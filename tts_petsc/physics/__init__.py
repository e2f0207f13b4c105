"""The physics: the compiled kernels (:mod:`.kernels`), the gravity models and climber profiles
(registries :mod:`.gravity`, :mod:`.profiles`), the element's layout and output quantities
(:mod:`.element`), the rotating frame (:mod:`.frame`) and the orbital frame (:mod:`.orbital`).
No PETSc, no MPI."""
