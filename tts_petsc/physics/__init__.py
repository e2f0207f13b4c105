"""Pure numpy physics kernels (no PETSc, no MPI)."""
