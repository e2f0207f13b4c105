"""Checkpoints: the run state (:class:`~tts_petsc.run_state.RunState`) in ``DIR/checkpoint.h5``.

A checkpoint is written to ``checkpoint.h5.tmp``, flushed to disk (fsync) and renamed over the
previous one (``os.replace`` is atomic), so a kill at any moment leaves either the old or the new
checkpoint, complete.  It holds the whole-tether state in node order, independent of the number
of ranks, so a run can continue on another number of ranks.  Root attributes: the provenance of
``result.h5`` (``scene``, the effective scene as JSON; ``petsc_options``; ``run_id``, the run's
identity, also in ``result.h5`` and ``tether.h5``; ``command_options``, the PETSc options of the
command line and of the Python call, which a restart applies again), ``format``
(:data:`FORMAT`), the output cursor (``outputs``, ``steps``, ``remesh_events``) of
``result.h5`` at that moment, to which a restart truncates ``result.h5`` before it appends, the
total energy of the state (``energy``) and the time and total energy of the last output
(``last_output_time``, ``last_output_energy``), and the checks: ``checksums`` (JSON: the SHA-256
of every dataset's bytes, dtype and shape, and of every other attribute's value) and ``digest``
(the SHA-256 of ``checksums``).

:func:`read_checkpoint` verifies all of it before anything is used, and
:func:`check_restart_files` checks that ``result.h5`` and ``tether.h5`` belong to the same run
(``run_id``) and hold what the checkpoint counts; a failure is a :class:`CheckpointError` that
names the file and what is wrong (nothing has been changed then).

What a restart does not carry over: the integrator's history.  The TS starts again from the
checkpointed state as after a remesh (consistent multipliers by one linear solve; BDF2 takes one
first-order step), so a restarted run equals the uninterrupted one to the integrator's error for
multistep methods, and to the Newton tolerance for one-step methods (backward Euler, theta).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

import h5py
import numpy as np

from ..run_state import RunState
from ..scene import SceneError
from .ownership import shown

FORMAT = 3          #: 3: checksums, digest and run id; 2: per-climber drive state (drive_left)
NAME = "checkpoint.h5"
#: Attributes that are not checked by ``checksums`` (they hold the checks themselves).
_CHECKS = ("checksums", "digest")


class CheckpointError(SceneError):
    """A checkpoint is missing, unreadable, damaged, of another format or of another run; the
    message says which (the command line's bad-input exit, 2)."""


def _canonical(value) -> bytes:
    """The bytes a checksum is taken of: dtype, shape and data of an array (strings as UTF-8)."""
    array = np.asarray(value)
    if array.dtype.kind in "OSU":
        items = [x.decode("utf-8", "surrogateescape") if isinstance(x, bytes) else str(x) for x in array.ravel()]
        return b"str" + repr(array.shape).encode() + "\0".join(items).encode("utf-8", "surrogateescape")
    array = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
    return array.dtype.str.encode() + repr(array.shape).encode() + array.tobytes()


def _attribute_bytes(value) -> bytes:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "surrogateescape")
    if isinstance(value, str):
        return b"str:" + value.encode("utf-8", "surrogateescape")
    return _canonical(value)


def _checks(f) -> tuple[dict, str]:
    """(checksums, digest) of an open checkpoint's datasets and attributes."""
    sums = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            sums[name] = hashlib.sha256(_canonical(obj[()])).hexdigest()
    f.visititems(visit)
    for key, value in f.attrs.items():
        if key not in _CHECKS:
            sums["@" + key] = hashlib.sha256(_attribute_bytes(value)).hexdigest()
    return sums, hashlib.sha256(json.dumps(sums, sort_keys=True).encode()).hexdigest()


def write_checkpoint(directory, state: RunState, attributes: dict) -> Path:
    """Write ``state`` (its ``nodal_state`` array gathered) atomically to ``directory/checkpoint.h5``,
    with its checksums and digest (module doc)."""
    path = Path(directory) / NAME
    tmp = path.with_name(NAME + ".tmp")
    with h5py.File(tmp, "w") as f:
        for key, value in state.to_arrays().items():
            f.create_dataset(key, data=value if not isinstance(value, np.ndarray) or value.dtype.kind != "U"
                             else value.astype(h5py.string_dtype()))
        f.attrs["format"] = FORMAT
        f.attrs["outputs"], f.attrs["steps"] = state.outputs, state.steps
        f.attrs["remesh_events"] = len(state.remesh_events)
        for key, value in attributes.items():
            if value is not None:
                f.attrs[key] = value if isinstance(value, (str, int, float)) else json.dumps(value)
    with h5py.File(tmp, "r+") as f:          # the checks of what was stored, as a reader sees it
        sums, digest = _checks(f)
        f.attrs["checksums"] = json.dumps(sums, sort_keys=True)
        f.attrs["digest"] = digest
    with open(tmp, "rb+") as stream:
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return path


def read_checkpoint(directory) -> tuple[RunState, dict]:
    """The run state and the root attributes of ``directory/checkpoint.h5``, verified (module
    doc); raises :class:`CheckpointError` naming what is wrong."""
    path = Path(directory) / NAME
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise CheckpointError(f"--restart {shown(directory)}: {shown(path)} is not a regular file")
    if not path.is_file():
        raise CheckpointError(f"--restart {shown(directory)}: no {NAME} there (a run writes one after its "
                              f"first step, every checkpoint interval, at the end and when it is interrupted)")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            if attrs.get("format") != FORMAT:
                found = attrs.get("format")
                found = "none" if found is None else str(found)
                raise CheckpointError(f"{shown(path)}: checkpoint format {found}, this version "
                                      f"reads format {FORMAT} (continue it with the version that wrote it)")
            sums, digest = _checks(f)
            try:
                stored = json.loads(attrs.get("checksums", ""))
            except ValueError:
                stored = None
            if not isinstance(stored, dict) or attrs.get("digest") != \
                    hashlib.sha256(json.dumps(stored, sort_keys=True).encode()).hexdigest():
                raise CheckpointError(f"{shown(path)}: its checksums are missing or were changed: the checkpoint "
                                      f"cannot be trusted; continue from an intact copy or run again")
            changed = sorted(set(sums) ^ set(stored)) + sorted(k for k in sums if k in stored and sums[k] != stored[k])
            if changed:
                what = ", ".join(("attribute " + k[1:]) if k.startswith("@") else ("dataset " + k) for k in changed[:3])
                raise CheckpointError(f"{shown(path)}: damaged or edited ({what} differs from its checksum): "
                                      f"the checkpoint cannot be trusted; continue from an intact copy or run again")
            arrays = {}
            f.visititems(lambda name, obj: arrays.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    except CheckpointError:
        raise
    except Exception as error:                 # OSError (not HDF5), KeyError, ValueError
        raise CheckpointError(f"{shown(path)}: cannot read the checkpoint ({' '.join(str(error).split())})") from None
    arrays = {k: (np.array([x.decode() if isinstance(x, bytes) else x for x in v]) if k == "remesh/kind" else v)
              for k, v in arrays.items()}
    try:
        state = RunState.from_arrays(arrays)
        n = state.nodes.count
        if state.nodal_state is None or state.nodal_state.shape != (n, 9) or len(state.nodes.kind) != n:
            raise ValueError(f"state of shape {None if state.nodal_state is None else state.nodal_state.shape} "
                             f"for {n} nodes")
        if not np.all(np.isfinite(state.nodal_state)) or not np.isfinite(state.time):
            raise ValueError("the state is not finite")
        for key in ("scene", "run_id"):
            if not isinstance(attrs.get(key), str):
                raise ValueError(f"no {key} attribute")
        json.loads(attrs["scene"])
    except (KeyError, ValueError, TypeError, IndexError) as error:
        raise CheckpointError(f"{shown(path)}: not a checkpoint this version can continue ({error})") from None
    return state, attrs


def _restart_file_error(directory, name, what):
    return CheckpointError(f"--restart {shown(directory)}: {shown(Path(directory) / name)} {what}; the checkpoint "
                           f"cannot continue without it (nothing was changed)")


def check_restart_files(directory, state: RunState, attrs: dict) -> str:
    """Check that ``result.h5`` and ``tether.h5`` in ``directory`` belong to the checkpoint's run
    (the same ``run_id``) and hold every output, step and remesh event it counts, with the last
    output's time and energy it recorded; returns ``result.h5``'s status.  Reads only (SWMR
    readers for files whose writer died); raises :class:`CheckpointError` naming the file."""
    from .results import open_result
    directory = Path(directory)
    run_id, outputs = attrs["run_id"], int(attrs["outputs"])
    for name in ("result.h5", "tether.h5"):
        path = directory / name
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise _restart_file_error(directory, name, "is not a regular file")
        if not path.exists():
            raise _restart_file_error(directory, name, "is missing")
    try:
        with open_result(directory / "result.h5") as f:
            found = f.attrs.get("run_id")
            found = found.decode() if isinstance(found, bytes) else found
            if found != run_id:
                raise _restart_file_error(directory, "result.h5", f"belongs to another run (run id {found}, the "
                                          f"checkpoint's {run_id})")
            status = f.attrs.get("status", "")
            status = status.decode() if isinstance(status, bytes) else str(status)
            n = f["time"].shape[0] if "time" in f else 0
            steps = f["solver/time"].shape[0] if "solver/time" in f else 0
            events = f["remesh/time"].shape[0] if "remesh/time" in f else 0
            if n < outputs or steps < int(attrs["steps"]) or events < int(attrs["remesh_events"]) or \
                    f["tether/node_offset"].shape[0] < outputs + 1:
                raise _restart_file_error(directory, "result.h5", f"holds {n} outputs, {steps} steps and {events} "
                                          f"remesh events, fewer than the checkpoint's {outputs}, {attrs['steps']} "
                                          f"and {attrs['remesh_events']}")
            if outputs:
                t, energy = float(f["time"][outputs - 1]), float(f["energy/total"][outputs - 1])
                if t != attrs.get("last_output_time") or energy != attrs.get("last_output_energy"):
                    raise _restart_file_error(directory, "result.h5", f"has output {outputs} at t = {t:g} s with "
                                              f"energy {energy:.17g} J, the checkpoint recorded t = "
                                              f"{attrs.get('last_output_time')} s, {attrs.get('last_output_energy')} J")
    except CheckpointError:
        raise
    except Exception as error:                            # not HDF5, a dataset missing
        raise _restart_file_error(directory, "result.h5", f"cannot be read ({' '.join(str(error).split())})") from None
    try:
        with h5py.File(directory / "tether.h5", "r", swmr=True) as f:
            found = f.attrs.get("run_id")
            found = found.decode() if isinstance(found, bytes) else found
            if found != run_id:
                raise _restart_file_error(directory, "tether.h5", f"belongs to another run (run id {found}, the "
                                          f"checkpoint's {run_id})")
            n = f["time"].shape[0] if "time" in f else 0
            if n < outputs:
                raise _restart_file_error(directory, "tether.h5", f"holds {n} outputs, fewer than the checkpoint's "
                                          f"{outputs}")
    except CheckpointError:
        raise
    except Exception as error:
        raise _restart_file_error(directory, "tether.h5", f"cannot be read ({' '.join(str(error).split())})") from None
    return status


#: PETSc options a restart may add or change: they watch or report, and change no number.
_OBSERVING = re.compile(r"(.*_monitor(_.*)?|.*_view(_.*)?|log_.*|options_left|options_view|malloc.*|memory_view"
                        r"|info|tts_allow_unused_options|tts_kernels|help|citations)\Z")


def restart_options(original: dict, given: dict, directory) -> dict:
    """The PETSc options a restart runs with: the ``original`` run's (its command line and
    Python options) over the scene's, as they were.  ``given`` (the restart's own) must agree with
    them, except for options that only watch or report (monitors, views, ``-log_view``,
    ``-tts_kernels``); anything else raises :class:`CheckpointError`, naming the option."""
    for key, value in given.items():
        key = key.lstrip("-")
        value = "" if value is True else str(value)
        if _OBSERVING.match(key):
            continue
        if key not in original:
            raise CheckpointError(f"--restart {shown(directory)}: -{key} {value}".rstrip() + ": a restart continues "
                                  f"with the run's own options and this one was not among them; drop it (or start "
                                  f"a new run with it)")
        if str(original[key]) != value:
            raise CheckpointError(f"--restart {shown(directory)}: -{key} {value}".rstrip() + f": the run was made with "
                                  f"-{key} {original[key]}".rstrip() + "; a restart continues with the run's own "
                                  "options: drop it (or start a new run with it)")
    return dict(original)
