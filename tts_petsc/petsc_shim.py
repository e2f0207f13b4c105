"""Every call into libpetsc that petsc4py does not wrap, in one place.

Why ctypes: petsc4py 3.18 (Debian's, the oldest version supported) has no wrapper for
TSAdaptSetAlwaysAccept, TSAdaptGet/SetStepLimits, TSBDFGet/SetOrder, PCRedundantGetKSP,
PetscOptionsLeftGet and PetscOptionsGetAll's raw text.  They are called through ctypes in the library petsc4py is linked
with (``PETSc.__file__``: the same process, the same objects and options database).

Version compatibility (petsc4py 3.18 to current): where petsc4py has the call (checked by name
at each use, e.g. ``TS.getBDFOrder``), its API is used; otherwise ctypes.  The C signatures used
here are unchanged from PETSc 3.18 to 3.22.  A failing call raises RuntimeError naming it; the
options queries return None when the library cannot be reached (the caller degrades).
"""
from __future__ import annotations

import ctypes

import numpy as np
from petsc4py import PETSc

_petsc_library = []


def library():
    """The PETSc library petsc4py is linked with (loaded once)."""
    if not _petsc_library:
        _petsc_library.append(ctypes.CDLL(PETSc.__file__))
    return _petsc_library[0]


def _int_type():
    """ctypes type of PetscInt (32 or 64 bits, as PETSc was built)."""
    return ctypes.c_int64 if np.dtype(PETSc.IntType).itemsize == 8 else ctypes.c_int32


def _checked(code, name):
    if code != 0:
        raise RuntimeError(f"{name} failed: PETSc error code {code}")


def _adapt_handle(ts):
    """The TSAdapt of ``ts`` (created by PETSc if it has none yet)."""
    adapt = ctypes.c_void_p()
    _checked(library().TSGetAdapt(ctypes.c_void_p(ts.handle), ctypes.byref(adapt)), "TSGetAdapt")
    return adapt


# -- time stepping ------------------------------------------------------------------------------

def set_always_accept(ts, flag):
    """TSAdaptSetAlwaysAccept: accept the next steps whatever their error estimate (a speed
    jump's step)."""
    _checked(library().TSAdaptSetAlwaysAccept(_adapt_handle(ts), ctypes.c_int(bool(flag))),
             "TSAdaptSetAlwaysAccept")


def bdf_order(ts) -> int:
    """TSBDFGetOrder: the order of a TSBDF."""
    if hasattr(ts, "getBDFOrder"):
        return int(ts.getBDFOrder())
    order = _int_type()()
    _checked(library().TSBDFGetOrder(ctypes.c_void_p(ts.handle), ctypes.byref(order)), "TSBDFGetOrder")
    return int(order.value)


def set_bdf_order(ts, order):
    """TSBDFSetOrder: set the order of a TSBDF."""
    if hasattr(ts, "setBDFOrder"):
        ts.setBDFOrder(int(order))
        return
    _checked(library().TSBDFSetOrder(ctypes.c_void_p(ts.handle), _int_type()(order)), "TSBDFSetOrder")


def _real_is_double():
    if np.dtype(PETSc.RealType).itemsize != 8:
        raise RuntimeError("petsc_shim: PETSc's real type is not double precision")


def adapt_step_limits(ts) -> tuple[float, float]:
    """TSAdaptGetStepLimits: the adaptor's (shortest, longest) step, s."""
    _real_is_double()
    low, high = ctypes.c_double(), ctypes.c_double()
    _checked(library().TSAdaptGetStepLimits(_adapt_handle(ts), ctypes.byref(low), ctypes.byref(high)),
             "TSAdaptGetStepLimits")
    return float(low.value), float(high.value)


def set_adapt_step_limits(ts, low=None, high=None):
    """TSAdaptSetStepLimits: the adaptor's shortest and longest step, s (None: unchanged)."""
    old_low, old_high = adapt_step_limits(ts)
    low = old_low if low is None else float(low)
    high = old_high if high is None else float(high)
    _checked(library().TSAdaptSetStepLimits(_adapt_handle(ts), ctypes.c_double(low), ctypes.c_double(high)),
             "TSAdaptSetStepLimits")


# -- linear solvers ----------------------------------------------------------------------------

def redundant_pc_type(pc) -> str | None:
    """The type of the preconditioner inside a PCREDUNDANT (PCRedundantGetKSP, KSPGetPC,
    PCGetType), or None if ``pc`` is not set up as one."""
    if pc.getType() != "redundant":
        return None
    lib = library()
    inner, inner_pc, name = ctypes.c_void_p(), ctypes.c_void_p(), ctypes.c_char_p()
    _checked(lib.PCRedundantGetKSP(ctypes.c_void_p(pc.handle), ctypes.byref(inner)), "PCRedundantGetKSP")
    _checked(lib.KSPGetPC(inner, ctypes.byref(inner_pc)), "KSPGetPC")
    _checked(lib.PCGetType(inner_pc, ctypes.byref(name)), "PCGetType")
    return name.value.decode() if name.value else None


# -- the options database -----------------------------------------------------------------------

def options_left():
    """(name, value) of every option in the database that nothing has read yet
    (PetscOptionsLeftGet), or None if the library cannot be reached."""
    try:
        lib = library()
        get, restore = lib.PetscOptionsLeftGet, lib.PetscOptionsLeftRestore
    except (OSError, AttributeError):
        return None
    count = _int_type()()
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


def options_text():
    """The database as PetscOptionsGetAll writes it, ``"-name value -flag -name2 value2 "``,
    values verbatim (petsc4py's ``getAll`` drops a value's leading space), marking nothing
    used; None if the library cannot be reached.  (A few bytes are left unfreed.)"""
    try:
        text = ctypes.c_char_p()
        if library().PetscOptionsGetAll(None, ctypes.byref(text)) != 0 or text.value is None:
            return None
        return text.value.decode(errors="replace")
    except (OSError, AttributeError):
        return None


def flush_c_stdout():
    """fflush(NULL) in the C library: what PETSc printed reaches file descriptor 1 now."""
    ctypes.CDLL(None).fflush(None)
