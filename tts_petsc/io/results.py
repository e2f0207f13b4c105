"""``result.h5``: per-output-time diagnostics, per-step solver statistics and provenance.

Written on rank 0 only, appended output by output and flushed after each, so an interrupted run
leaves a readable file (root attribute ``status`` says how the run ended).  The schema is in
README "Outputs".  Tether arrays whose length changes with remeshing are stored ragged, with
``/tether/node_offset`` and ``/tether/element_offset``.
"""
from __future__ import annotations

import json

import h5py
import numpy as np

RAGGED_NODE = ("tether/position_inertial", "tether/position_orbital", "tether/velocity_inertial",
               "tether/material_coordinate")
RAGGED_ELEMENT = ("tether/element_tension", "tether/element_strain")
STEP_FIELDS = ("time", "dt", "newton_iterations", "linear_iterations", "converged_reason", "wall_time")


class ResultWriter:
    def __init__(self, path, provenance: dict):
        self.file = h5py.File(path, "w")
        for key, value in provenance.items():
            self.file.attrs[key] = value if isinstance(value, (str, int, float)) else json.dumps(value)
        self.file.attrs["status"] = "running"
        self.n_out = 0
        self.node_rows = 0
        self.element_rows = 0
        self._offsets = {"tether/node_offset": [0], "tether/element_offset": [0]}

    def _append(self, name, value, dtype=float):
        value = np.asarray(value, dtype=dtype)
        if name not in self.file:
            self.file.create_dataset(name, data=value[None], maxshape=(None,) + value.shape, chunks=True)
        else:
            ds = self.file[name]
            ds.resize(ds.shape[0] + 1, axis=0)
            ds[-1] = value

    def _extend(self, name, rows):
        rows = np.asarray(rows, dtype=float)
        if name not in self.file:
            self.file.create_dataset(name, data=rows, maxshape=(None,) + rows.shape[1:], chunks=True)
        else:
            ds = self.file[name]
            n = ds.shape[0]
            ds.resize(n + len(rows), axis=0)
            ds[n:] = rows

    def write_output(self, time, frame: dict):
        self._append("time", time)
        for name, value in frame.items():
            if name in RAGGED_NODE or name in RAGGED_ELEMENT:
                self._extend(name, value)
            else:
                self._append(name, value)
        self.node_rows += len(frame["tether/material_coordinate"])
        self.element_rows += len(frame["tether/element_tension"])
        self._offsets["tether/node_offset"].append(self.node_rows)
        self._offsets["tether/element_offset"].append(self.element_rows)
        for name, offs in self._offsets.items():
            if name in self.file:
                del self.file[name]
            self.file.create_dataset(name, data=np.asarray(offs, dtype=np.int64))
        self.n_out += 1
        self.file.flush()

    def write_steps(self, steps: dict):
        """Append per-step solver statistics (dict of equal-length lists)."""
        for name in STEP_FIELDS:
            if steps.get(name):
                self._extend(f"solver/{name}", np.asarray(steps[name], dtype=float))

    def set(self, **attrs):
        for key, value in attrs.items():
            self.file.attrs[key] = value if isinstance(value, (str, int, float)) else json.dumps(value)
        self.file.flush()

    def close(self):
        if self.file:
            self.file.close()
            self.file = None
