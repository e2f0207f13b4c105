"""Shared test set-up: PETSc is initialised once, without the test runner's arguments."""
import petsc4py

petsc4py.init([])
