"""How the kernels are compiled: numba's ``njit`` with an on-disk cache and numpy's
floating-point error model, and where the cache goes when numba finds no writable place.

The first process of a fresh checkout compiles the kernels (~12 s for the assembly passes);
later processes load the cache (``__pycache__``, ~0.3 s).  With ``NUMBA_DISABLE_JIT=1`` the same
functions run as Python (correct, ~100x slower: for debugging).

numba invalidates a cached function when its own file changes, not when a function it calls
from another file does: after editing one kernel module, touch the modules that call it (or
clear ``__pycache__``) before trusting a run.
"""
from __future__ import annotations

import os
import tempfile

import numba
from numba import njit

#: Why the kernels are not cached where numba would put them (None: they are), one line for the
#: run to print once (:func:`tts_petsc.driver.element_kernels`).
CACHE_NOTE = None
_cache = True


def _private_cache_dir():
    """A cache directory of this user's own under the temporary directory, or None.  (A fixed
    name, so that the next run finds the kernels compiled; a directory someone else made there
    is not used: numba's cache files are pickles.)"""
    path = os.path.join(tempfile.gettempdir(), f"tts-petsc-numba-{os.getuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.stat(path, follow_symlinks=False)
        if info.st_uid != os.getuid() or info.st_mode & 0o077 or not os.path.isdir(path):
            return None
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return None
    return path


def _fall_back(error):
    """numba found no writable place for its cache (a read-only installation and a read-only
    HOME): use a private directory under the temporary directory, or no cache."""
    global CACHE_NOTE, _cache
    path = _private_cache_dir()
    if path is not None:
        numba.config.CACHE_DIR = path
        CACHE_NOTE = (f"tts-petsc: note: no writable numba cache next to the package nor in HOME; the compiled "
                      f"kernels are cached in {path} (set NUMBA_CACHE_DIR to choose the place)")
    else:
        _cache = False
        CACHE_NOTE = ("tts-petsc: note: no writable place for numba's cache (package, HOME, temporary "
                      "directory): the compiled kernels are compiled again by every run (~12 s); set "
                      "NUMBA_CACHE_DIR to a writable directory")


def jit(func):
    """Compile a kernel: cached on disk (no recompilation per process; where numba finds no
    writable place, see :func:`_fall_back`), and numpy's floating-point error model (x / 0 gives
    inf/nan instead of a ZeroDivisionError check on every division, which made the residual
    three times slower)."""
    try:
        return njit(cache=_cache, error_model="numpy")(func)
    except RuntimeError as error:
        if "no locator available" not in str(error):
            raise
        _fall_back(error)
        return njit(cache=_cache, error_model="numpy")(func)
