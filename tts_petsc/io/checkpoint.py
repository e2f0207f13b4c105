"""Checkpoints: the run state (:class:`~tts_petsc.run_state.RunState`) in ``DIR/checkpoint.h5``.

A checkpoint is written to ``checkpoint.h5.tmp``, flushed to disk (fsync) and renamed over the
previous one (``os.replace`` is atomic), so a kill at any moment leaves either the old or the new
checkpoint, complete.  It holds the whole-tether state in node order, independent of the number
of ranks, so a run can continue on another number of ranks.  Root attributes: ``scene`` (the
effective scene, JSON), ``format`` (:data:`FORMAT`), ``version``, ``git_revision``, and the
output cursor (``outputs``, ``steps``, ``remesh_events``) of ``result.h5`` at that moment, to
which a restart truncates ``result.h5`` before it appends.

What a restart does not carry over: the integrator's history.  The TS starts again from the
checkpointed state as after a remesh (consistent multipliers by one linear solve; BDF2 takes one
first-order step), so a restarted run equals the uninterrupted one to the integrator's error for
multistep methods, and to the Newton tolerance for one-step methods (backward Euler, theta).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from ..run_state import RunState
from ..scene import SceneError

FORMAT = 2          #: 2: per-climber drive state (drive_left) instead of a summed power
NAME = "checkpoint.h5"


class CheckpointError(SceneError):
    """A checkpoint is missing, unreadable or of another format; the message says which (the
    command line's bad-input exit, 2)."""


def write_checkpoint(directory, state: RunState, attributes: dict) -> Path:
    """Write ``state`` (its ``state`` array gathered) atomically to ``directory/checkpoint.h5``."""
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
            f.attrs[key] = value if isinstance(value, (str, int, float)) else json.dumps(value)
    with open(tmp, "rb+") as stream:
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return path


def read_checkpoint(directory) -> tuple[RunState, dict]:
    """The run state and the root attributes of ``directory/checkpoint.h5``."""
    path = Path(directory) / NAME
    if not path.is_file():
        raise CheckpointError(f"--restart {directory}: no {NAME} there (a run writes one every "
                              f"checkpoint interval and when it is interrupted)")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            if attrs.get("format") != FORMAT:
                raise CheckpointError(f"{path}: checkpoint format {attrs.get('format')!r}, this version reads "
                                      f"format {FORMAT}")
            arrays = {}
            f.visititems(lambda name, obj: arrays.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    except OSError as error:
        raise CheckpointError(f"{path}: cannot read the checkpoint ({error})") from None
    arrays = {k: (np.array([x.decode() if isinstance(x, bytes) else x for x in v]) if k == "remesh/kind" else v)
              for k, v in arrays.items()}
    return RunState.from_arrays(arrays), attrs
