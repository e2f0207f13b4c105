"""PETSc TS / SNES / KSP set-up, with options as strict as scenes.

Precedence (lowest first): the defaults below, the scene's ``[petsc]`` table, the command line.
``setFromOptions()`` is called last, so the command line always wins.

Defaults follow the paper (Sec. III): backward Euler, full Newton steps, at most 10 iterations,
relative tolerances 1e-11 (residual and step), analytic Jacobian, direct solve (PETSc's LU in the
natural (tether) order, which has no fill; in parallel the same LU on every rank through
PCREDUNDANT).  The absolute residual tolerance 1e-10 sits a decade above the residual's round-off floor
(~1e-11: positions are node displacements from reference positions in the rotating frame).

Every option is checked before a run starts, and a refusal raises `OptionsError` (a
`SceneError`: the command line exits with code 2) with one line naming the option, its value and
the fix:

* options that contradict the scene (``-ts_dt``, ``-ts_max_time``, ``-ts_max_steps``,
  ``-ts_exact_final_time``, adaptive steps, ...) and integrators this DAE cannot use
  (`check_options`);
* values PETSc would refuse with a traceback, or accept with a silently wrong run (unknown types,
  ``-snes_rtol 2``, ``-snes_max_it -1``, a tolerance without a value);
* options no solver object read (`unused_options`): a typo, or an option of a type not in use.
  Preconditioners that build sub-solvers when they are set up (redundant, fieldsplit, ...) read
  their sub-options only then, so `create_ts` sets them up on a stand-in operator first; options
  that PETSc reads at start-up, at exit, or during and after the solve (``-log_view``,
  ``-options_left``, viewers ``*_view*``, ``*_converged_reason``, ``-snes_test_jacobian``) are
  never refused (`_READ_ELSEWHERE`).  ``-tts_allow_unused_options`` (the command line's
  ``--allow-unused-options``) skips this last check.
"""
from __future__ import annotations

import ctypes
import difflib
import math
import os
import re
import sys
import tempfile

from petsc4py import PETSc

import numpy as np

from .layout import DOFS_PER_NODE, X_DOFS
from .scene import MAX_STEPS, SceneError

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
#: In parallel: the tether's system is small: every rank factors the whole matrix with PETSc's LU
#: (PCREDUNDANT), the same factorisation as on one rank, so 1 and 2 ranks agree to round-off in
#: the assembly (~1e-16).  MUMPS would give 7e-10 differences in the drive force and cost 250 us
#: per step on Case 2; large meshes will want it (or an iterative solver) through the options.
PARALLEL_DEFAULTS = {"pc_type": "redundant", "redundant_pc_type": "lu",
                     "redundant_pc_factor_mat_ordering_type": "natural"}
#: With the default LU: the matrix is banded in the DM's node order (tether order), so the natural
#: ordering has no fill, where PETSc's default (nested dissection) fills it by 1.5x: a step at
#: 1e5 elements costs 0.33 s instead of 0.46 s (the factorisation 98 ms instead of 170 ms, the
#: triangular solves 32 ms instead of 70 ms; README "Benchmarks").
SERIAL_DEFAULTS = {"pc_factor_mat_ordering_type": "natural"}

#: Defaults of error-controlled steps (scene key ``time.tolerance``), over `DEFAULTS`: BDF2, whose
#: local error estimate PETSc's basic adaptor uses, in the max norm over the weighted dofs (the
#: tolerance holds for every node, not for their root mean square); a failed Newton solve is a
#: rejected step,
#: retried at a quarter of the length inside TSStep (-ts_adapt_scale_solve_failed), whatever the
#: number of failures so far (-ts_max_snes_failures -1; each step may be rejected -ts_max_reject
#: times, then the driver halves it).  ``ts_adapt_dt_max`` comes from the scene (`adaptive_defaults`).
ADAPTIVE_DEFAULTS = {"ts_type": "bdf", "ts_bdf_order": "2", "ts_adapt_type": "basic",
                     "ts_adapt_wnormtype": "infinity", "ts_max_snes_failures": "-1"}

#: Adaptors that control the local error estimate (with ``time.tolerance``).
ERROR_ADAPTORS = ("basic", "dsp")

#: Option that switches the unused-options check off (``--allow-unused-options``).
ALLOW_UNUSED = "tts_allow_unused_options"


class OptionsError(SceneError):
    """A PETSc option the run cannot use: one line naming it, its value and what is allowed.

    ``key`` is the option's name without the dash (``"ts_type"``).
    """


# ---------------------------------------------------------------------------------------------
# Building the TS
# ---------------------------------------------------------------------------------------------


def adaptive_defaults(time) -> dict:
    """The defaults a scene's ``[time]`` adds: with ``tolerance``, `ADAPTIVE_DEFAULTS` and the
    largest step ``-ts_adapt_dt_max`` (``time.dt_max``, else ``time.dt``); without, none."""
    if time.tolerance is None:
        return {}
    dt_max = time.dt_max if time.dt_max is not None else time.dt
    return dict(ADAPTIVE_DEFAULTS, ts_adapt_dt_max=repr(float(dt_max)))


def effective_options(scene_options: dict, comm, run_options: dict | None = None, defaults=None):
    """Insert defaults and scene options into the PETSc options database below anything the
    command line set, and ``run_options`` (the Python API's options of one run) above it.
    ``defaults`` (`adaptive_defaults`) go over `DEFAULTS`, below the scene's ``[petsc]``.

    Returns the options in force (for provenance) and what to undo once the solver objects are
    configured: the keys inserted and the command-line values that ``run_options`` replaced, so
    that the next run in the same process starts from the command line again."""
    opts = PETSc.Options()
    layered = dict(DEFAULTS)
    layered.update(defaults or {})
    layered.update(scene_options)
    if "pc_type" not in scene_options and not opts.hasName("pc_type"):
        # Only when the default PC is the one in use: under another PC these options would
        # count as unused (the redundant PC's sub-solver reads its own at set-up).
        layered.update(PARALLEL_DEFAULTS if comm.size > 1 else SERIAL_DEFAULTS)
    undo = []
    _SOURCES.clear()
    _SOURCES.update({key: "command line" for key in opts.getAll()})
    for key, value in layered.items():
        if not opts.hasName(key):
            opts.setValue(key, value)
            undo.append((key, None))
            _SOURCES[key] = "scene" if key in scene_options else "default"
    for key, value in (run_options or {}).items():
        key = key.lstrip("-")
        previous = opts.getString(key) if opts.hasName(key) else None
        if not any(k == key for k, _ in undo):
            undo.append((key, previous))
        opts.setValue(key, "" if value is True else str(value))
        _SOURCES[key] = "run"
    return dict(opts.getAll()), undo


#: Where each option in the database came from, by name, while :func:`effective_options` has
#: its layers in the database: "command line", "scene", "default" (this module's) or "run" (the
#: Python API's options of one run).  Messages name the true source (a value compared with the
#: scene's would blame the scene for a command-line value that equals it but for a space).
_SOURCES: dict = {}


def remove_options(undo):
    """Undo :func:`effective_options`: delete what it inserted, restore what it replaced."""
    _SOURCES.clear()
    opts = PETSc.Options()
    for key, previous in undo:
        if previous is None:
            opts.delValue(key)
        else:
            opts.setValue(key, previous)


def create_ts(problem, mesh, scene, comm, *, check_unused=None):
    """A TS for ``problem`` with the options database applied and checked.

    Parameters
    ----------
    check_unused : bool or None
        Refuse options that no solver object read.  None: unless the database holds
        ``-tts_allow_unused_options``.

    Raises
    ------
    OptionsError
        An option contradicts the scene, has a value PETSc or this problem cannot use, or (with
        `check_unused`) was read by no solver object.  Raised on every rank.
    """
    scene_options = scene.petsc_options()
    check_options(scene_options, adaptive=scene.time.tolerance is not None)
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
    ts.setMaxSteps(MAX_STEPS)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    try:
        with _petsc_refusal(scene_options):
            ts.setFromOptions()
        pc = ts.getSNES().getKSP().getPC()
        if pc.getType() == PETSc.PC.Type.FIELDSPLIT:
            state, multiplier = mesh.field_index_sets()
            pc.setFieldSplitIS(("state", state), ("multiplier", multiplier))
        if check_unused is None:
            check_unused = not PETSc.Options().getBool(ALLOW_UNUSED, False)
        unused = unused_options(comm, scene_options)
        if unused:
            # Sub-solvers (redundant_*, fieldsplit_*_*, ...) read their options when their
            # preconditioner is set up: do it now, while the scene's options are in the
            # database (also when unused options are allowed), and look again.
            with _petsc_refusal(scene_options):
                _set_up_sub_solvers(ts, J)
            unused = unused_options(comm, scene_options)
        if check_unused:
            superseded = [(n, v) for n, v in unused if _superseded(n, v, scene_options)]
            unused = [item for item in unused if item not in superseded]
            if unused:
                raise _unused_error(unused, ts, scene_options)
            for name, value in superseded:
                if name in _noted:
                    continue
                _noted.add(name)
                PETSc.Sys.Print(f"tts-petsc: note: {_show(name, value, scene_options)} is for "
                                f"a type the command line replaced; not used", comm=comm)
    except BaseException:
        ts.destroy()
        raise
    return ts


def error_tolerance_vector(ts, mesh, fixed_nodes=()):
    """Make TSAdapt's error norm cover the positions X of the free nodes only: returns the
    absolute tolerance vector given to the TS, 1 on those dofs and 0 elsewhere, for the caller to
    scale to the tolerance in m before each step (it stays the TS's).  No relative tolerance (X
    holds displacements from reference positions, whose size means nothing).  Zero tolerances are
    skipped and not counted by PETSc's TSErrorWeightedNorm (its ``tol > 0`` tests, PETSc 3.18 and
    later): the algebraic p, w, lambda, a prescribed body's X and V (imposed exactly), and the
    velocities V (their local error reaches the positions in the next steps, and weighting it
    would make the steps resolve fast tether vibrations of amplitudes far below the tolerance)."""
    atol = mesh.create_global_vector()
    rtol = atol.duplicate()
    weights = np.zeros((len(mesh.owned_nodes), DOFS_PER_NODE))
    weights[:, X_DOFS] = 1.0
    weights[np.isin(mesh.owned_nodes, list(fixed_nodes))] = 0.0
    atol.setArray(weights.ravel())
    rtol.set(0.0)
    ts.setTolerances(rtol=rtol, atol=atol)
    rtol.destroy()
    return atol


_petsc_library = []


def _library():
    """The PETSc library petsc4py is linked with (loaded once)."""
    if not _petsc_library:
        _petsc_library.append(ctypes.CDLL(PETSc.__file__))
    return _petsc_library[0]


def _int_type():
    return ctypes.c_int64 if np.dtype(PETSc.IntType).itemsize == 8 else ctypes.c_int32


def _adapt_handle(ts):
    adapt = ctypes.c_void_p()
    _checked(_library().TSGetAdapt(ctypes.c_void_p(ts.handle), ctypes.byref(adapt)), "TSGetAdapt")
    return adapt


def _checked(code, name):
    if code != 0:
        raise RuntimeError(f"{name} failed: PETSc error code {code}")


def set_always_accept(ts, flag):
    """TSAdaptSetAlwaysAccept (not wrapped by petsc4py 3.18): accept the next steps whatever
    their error estimate (a speed jump's step)."""
    _checked(_library().TSAdaptSetAlwaysAccept(_adapt_handle(ts), ctypes.c_int(bool(flag))),
             "TSAdaptSetAlwaysAccept")


def bdf_order(ts):
    """TSBDFGetOrder (not wrapped by petsc4py 3.18)."""
    order = _int_type()()
    _checked(_library().TSBDFGetOrder(ctypes.c_void_p(ts.handle), ctypes.byref(order)), "TSBDFGetOrder")
    return int(order.value)


def set_bdf_order(ts, order):
    """TSBDFSetOrder (not wrapped by petsc4py 3.18)."""
    _checked(_library().TSBDFSetOrder(ctypes.c_void_p(ts.handle), _int_type()(order)), "TSBDFSetOrder")


def _set_up_sub_solvers(ts, J):
    """Set the KSP up on a stand-in operator (the identity in J's nonzero pattern) so that every
    preconditioner builds and configures its sub-solvers now.

    The first Newton step sets the real Jacobian, and PCSetOperators then resets the
    preconditioner's state, so it is built again from it: the same ordering and factorisation as
    without this (measured: bit-identical outputs with -pc_type redundant -redundant_pc_type lu,
    also with -snes_lag_preconditioner 2 [-snes_lag_preconditioner_persists] or -2, and with
    -ksp_reuse_preconditioner, which SNES overrides at each Jacobian; PETSc refuses
    -snes_lag_preconditioner -1 from options).
    """
    ksp = ts.getSNES().getKSP()
    stand_in = J.duplicate()
    stand_in.shift(1.0)
    try:
        ksp.setOperators(stand_in, stand_in)
        ksp.setUp()
    finally:
        stand_in.destroy()


# ---------------------------------------------------------------------------------------------
# Values: contradictions with the scene, integrators, values PETSc would mishandle
# ---------------------------------------------------------------------------------------------

#: Integrators for this problem (README "Command line and solver options").
SUPPORTED_TS = ("beuler", "bdf", "theta", "cn")
_TS_HINT = ("this problem is an implicit index-1 DAE F(t, U, dU/dt) = 0 with an IFunction and "
            "IJacobian only; use beuler, bdf (-ts_bdf_order 1 or 2), theta (-ts_theta_theta 0.5 "
            "to 1) or cn")
_EXPLICIT = "an explicit method, which needs an RHS function this problem does not have"
_REFUSED_TS = {
    "euler": _EXPLICIT, "rk": _EXPLICIT, "ssp": _EXPLICIT, "glee": _EXPLICIT,
    "mprk": _EXPLICIT, "basicsymplectic": _EXPLICIT,
    "eimex": "an extrapolated IMEX method, which needs an RHS function",
    "mimex": "an IMEX method, which needs an RHS function",
    "arkimex": "not supported yet (an additive Runge-Kutta method with an error estimator that "
               "would need the algebraic multipliers excluded)",
    "rosw": "not supported yet (a Rosenbrock-W method with an error estimator that would need "
            "the algebraic multipliers excluded)",
    "alpha2": "for second-order systems written with an I2Function",
    "pseudo": "pseudo-transient continuation to a steady state, not a time integrator",
    "discgrad": "a discrete-gradient method, which needs gradient callbacks",
    "glle": "not supported (adaptive general linear methods, untested on this DAE)",
    "irk": "not supported (implicit Runge-Kutta, untested on this DAE)",
    "alpha": "not supported (generalized-alpha, untested on this DAE)",
    "radau5": "not supported (external package, untested on this DAE)",
    "sundials": "not supported (external package, untested on this DAE)",
    "python": "not supported (a user-written Python TS)",
}

#: What to set instead of a TS option that contradicts the scene.
_SCENE_SETS = {
    "ts_max_time": "the end time is the scene's time.end: set time.end instead",
    "ts_final_time": "the end time is the scene's time.end: set time.end instead",
    "ts_max_steps": "the number of steps is time.end / time.dt: set time.end or time.dt instead",
    "ts_run_steps": "the number of steps is time.end / time.dt: set time.end or time.dt instead",
    "ts_dt": "the time step is the scene's time.dt: set time.dt instead",
    "ts_time_step": "the time step is the scene's time.dt: set time.dt instead",
    "ts_init_time": "a run starts at t = 0 from the scene's initial state: set time.end for "
                    "its length",
    "ts_exact_final_time": "the last step is shortened to end exactly at time.end "
                           "(MATCHSTEP): set time.end instead",
    "ts_time_span": "output times are set by the scene's time.output: set time.output instead",
    "ts_rtol": "the error tolerance of adaptive steps is the scene's time.tolerance (m, node "
               "positions; PETSc's -ts_rtol/-ts_atol would not apply over it): set it instead",
    "ts_atol": "the error tolerance of adaptive steps is the scene's time.tolerance (m, node "
               "positions; PETSc's -ts_rtol/-ts_atol would not apply over it): set it instead",
}

#: -ts_adapt_* options that mean something with fixed steps too (a monitor of accepted steps).
_ADAPT_WITHOUT_TOLERANCE = ("ts_adapt_type", "ts_adapt_monitor")


#: -pc_factor_mat_solver_type values and the external package each needs.
_SOLVER_PACKAGES = {
    "mumps": "mumps", "superlu": "superlu", "superlu_dist": "superlu_dist",
    "umfpack": "suitesparse", "cholmod": "suitesparse", "klu": "suitesparse",
    "pastix": "pastix", "mkl_pardiso": "mkl_pardiso", "mkl_cpardiso": "mkl_cpardiso",
    "strumpack": "strumpack", "elemental": "elemental", "scalapack": "scalapack",
}


def _types(cls) -> list[str]:
    return sorted({v for k, v in vars(cls).items() if k.isupper() and isinstance(v, str)})


#: Options whose value names a PETSc type (any prefix), and the types petsc4py lists (for
#: messages only: PETSc itself refuses an unknown type).
_TYPE_OPTIONS = (
    (re.compile(r"(^|_)snes_linesearch_type$"), "line search", lambda: _line_search_types()),
    (re.compile(r"(^|_)snes_type$"), "SNES", lambda: _types(PETSc.SNES.Type)),
    (re.compile(r"(^|_)ksp_type$"), "KSP", lambda: _types(PETSc.KSP.Type)),
    (re.compile(r"(^|_)pc_type$"), "PC", lambda: _types(PETSc.PC.Type)),
)


def _line_search_types() -> list[str]:
    if hasattr(PETSc, "SNESLineSearch"):             # petsc4py >= 3.19
        return _types(PETSc.SNESLineSearch.Type)
    return ["basic", "bt", "cp", "l2", "ncglinear", "nleqerr", "none", "shell"]    # PETSc 3.18


def _real(text):
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _integer(text):
    try:
        return int(text)
    except (TypeError, ValueError):
        return None


def _numeric_rules():
    """(pattern, parse, accept, allowed): options whose values PETSc would refuse with a
    traceback or use to run something else than asked."""
    return (
        (re.compile(r"(^|_)(snes|ksp)_rtol$"), _real, lambda x: 0.0 <= x < 1.0,
         "a relative tolerance, a number from 0 to below 1"),
        (re.compile(r"(^|_)(snes|ksp)_atol$|(^|_)snes_stol$"), _real, lambda x: x >= 0.0,
         "a tolerance, a non-negative number"),
        (re.compile(r"(^|_)ksp_divtol$"), _real, lambda x: x > 0.0,
         "a divergence tolerance, a positive number"),
        (re.compile(r"(^|_)(snes|ksp)_max_it$|(^|_)snes_max_funcs$"), _integer,
         lambda x: x >= 1, "an iteration limit, an integer >= 1"),
        (re.compile(r"(^|_)snes_linesearch_max_it$"), _integer, lambda x: x >= 0,
         "an integer >= 0"),
        (re.compile(r"^ts_adapt_dt_(max|min)$"), _real, lambda x: x > 0.0,
         "a step length, a positive number (s)"),
        (re.compile(r"^ts_theta_theta$"), _real, lambda x: 0.5 <= x <= 1.0,
         "a number from 0.5 (implicit midpoint) to 1 (backward Euler): below 0.5 the theta "
         "method is not A-stable and the stiff axial modes of the tether blow up"),
    )


def check_options(scene_options=None, adaptive=False):
    """Refuse options in the database that contradict the scene or that this problem, or PETSc,
    cannot use (module doc); ``adaptive``: the scene sets ``time.tolerance``.  Raises
    `OptionsError`."""
    scene_options = scene_options or {}
    db = PETSc.Options().getAll()
    for name, raw in db.items():
        value = "" if raw is None else raw
        show = _Shown(name, value, scene_options)
        if name in _SCENE_SETS:
            raise OptionsError(f"{show}: {_SCENE_SETS[name]}", key=name)
        if name.endswith("_type") and not value.strip():
            raise OptionsError(f"{show}: needs a value (the name of a type)", key=name)
        for pattern, parse, accept, allowed in _numeric_rules():
            if pattern.search(name):
                if not value:
                    raise OptionsError(f"{show}: needs a value: {allowed}", key=name)
                number = parse(value)
                if number is None or not accept(number):
                    raise OptionsError(f"{show}: must be {allowed}", key=name)
        viewer_file = _viewer_file(name, value)
        if viewer_file is not None:
            folder = os.path.dirname(viewer_file) or "."
            if not os.path.isdir(folder):
                raise OptionsError(f"{show}: the folder {folder} of the viewer's file does not "
                                   f"exist", key=name)
        if re.search(r"(^|_)pc_factor_mat_solver_type$", name) and value:
            package = _SOLVER_PACKAGES.get(value, value)
            if value != "petsc" and not PETSc.Sys.hasExternalPackage(package):
                have = [t for t, p in _SOLVER_PACKAGES.items() if PETSc.Sys.hasExternalPackage(p)]
                raise OptionsError(f"{show}: this PETSc has no {value!r} solver package; it has "
                                   f"{', '.join(['petsc'] + have)}", key=name)
    ts_type = db.get("ts_type") or ""
    if ts_type in _REFUSED_TS:
        show = _show("ts_type", ts_type, scene_options)
        raise OptionsError(f"{show}: {_REFUSED_TS[ts_type]}; {_TS_HINT}", key="ts_type")
    if ts_type and ts_type not in SUPPORTED_TS:
        show = _show("ts_type", ts_type, scene_options)
        known = _types(PETSc.TS.Type)
        close = difflib.get_close_matches(ts_type, SUPPORTED_TS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise OptionsError(f"{show}: unknown TS type{hint}; {_TS_HINT} (PETSc's TS types: "
                           f"{', '.join(known)})", key="ts_type")
    _check_adaptive(db, scene_options, adaptive, ts_type)
    if "ts_bdf_order" in db:
        raw = db["ts_bdf_order"] or ""
        show = _Shown("ts_bdf_order", raw, scene_options)
        order = _integer(raw)
        if order is None or not 1 <= order <= 6:
            raise OptionsError(f"{show}: must be 1 or 2 (PETSc's BDF has orders 1 to 6; 3 and "
                               f"higher are not A-stable here)", key="ts_bdf_order")
        if order >= 3:
            raise OptionsError(f"{show}: BDF orders 3 to 6 are not A-stable: the stiff axial "
                               f"modes of the tether blow up (README 'Command line and solver "
                               f"options'); use 1 or 2", key="ts_bdf_order")


def _check_adaptive(db, scene_options, adaptive, ts_type):
    """Adaptive steps are the scene's (``time.tolerance``): without it no adaptor and no
    ``-ts_adapt_*`` option that would be silently ignored; with it an error-controlled adaptor
    (`ERROR_ADAPTORS`) over TSBDF, the integrator whose estimate was measured on this DAE."""
    adapt = db.get("ts_adapt_type")
    if not adaptive:
        if adapt is not None and adapt != "none":
            raise OptionsError(f"{_show('ts_adapt_type', adapt, scene_options)}: error-controlled "
                               f"steps are switched on by the scene key time.tolerance (m, the "
                               f"position error allowed by the end of the run): set it, e.g. "
                               f"time.tolerance=1e-3, instead of this option", key="ts_adapt_type")
        for name, value in db.items():
            if name.startswith("ts_adapt_") and name not in _ADAPT_WITHOUT_TOLERANCE:
                raise OptionsError(f"{_show(name, value, scene_options)}: an option of adaptive "
                                   f"steps, which the scene key time.tolerance switches on: set "
                                   f"it too, or remove the option (fixed steps are time.dt)",
                                   key=name)
        return
    if adapt not in ERROR_ADAPTORS:
        raise OptionsError(f"{_show('ts_adapt_type', adapt, scene_options)}: time.tolerance "
                           f"(error-controlled steps) needs an adaptor of the local error: "
                           f"{' or '.join(ERROR_ADAPTORS)} (the default is basic); for fixed "
                           f"steps remove time.tolerance", key="ts_adapt_type")
    if ts_type != "bdf":
        raise OptionsError(f"{_show('ts_type', ts_type, scene_options)}: time.tolerance "
                           f"(error-controlled steps) needs -ts_type bdf (order 1 or 2, the "
                           f"default 2), whose local error estimate is the one tested on this "
                           f"DAE; for fixed steps with this integrator remove time.tolerance",
                           key="ts_type")


_VIEWER_OPTION = re.compile(r"(^|_)(view|view_[a-z_]+|monitor|monitor_[a-z_]+|converged_reason"
                            r"|log_view|log_view_[a-z_]+|log_trace)$")


def _viewer_file(name, value):
    """The file a viewer option (``-log_view :out.txt``, ``-ts_monitor ascii:m.txt``) writes, or
    None: PETSc opens it only at the end of the run, or fails silently."""
    if not _VIEWER_OPTION.search(name) or ":" not in value:
        return None
    kind, _, rest = value.partition(":")
    if kind not in ("", "ascii", "binary", "hdf5", "vtk", "matlab"):
        return None
    return rest.split(":", 1)[0] or None


def _show(name, value, scene_options):
    """How a message names an option: as the scene wrote it, or as on the command line (a value
    with a leading or trailing space quoted, so that the space shows)."""
    value = "" if value is None else str(value)
    source = _SOURCES.get(name)
    if source is None:                  # not set through effective_options
        source = "scene" if name in scene_options and scene_options[name].strip() == value.strip() else "command line"
    if source == "scene" and name in scene_options:
        return f"petsc.{name} = {scene_options[name]!r} (the scene's [petsc] table)"
    real = _true_value(name, value)
    return f"-{name} {real if real == real.strip() else repr(real)}".rstrip()


class _Shown:
    """:func:`_show` when a message is formatted, not before (it reads the option's value,
    which marks the option used: a check must not make a typo look read)."""

    def __init__(self, name, value, scene_options):
        self.args = (name, value, scene_options)

    def __format__(self, spec):
        return format(_show(*self.args), spec)

    __str__ = lambda self: _show(*self.args)      # noqa: E731


def _true_value(name, value):
    """An option's value as the database holds it: petsc4py's ``getAll`` splits the database's
    text at spaces, dropping a leading one (``-ts_type " bdf"`` reads 'bdf').  Read from
    PetscOptionsGetAll's text, which marks nothing used (PetscOptionsGetString would: a message
    must not make a typo look read); ``value`` where that is not possible."""
    try:
        text = ctypes.c_char_p()
        if _library().PetscOptionsGetAll(None, ctypes.byref(text)) != 0 or text.value is None:
            return value
        raw = text.value.decode(errors="replace")     # "-name value -flag -name2 value2 " (a few bytes left unfreed)
    except (OSError, AttributeError):
        return value
    names = list(PETSc.Options().getAll())
    starts, cursor = [], 0
    for option in names:
        at = raw.find(f"-{option}", cursor)
        if at < 0:
            return value
        starts.append(at)
        cursor = at + len(option) + 1
    if name not in names:
        return value
    i = names.index(name)
    begin = starts[i] + len(name) + 2
    end = starts[i + 1] - 1 if i + 1 < len(starts) else len(raw) - 1
    return raw[begin:end] if begin <= end else ""


class _petsc_refusal:
    """Turn a PETSc error raised while options are applied into an `OptionsError` naming the
    option (the one whose value the error quotes) and PETSc's reason, on one line."""

    def __init__(self, scene_options):
        self.scene_options = scene_options

    def __enter__(self):
        return self

    def __exit__(self, kind, error, traceback):
        if kind is None or not issubclass(kind, PETSc.Error):
            return False
        lines = [line.split("] ", 1)[-1].strip() for line in str(error).splitlines()]
        lines = [line for line in lines if line and not line.startswith("error code")]
        reason = lines[-1] if lines else f"error code {getattr(error, 'ierr', '?')}"
        db = PETSc.Options().getAll()
        quoted = [name for name, value in db.items() if value and re.search(
            rf"(^|[\s:'\"]){re.escape(value)}($|[\s'\".,])", reason)]
        if len(quoted) == 1:
            name = quoted[0]
            show = _show(name, db[name], self.scene_options)
            message = f"{show}: PETSc refused it: {reason}"
            real = _true_value(name, db[name])
            if real != real.strip():
                raise OptionsError(f"{show}: the value has a space before or after it: write "
                                   f"{real.strip()!r} (PETSc: {reason})", key=name) from None
            for pattern, what, known in _TYPE_OPTIONS:
                if pattern.search(name):
                    # PETSc decides which types exist (petsc4py's lists are a little off: they
                    # miss newtontrdc, smg, ... and list packages this PETSc may lack).
                    if db[name] in known():
                        message = (f"{show}: this PETSc was built without the {what} type "
                                   f"{db[name]!r} (PETSc: {reason})")
                        break
                    close = difflib.get_close_matches(db[name], known(), n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    message = (f"{show}: unknown {what} type{hint} (PETSc: {reason}); {what} "
                               f"types: {', '.join(known())}")
        else:
            message = f"PETSc refused the solver options: {reason}"
            name = None
        raise OptionsError(message, key=name) from None


# ---------------------------------------------------------------------------------------------
# Unused options
# ---------------------------------------------------------------------------------------------

#: Options that PETSc reads outside the solver objects' set-up: at start-up or exit (program-level
#: options), or during and after the solve (viewers, converged reasons, the Jacobian test).  They
#: are never refused as unused.
_READ_ELSEWHERE = re.compile(r"""
    ^(help|h|v|version|info|info_exclude|options_left|options_view|options_monitor
     |options_monitor_cancel|options_file|options_file_yaml|options_string_yaml
     |log_view|log_view_memory|log_view_gpu_time|log_summary|log_all|log_trace|log_exclude
     |log_include_actions|log_mpe|log_perfstubs|log_sync|log_threadsafety
     |malloc_debug|malloc_dump|malloc_test|malloc_view|malloc_view_threshold|malloc_coalesce
     |malloc_requested_size|malloc_hbw|on_error_abort|on_error_attach_debugger|on_error_emacs
     |on_error_mpiabort|start_in_debugger|stop_for_debugger|debugger_ranks|debugger_pause
     |fp_trap|no_signal_handler|error_output_stdout|memory_view|objects_dump|citations
     |get_total_flops|checkstack|history|petsc_ci|skip_petscrc|display|nox|x_virtual
     |use_gpu_aware_mpi|mpi_linear_solver_server|mpi_linear_solver_server_view
     |viewer_[a-z_]+|device_[a-z_]+|tts_allow_unused_options)$
  | (^|_)(view|view_[a-z_]+|converged_reason|test_jacobian|test_jacobian_[a-z_]+)$
""", re.X)


def _options_left():
    """(name, value) of every option in the database that nothing has read yet.

    petsc4py 3.18 does not wrap PetscOptionsLeftGet; it is called through ctypes in the library
    petsc4py is linked with (the same process-wide database).  None if that is not possible.
    """
    try:
        lib = ctypes.CDLL(PETSc.__file__)
        get, restore = lib.PetscOptionsLeftGet, lib.PetscOptionsLeftRestore
    except (OSError, AttributeError):
        return None
    count = ctypes.c_int64() if np.dtype(PETSc.IntType).itemsize == 8 else ctypes.c_int32()
    names = ctypes.POINTER(ctypes.c_char_p)()
    values = ctypes.POINTER(ctypes.c_char_p)()
    args = (None, ctypes.byref(count), ctypes.byref(names), ctypes.byref(values))
    if get(*args) != 0:
        return None
    try:
        return [(names[i].decode(), values[i].decode() if values[i] else "")
                for i in range(count.value)]
    finally:
        restore(*args)


_warned = []


def unused_options(comm, scene_options=None):
    """Options in the database that no solver object read, in database order; an option read
    on any rank counts as read.  Defaults of this module and `_READ_ELSEWHERE` never count."""
    left = _options_left()
    if left is None:
        if not _warned:
            _warned.append(True)
            PETSc.Sys.Print("tts-petsc: warning: cannot query PETSc for unused options; "
                            "mistyped options are not detected", comm=comm)
        return []
    scene_options = scene_options or {}
    unused = [(name, value) for name, value in left
              if not _READ_ELSEWHERE.search(name) and not _code_default(name, value, scene_options)]
    if comm.size > 1:
        everywhere = set.intersection(*comm.tompi4py().allgather({n for n, _ in unused}))
        unused = [(n, v) for n, v in unused if n in everywhere]
    return unused


def _code_default(name, value, scene_options) -> bool:
    """Is this option one of this module's defaults, put in by it (not the scene's nor the
    command line's)?  A default the solver in use does not read (the LU ordering under
    -snes_type nrichardson, which uses no linear solver) is no one's mistake."""
    source = _SOURCES.get(name)
    if source is not None:
        return source == "default"
    return name not in scene_options and any(
        d.get(name) == value for d in (DEFAULTS, PARALLEL_DEFAULTS, SERIAL_DEFAULTS, ADAPTIVE_DEFAULTS))


_noted: set = set()

#: Option families of a type that are not named after it: -pc_type lu reads -pc_factor_*.
_TYPE_FAMILY = {"lu": "factor", "cholesky": "factor", "ilu": "factor", "icc": "factor",
                "cn": "theta"}


def _superseded(name, value, scene_options):
    """Whether ``name`` is a scene option of a type the command line replaced (``ts_bdf_order``
    from a scene with ``ts_type = "bdf"`` run with ``-ts_type beuler``): not an error."""
    if name not in scene_options or scene_options[name] != value:
        return False
    db = PETSc.Options().getAll()
    for option, chosen in scene_options.items():
        if not option.endswith("_type") or db.get(option) == chosen:
            continue
        family = option[:-len("type")] + _TYPE_FAMILY.get(chosen, chosen) + "_"
        if name.startswith(family):
            return True
    return False


def _suggest(name, known, prefixes=None):
    """The real option closest to ``name``, or None: one of the ``known`` names, or an option of
    a sub-solver in use, its prefix on a known name of its kind (``redundant_pc_typo`` ->
    ``redundant_pc_type`` when a redundant PC is in use).  ``prefixes``: sub-solver prefix ->
    the families its options come from (:func:`_solver_prefixes`).  No other prefix is put on a
    name: ``-mat_typ`` is not answered with ``-mat_ts_type``, an option that does not exist."""
    known = sorted(known)
    candidates = difflib.get_close_matches(name, known, n=1)
    for prefix, families in (prefixes or {}).items():
        if prefix and name.startswith(prefix) and len(name) > len(prefix):
            kind = [k for k in known if k.startswith(families)]
            candidates += [prefix + match for match in
                           difflib.get_close_matches(name[len(prefix):], kind, n=1)]
    scored = [(difflib.SequenceMatcher(None, name, c).ratio(), c) for c in candidates if c != name]
    return max(scored)[1] if scored and max(scored)[0] >= 0.6 else None


#: The prefixes PETSc gives the sub-solvers of a preconditioner type (PCSetUp_*).
_SUB_PREFIXES = {"redundant": ("redundant_",), "bjacobi": ("sub_",), "asm": ("sub_",),
                 "gasm": ("sub_",), "mg": ("mg_levels_", "mg_coarse_"),
                 "gamg": ("mg_levels_", "mg_coarse_"), "ksp": ("ksp_",)}
_KSP_FAMILIES = ("ksp_", "pc_")


def _solver_prefixes(ts) -> dict:
    """The option prefixes of the sub-solvers in use below ``ts`` (prefix -> the families of
    option names they read)."""
    out = {}

    def walk(ksp, depth):
        prefix = ksp.getOptionsPrefix() or ""
        pc = ksp.getPC()
        for sub in _SUB_PREFIXES.get(pc.getType(), ()):
            out[prefix + sub] = _KSP_FAMILIES
        if pc.getType() == PETSc.PC.Type.FIELDSPLIT and depth < 3:
            try:
                subs = pc.getFieldSplitSubKSP()
            except PETSc.Error:
                subs = []
            for sub in subs:
                out[sub.getOptionsPrefix() or ""] = _KSP_FAMILIES
                walk(sub, depth + 1)

    snes = ts.getSNES()
    walk(snes.getKSP(), 0)
    if snes.hasNPC():
        out[(snes.getOptionsPrefix() or "") + "npc_"] = ("snes_", *_KSP_FAMILIES)
    out.pop("", None)
    return out


def _unused_error(unused, ts, scene_options):
    snes = ts.getSNES()
    ksp = snes.getKSP()
    objects = (f"TS {ts.getType()}, SNES {snes.getType()}, KSP {ksp.getType()}, "
               f"PC {ksp.getPC().getType()}")
    name, value = unused[0]
    known = _known_option_names(ts) - {n for n, _ in unused}
    close = _suggest(name, known, _solver_prefixes(ts))
    from_scene = name in scene_options and scene_options[name] == value
    hint = f" (did you mean {close if from_scene else '-' + close}?)" if close else ""
    drop = f"remove it (override petsc.{name}=false)" if from_scene else "remove it"
    more = ""
    if len(unused) > 1:
        more = f"; also unused: {' '.join(_show(n, v, scene_options) for n, v in unused[1:6])}"
        more += " ..." if len(unused) > 6 else ""
    return OptionsError(f"{_show(name, value, scene_options)}: no solver object read this "
                        f"option{hint}; solvers in use: {objects}; {drop}, or run with "
                        f"--allow-unused-options{more}", key=name)


_known_cache: dict = {}


def _known_option_names(ts):
    """Names of the options the solver objects of ``ts``'s types read (for "did you mean"):
    the ones already read in the database, and those PETSc lists for a throwaway TS with the
    same types under ``-help`` (captured from the C library's standard output)."""
    opts = PETSc.Options()
    db = opts.getAll()
    left = {n for n, _ in (_options_left() or [])}
    known = {name for name in db if name not in left}
    snes = ts.getSNES()
    ksp = snes.getKSP()
    key = (ts.getType(), snes.getType(), ksp.getType(), ksp.getPC().getType())
    if key not in _known_cache:
        _known_cache[key] = _help_option_names()
    return known | _known_cache[key]


def _help_option_names():
    """Option names PETSc prints under ``-help`` for a throwaway TS (and its SNES, KSP, PC) of the
    types in the database.  PETSc prints to the C library's standard output, or through Python's
    ``sys.stdout`` when petsc4py redirects it (under pytest, Jupyter): both are captured."""
    import contextlib
    import io
    names = set()
    had_help = "help" in PETSc.Options().getAll()
    python_out = io.StringIO()
    try:
        libc = ctypes.CDLL(None)
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, AttributeError, ValueError):
        return names
    try:
        with tempfile.TemporaryFile() as capture:
            os.dup2(capture.fileno(), 1)
            try:
                with contextlib.redirect_stdout(python_out):
                    PETSc.Options().setValue("help", None)
                    probe = PETSc.TS().create(comm=PETSc.COMM_SELF)
                    try:
                        probe.setFromOptions()
                    finally:
                        probe.destroy()
            except PETSc.Error:
                pass
            finally:
                if not had_help:
                    PETSc.Options().delValue("help")
                libc.fflush(None)
                os.dup2(saved, 1)
            capture.seek(0)
            text = capture.read().decode(errors="replace") + python_out.getvalue()
    finally:
        os.close(saved)
    names.update(re.findall(r"^\s*-([A-Za-z0-9_]+)", text, re.M))
    return names
