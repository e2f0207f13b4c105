"""How much memory a run will need, checked against the machine before anything is allocated.

Peak resident memory of one rank, measured with ``tts-petsc bench scaling`` (PETSc 3.18, Case 2
tether, BDF2; README "Benchmarks"): a fixed ~0.2 GiB (Python, numpy, petsc4py, numba) plus, per
element of the whole tether, ~12.6 kB with the compiled kernels (1.33 GiB at 1e5 elements,
0.51 GiB at 3e4) and ~44 kB with the numpy kernels (4.46 GiB at 1e5: the per-element arrays of
the reference kernels). On several ranks each rank holds the whole matrix and its LU factor
(PCREDUNDANT, the parallel default): 1.72 GiB a rank at 1e5 elements, ~16 kB an element. No
PETSc here.
"""
from __future__ import annotations

import os

#: Fixed part of a rank's peak, bytes.
BASE_BYTES = 0.2 * 2 ** 30
#: Peak bytes a rank needs per element of the tether, by kernels and by ranks > 1 (measured; module doc).
BYTES_PER_ELEMENT = {("compiled", 1): 12.6e3, ("numpy", 1): 44e3, ("compiled", 2): 16e3, ("numpy", 2): 48e3}
#: Share of the available memory a run may plan to use (the estimate's margin, and room for the
#: operating system and other processes).
USABLE_FRACTION = 0.9


def needed_bytes(elements: int, kernels: str, ranks: int) -> float:
    """Estimated peak resident memory of one rank, bytes."""
    return BASE_BYTES + BYTES_PER_ELEMENT[(kernels, 1 if ranks == 1 else 2)] * elements


def available_bytes() -> float | None:
    """``MemAvailable`` of ``/proc/meminfo``, bytes (None where there is no such file)."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        return None
    return None


def refusal(elements: int, kernels: str, ranks: int, ranks_on_node: int, available=None) -> str | None:
    """Why a run of ``elements`` cannot fit in this machine's memory (``ranks_on_node`` ranks
    share it), or None when it fits or the available memory is unknown."""
    available = available_bytes() if available is None else available
    if available is None:
        return None
    need = needed_bytes(elements, kernels, ranks) * ranks_on_node
    if need <= USABLE_FRACTION * available:
        return None
    per = BYTES_PER_ELEMENT[(kernels, 1 if ranks == 1 else 2)] / 1e3
    share = f" for {ranks_on_node} ranks on this machine" if ranks_on_node > 1 else ""
    fits = max(0, int((USABLE_FRACTION * available / ranks_on_node - BASE_BYTES) / (per * 1e3)))
    return (f"tether.elements = {elements}: the run needs about {need / 2 ** 30:.1f} GiB{share} "
            f"(~{per:g} kB an element a rank with the {kernels} kernels), and this machine has "
            f"{available / 2 ** 30:.1f} GiB available: at most ~{fits:,} elements fit; use fewer "
            f"elements{', fewer ranks on a node' if ranks_on_node > 1 else ''} or a machine with more memory")


def ranks_on_this_node(comm) -> int:
    """Ranks of the mpi4py communicator ``comm`` that share this machine's memory."""
    if comm.size == 1:
        return 1
    from mpi4py import MPI
    local = comm.Split_type(MPI.COMM_TYPE_SHARED)
    try:
        return local.size
    finally:
        local.Free()


def environment_override() -> float | None:
    """``TTS_MEMORY_AVAILABLE_GIB``: the memory to plan against instead of ``MemAvailable`` (a
    batch job's allocation, or a test), GiB."""
    text = os.environ.get("TTS_MEMORY_AVAILABLE_GIB")
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ValueError(f"TTS_MEMORY_AVAILABLE_GIB={text!r}: must be a positive number of GiB")
    return value * 2 ** 30
