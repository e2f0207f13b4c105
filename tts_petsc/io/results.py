"""``result.h5``: per-output-time diagnostics, per-step solver statistics and provenance.

Written on rank 0 only.  Outputs are buffered and written in batches (every ``flush_every``
outputs or ``flush_seconds`` of wall time, and at the end), since one HDF5 resize per dataset and
output costs milliseconds; an interrupted run leaves a readable file holding all but the last
few seconds (root attribute ``status`` says how the run ended).  The schema is in
README "Outputs".  Tether arrays whose length changes with remeshing are stored ragged, with
``/tether/node_offset`` and ``/tether/element_offset``.
"""
from __future__ import annotations

import json
import time as wallclock

import h5py
import numpy as np

RAGGED_NODE = ("tether/position_inertial", "tether/position_orbital", "tether/velocity_inertial",
               "tether/material_coordinate")
RAGGED_ELEMENT = ("tether/element_tension", "tether/element_strain")
STEP_FIELDS = ("time", "dt", "newton_iterations", "linear_iterations", "converged_reason", "wall_time")


class ResultWriter:
    def __init__(self, path, provenance: dict, flush_every=500, flush_seconds=5.0):
        self.flush_every, self.flush_seconds = flush_every, flush_seconds
        self._buffer = []
        self._steps = {}
        self._last_flush = wallclock.perf_counter()
        self.file = h5py.File(path, "w")
        for key, value in provenance.items():
            self.file.attrs[key] = value if isinstance(value, (str, int, float)) else json.dumps(value)
        self.file.attrs["status"] = "running"
        self.node_rows = 0
        self.element_rows = 0
        self._offsets = {"tether/node_offset": [0], "tether/element_offset": [0]}

    def _append(self, name, values):
        """Append a stack of per-output values (leading axis = outputs)."""
        self._extend(name, np.asarray(values, dtype=float))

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
        """Queue one output time; written at the next flush."""
        self._buffer.append((time, frame))
        if len(self._buffer) >= self.flush_every or \
                wallclock.perf_counter() - self._last_flush > self.flush_seconds:
            self.flush()

    def write_steps(self, steps: dict):
        """Queue per-step solver statistics (dict of equal-length lists)."""
        for name in STEP_FIELDS:
            self._steps.setdefault(name, []).extend(steps.get(name, []))

    def flush(self):
        if self._buffer:
            frames = [f for _, f in self._buffer]
            self._append("time", [t for t, _ in self._buffer])
            for name in frames[0]:
                if name in RAGGED_NODE or name in RAGGED_ELEMENT:
                    self._extend(name, np.concatenate([f[name] for f in frames]))
                else:
                    self._append(name, [f[name] for f in frames])
            for f in frames:
                self.node_rows += len(f["tether/material_coordinate"])
                self.element_rows += len(f["tether/element_tension"])
                self._offsets["tether/node_offset"].append(self.node_rows)
                self._offsets["tether/element_offset"].append(self.element_rows)
            for name, offs in self._offsets.items():
                if name in self.file:
                    del self.file[name]
                self.file.create_dataset(name, data=np.asarray(offs, dtype=np.int64))
            self._buffer.clear()
        for name, values in self._steps.items():
            if values:
                self._extend(f"solver/{name}", np.asarray(values, dtype=float))
                values.clear()
        self.file.flush()
        self._last_flush = wallclock.perf_counter()

    def write_remesh(self, events):
        """``/remesh``: one row per divide or merge (time, kind, material coordinate of the node
        inserted or removed, total energy before and after, node count after)."""
        if not events:
            return
        group = self.file.require_group("remesh")
        for key in ("time", "material_coordinate", "energy_before", "energy_after", "nodes_after"):
            if key in group:
                del group[key]
            group.create_dataset(key, data=np.array([e[key] for e in events], dtype=float))
        if "kind" in group:
            del group["kind"]
        group.create_dataset("kind", data=np.array([e["kind"] for e in events], dtype=h5py.string_dtype()))

    def set(self, **attrs):
        self.flush()
        for key, value in attrs.items():
            self.file.attrs[key] = value if isinstance(value, (str, int, float)) else json.dumps(value)
        self.file.flush()

    def close(self):
        if self.file:
            self.flush()
            self.file.close()
            self.file = None
