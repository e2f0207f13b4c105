"""PETSc TS / SNES / KSP set-up.

Precedence (lowest first): the defaults below, the scene's ``[petsc]`` table, the command line.
``setFromOptions()`` is called last, so the command line always wins.

Defaults follow the paper (Sec. III): backward Euler, full Newton steps, at most 10 iterations,
relative tolerances 1e-11 (residual and step), analytic Jacobian, direct solve (PETSc's LU; in
parallel the same LU on every rank through PCREDUNDANT).  The absolute residual tolerance 1e-10 sits a decade above the residual's round-off floor
(~1e-11: positions are node displacements from reference positions in the rotating frame).
"""
from __future__ import annotations

from petsc4py import PETSc

DEFAULTS = {
    "ts_type": "beuler",
    "ts_adapt_type": "none",
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
    "snes_max_it": "10",
    "snes_rtol": "1e-11",
    "snes_atol": "1e-10",
    "snes_stol": "1e-11",
    "ksp_type": "preonly",
    "pc_type": "lu",
}


def effective_options(scene_options: dict, comm, run_options: dict | None = None):
    """Insert defaults and scene options into the PETSc options database below anything the
    command line set, and ``run_options`` (the Python API's options of one run) above it.

    Returns the options in force (for provenance) and what to undo once the solver objects are
    configured: the keys inserted and the command-line values that ``run_options`` replaced, so
    that the next run in the same process starts from the command line again."""
    opts = PETSc.Options()
    layered = dict(DEFAULTS)
    if comm.size > 1:
        # The tether's system is small: every rank factors the whole matrix with PETSc's LU
        # (PCREDUNDANT), the same factorisation as on one rank, so 1 and 2 ranks agree to
        # round-off in the assembly (~1e-16).  MUMPS would give 7e-10 differences in the drive
        # force and cost 250 us per step on Case 2; large meshes will want it (or an iterative
        # solver) through the options.
        layered["pc_type"] = "redundant"
        layered["redundant_pc_type"] = "lu"
    layered.update(scene_options)
    undo = []
    for key, value in layered.items():
        if not opts.hasName(key):
            opts.setValue(key, value)
            undo.append((key, None))
    for key, value in (run_options or {}).items():
        key = key.lstrip("-")
        previous = opts.getString(key) if opts.hasName(key) else None
        if not any(k == key for k, _ in undo):
            undo.append((key, previous))
        opts.setValue(key, "" if value is True else str(value))
    return dict(opts.getAll()), undo


def remove_options(undo):
    """Undo :func:`effective_options`: delete what it inserted, restore what it replaced."""
    opts = PETSc.Options()
    for key, previous in undo:
        if previous is None:
            opts.delValue(key)
        else:
            opts.setValue(key, previous)


def create_ts(problem, mesh, scene, comm):
    """A TS for ``problem`` with the options database applied."""
    ts = PETSc.TS().create(comm=comm)
    ts.setDM(mesh.dm)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    ts.setEquationType(PETSc.TS.EquationType.DAE_IMPLICIT_INDEX1)
    F = mesh.create_global_vector()
    J = mesh.create_matrix()
    ts.setIFunction(problem.ifunction, F)
    ts.setIJacobian(problem.ijacobian, J, J)
    ts.setTime(0.0)
    ts.setTimeStep(scene.time.dt)
    ts.setMaxTime(scene.time.end)
    ts.setMaxSteps(10 ** 9)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setFromOptions()
    pc = ts.getSNES().getKSP().getPC()
    if pc.getType() == PETSc.PC.Type.FIELDSPLIT:
        state, multiplier = mesh.field_index_sets()
        pc.setFieldSplitIS(("state", state), ("multiplier", multiplier))
    return ts
