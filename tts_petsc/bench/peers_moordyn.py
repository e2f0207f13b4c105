"""The MoorDyn side of ``tts-petsc bench peers``: the swinging tether as a MoorDyn 2 input file
written at run time, run through MoorDyn's Python wrapper (``pip install moordyn``, the ``peers``
extra), its end-mass track at the benchmark's output times.

The scene in MoorDyn's terms: one line of N segments from a ``Fixed`` point at the origin to a
``Free`` point of 10 kg at (-L, 0, 0); a "dry" line: water density ``rho`` = 0 (no buoyancy, no
added mass), drag and added-mass coefficients 0, no internal damping (BA = 0), the seabed far below
(``WtrDpth`` = 10 km); gravity 9.81 m/s^2; the integrator ``tScheme`` (RK4) at a fixed step
``dtM``.  MoorDyn lays out a line's nodes on a catenary at ``Init``; the benchmark's tether is
released straight, so the internal nodes' positions are set on the straight line in MoorDyn's
serialized state (the exact catenary values replaced) and read back to check.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time as wallclock
from pathlib import Path

import numpy as np

from . import peers_reference as ref


def available() -> str | None:
    """MoorDyn's version if its Python wrapper imports, else None."""
    try:
        import moordyn  # noqa: F401
    except ImportError:
        return None
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("moordyn")
    except PackageNotFoundError:
        return "2"


def input_file(segments: int, dt: float, scheme: str = "RK4") -> str:
    """The MoorDyn input file of the swinging tether, N = ``segments``, step ``dt`` s."""
    return "\n".join([
        "swinging tether of tts-petsc bench peers (written at run time)",
        "---------------------- LINE TYPES -----------------------------------",
        "TypeName Diam Mass/m EA BA/-zeta EI Cd Ca CdAx CaAx",
        "(name) (m) (kg/m) (N) (N-s/-) (N-m^2) (-) (-) (-) (-)",
        f"tether 0.001 {ref.LINEAR_DENSITY!r} {ref.AXIAL_STIFFNESS!r} 0 0 0 0 0 0",
        "---------------------- POINTS ---------------------------------------",
        "ID Attachment X Y Z Mass Volume CdA Ca",
        "(#) (word) (m) (m) (m) (kg) (m^3) (m^2) (-)",
        "1 Fixed 0 0 0 0 0 0 0",
        f"2 Free {-ref.LENGTH!r} 0 0 {ref.END_MASS!r} 0 0 0",
        "---------------------- LINES ----------------------------------------",
        "ID LineType AttachA AttachB UnstrLen NumSegs LineOutputs",
        "(#) (name) (ID) (ID) (m) (-) (-)",
        f"1 tether 1 2 {ref.LENGTH!r} {segments} -",
        "---------------------- OPTIONS --------------------------------------",
        "0 writeLog",
        f"{dt!r} dtM",
        f"{scheme} tScheme",
        f"{ref.G!r} g",
        "0 rho",
        "10000 WtrDpth",
        "1 disableOutput",
        "1 disableOutTime",
        "---------------------- OUTPUTS --------------------------------------",
        "------------------------- need this line ----------------------------", ""])


def _straighten(moordyn, system, line, segments: int) -> None:
    """Put the internal nodes of ``line`` on the straight segment from the origin to (-L, 0, 0)."""
    state = np.frombuffer(bytes(moordyn.Serialize(system)), dtype=np.float64).copy()
    windows = np.lib.stride_tricks.sliding_window_view(state, 3)
    for i in range(1, segments):
        at = np.flatnonzero((windows == np.asarray(moordyn.GetLineNodePos(line, i))).all(axis=1))
        state[at[:, None] + np.arange(3)] = (-ref.LENGTH * i / segments, 0.0, 0.0)
    moordyn.Deserialize(system, state.tobytes())
    nodes = np.array([moordyn.GetLineNodePos(line, i) for i in range(segments + 1)])
    if not np.allclose(nodes[:, 0], -ref.LENGTH * np.arange(segments + 1) / segments) or np.abs(nodes[:, 1:]).max():
        raise RuntimeError("MoorDyn: could not lay the line out straight")


def run(segments: int, dt: float, times, scheme: str = "RK4") -> dict:
    """Run MoorDyn on the swinging tether to ``times[-1]``, the end mass read at ``times`` (s, a
    regular grid from its step): {"track" (nt, 3) m, "wall" s (from reading the input file to the
    last step), "stepping" s (the steps alone), "steps" (of ``dt``)}."""
    import moordyn
    times = np.asarray(times, float)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "swing.txt"
        path.write_text(input_file(segments, dt, scheme))
        started = wallclock.perf_counter()
        sys.stdout.flush()
        quiet = os.dup(1), os.open(os.devnull, os.O_WRONLY)
        os.dup2(quiet[1], 1)                       # MoorDyn prints its set-up on the C stdout
        try:
            system = moordyn.Create(str(path))
            moordyn.Init_NoIC(system, [], [])
        finally:
            os.dup2(quiet[0], 1)
            os.close(quiet[0])
            os.close(quiet[1])
        try:
            line, end = moordyn.GetLine(system, 1), moordyn.GetPoint(system, 2)
            _straighten(moordyn, system, line, segments)
            track, now, steps = np.empty((len(times), 3)), 0.0, 0
            stepping = wallclock.perf_counter()
            for i, t in enumerate(times):
                if t > now:
                    moordyn.Step(system, [], [], now, t - now)
                    steps += int(np.ceil((t - now) / dt - 1e-9))
                    now = t
                track[i] = moordyn.GetPointPos(end)
            done = wallclock.perf_counter()
        finally:
            moordyn.Close(system)
    return {"track": track, "wall": done - started, "stepping": done - stepping,
            "steps": steps}
