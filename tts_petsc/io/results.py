"""``result.h5``: per-output-time diagnostics, per-step solver statistics, remesh events and
provenance, written so that the file survives the run being killed.

Written on rank 0 only.  Outputs are buffered and written in batches (every ``flush_every``
outputs or ``flush_seconds`` of wall time, and at the end), since one HDF5 resize per dataset and
output costs milliseconds.  The schema is in README "Outputs".  Tether arrays whose length changes
with remeshing are stored ragged, with ``/tether/node_offset`` and ``/tether/element_offset``.

Crash safety (README "What survives a fault"):

* The file is created complete at the first output (right after set-up): its provenance,
  ``status = "running"`` and every dataset are written to ``result.h5.tmp``, which is closed,
  fsynced, opened again directly as an SWMR writer and renamed, open, to ``result.h5`` (so there
  is no moment at which a ``result.h5`` exists that cannot be read, nor one at which a reader's
  lock could keep the writer out); from then on it is in HDF5's
  single-writer/multiple-reader (SWMR) mode, whose ordered metadata flushes keep it readable whenever the
  writer dies (h5py documentation, "Single Writer Multiple Reader"), and which lets h5py read
  it while the run goes on.  A file whose writer died opens with ``h5py.File(path, "r",
  swmr=True)`` (a plain open says "file is already open for write"): :func:`open_result`.
* A batch is committed in two flushes: first every other dataset, then ``/time``.  So ``/time``
  holds the complete outputs: after a crash every per-output dataset has at least ``len(/time)``
  rows, and the rows past it are to be ignored (a restart truncates them).
* ``/heartbeat`` = (wall-clock time of the last flush, s since the epoch; simulated time, s) is
  rewritten at least every ``flush_seconds`` while the run lives: ``status == "running"`` with an
  old heartbeat is a dead run.
* Before a batch is written the free space is checked against the batch's size; a full disk
  raises :class:`OutputError` and leaves the committed rows intact.
"""
from __future__ import annotations

import json
import os
import time as wallclock

import h5py
import numpy as np

from .swmr import open_swmr_writer

RAGGED_NODE = ("tether/position_inertial", "tether/position_orbital", "tether/velocity_inertial",
               "tether/material_coordinate")
RAGGED_ELEMENT = ("tether/element_tension", "tether/element_strain")
OFFSETS = ("tether/node_offset", "tether/element_offset")
STEP_FIELDS = ("time", "dt", "newton_iterations", "linear_iterations", "converged_reason", "wall_time")
REMESH_NUMBERS = ("time", "material_coordinate", "energy_before", "energy_after", "nodes_after")
#: Free space kept beyond a batch's size, bytes, for each process that may be writing to the
#: same disk at the same time (:func:`set_concurrent_writers`).
SPACE_MARGIN = 2 << 20
_concurrent_writers = 1


def set_concurrent_writers(count: int) -> None:
    """Declare that ``count`` processes may write outputs to the same disk at once (a sweep's
    groups): each then keeps ``count`` times :data:`SPACE_MARGIN` free beyond its own batch.
    Every writer checks the free space before a batch of at most ~1 MiB (:data:`FLUSH_BYTES`;
    one output at a time when an output is larger), so, all of them checking at once, what they
    write together stays below that margin and no write meets a full disk halfway (where HDF5
    may crash on close) as long as the outputs are under ~1 MiB."""
    global _concurrent_writers
    _concurrent_writers = max(1, int(count))
#: A batch is written once it holds this many bytes (besides ``flush_every`` and
#: ``flush_seconds``): the free-space check then asks for little more than it needs.
FLUSH_BYTES = 1 << 20


def open_result(path):
    """Open a ``result.h5`` for reading, also one whose writer was killed: such a file refuses a
    plain open ("file is already open for write") and opens as an SWMR reader."""
    try:
        return h5py.File(path, "r")
    except OSError as error:
        if "already open for write" not in str(error):
            raise
        return h5py.File(path, "r", swmr=True)


def recover_result(path):
    """Make a ``result.h5`` whose writer was killed a cleanly closed file again, so that it can
    be appended to (a restart): its content is copied from an SWMR reader into a new file, which
    replaces it atomically.  A file that opens normally is left as it is."""
    path = os.fspath(path)
    try:
        h5py.File(path, "r").close()
        return
    except OSError as error:
        if "already open for write" not in str(error):
            raise
    tmp = path + ".recover"
    with h5py.File(path, "r", swmr=True) as src, h5py.File(tmp, "w", libver="latest") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name=name)
    with open(tmp, "rb+") as stream:
        os.fsync(stream.fileno())
    os.replace(tmp, path)


class OutputError(OSError):
    """An output file cannot be written (full disk, I/O error); the message says what is kept."""


def check_free_space(path, nbytes, kept: str) -> None:
    """Raise :class:`OutputError` when the disk of ``path`` has less than ``nbytes`` plus
    :data:`SPACE_MARGIN` free: HDF5 that hits a full disk mid-write leaves dirty metadata that it
    cannot flush (and may crash on close), so a write must not start without room. ``kept``
    says what stays intact."""
    need = nbytes + SPACE_MARGIN * _concurrent_writers
    try:
        stat = os.statvfs(os.path.dirname(os.path.abspath(path)))
    except OSError:
        return
    free = stat.f_bavail * stat.f_frsize
    if free < need:
        raise OutputError(f"{path}: disk full ({free / 2**20:.1f} MiB free, {need / 2**20:.1f} MiB "
                          f"needed); {kept}")


def _attribute(value):
    return value if isinstance(value, (str, int, float)) else json.dumps(value)


class ResultWriter:
    """Appends outputs to ``result.h5`` (module doc).

    Parameters
    ----------
    path : path of ``result.h5``
    provenance : dict of root attributes
    resume : None, or (outputs, steps, remesh_events) to continue an existing file after the
        output, step and remesh-event counts of a checkpoint (rows past them are truncated).
    """

    def __init__(self, path, provenance: dict, flush_every=500, flush_seconds=5.0, resume=None):
        self.path = os.fspath(path)
        self.flush_every, self.flush_seconds = flush_every, flush_seconds
        self._buffer = []
        self._buffer_bytes = 0
        self._steps = {name: [] for name in STEP_FIELDS}
        self._events = []
        self._handles = (None, {})      # (the open file, its datasets by name): h5py's lookup costs ~50-100 us
        self._last_flush = wallclock.perf_counter()
        self._sim_time = 0.0
        self._provenance = dict(provenance)
        if resume is None:
            self.file = None            # created complete at the first flush (:meth:`_create_file`)
            self.outputs = self.node_rows = self.element_rows = self.step_rows = self.event_rows = 0
            self._datasets = False      # the per-output datasets exist (known here: h5py's lookup costs ~50 us)
        else:
            # Opened as an SWMR writer at once (HDF5 can shrink datasets there): an ordinary
            # writer killed before it switched to SWMR would leave a file nothing can open.
            self.file = open_swmr_writer(self.path)
            self._datasets = "time" in self.file
            self._truncate(*resume)
            for key, value in provenance.items():
                self.file.attrs[key] = _attribute(value)
            self.file.attrs["status"] = "running"
            self.file.flush()

    # -- layout --------------------------------------------------------------------------------
    def _create_file(self, output_rows):
        """``result.h5`` complete (provenance, status, heartbeat and, from the first output's
        rows, every dataset, empty) under a temporary name, fsynced, opened as an SWMR
        writer and renamed into place (module doc).  Without them (a run that ends before its
        first output) the file has the attributes only and is opened as a plain writer."""
        tmp = self.path + ".tmp"
        with h5py.File(tmp, "w", libver="latest") as f:
            for key, value in self._provenance.items():
                f.attrs[key] = _attribute(value)
            f.attrs["status"] = "running"
            f.create_dataset("heartbeat", data=np.array([wallclock.time(), 0.0]))
            if output_rows is not None:
                self._create(f, output_rows)
        with open(tmp, "rb+") as stream:
            os.fsync(stream.fileno())
        # Opened as the SWMR writer under its temporary name, where no reader can hold it, and
        # renamed open: no reader's lock stands between the rename and the writer.
        self.file = h5py.File(tmp, "r+", libver="latest") if output_rows is None else open_swmr_writer(tmp)
        os.replace(tmp, self.path)
        try:
            fd = os.open(os.path.dirname(os.path.abspath(self.path)), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError:
            pass

    @staticmethod
    def _create(f, output_rows):
        """Every dataset of ``f``, empty, shaped after the first output's rows (name -> array)."""

        def extendible(name, row_shape, dtype=float):
            row_shape = tuple(row_shape)
            chunk_rows = max(1, 4096 // max(1, int(np.prod(row_shape))))
            # HDF5 chunks must be positive and within fixed dimensions: a zero-size row (no
            # climbers) gets extendible dimensions of chunk 1.
            row_max = tuple(None if d == 0 else d for d in row_shape)
            row_chunk = tuple(1 if d == 0 else d for d in row_shape)
            f.create_dataset(name, shape=(0,) + row_shape, maxshape=(None,) + row_max, dtype=dtype,
                             chunks=(chunk_rows,) + row_chunk)

        extendible("time", ())
        for name, value in output_rows.items():
            value = np.asarray(value, dtype=float)
            extendible(name, value.shape[1:] if name in RAGGED_NODE + RAGGED_ELEMENT else value.shape)
        for name in OFFSETS:
            f.create_dataset(name, data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,))
        for name in STEP_FIELDS:
            extendible(f"solver/{name}", ())
        for name in REMESH_NUMBERS:
            extendible(f"remesh/{name}", ())
        extendible("remesh/kind", (), dtype=h5py.string_dtype())

    def _truncate(self, outputs, steps, events):
        """Cut every dataset back to ``outputs`` outputs, ``steps`` steps, ``events`` events."""
        f = self.file
        node_rows = int(f["tether/node_offset"][outputs])
        element_rows = int(f["tether/element_offset"][outputs])

        def cut(name, n):
            if f[name].shape[0] > n:
                f[name].resize(n, axis=0)

        def visit(name, obj):
            if not isinstance(obj, h5py.Dataset) or name == "heartbeat":
                return
            if name in OFFSETS:
                cut(name, outputs + 1)
            elif name in RAGGED_NODE:
                cut(name, node_rows)
            elif name in RAGGED_ELEMENT:
                cut(name, element_rows)
            elif name.startswith("solver/"):
                cut(name, steps)
            elif name.startswith("remesh/"):
                cut(name, events)
            else:
                cut(name, outputs)
        f.visititems(visit)
        self.outputs, self.node_rows, self.element_rows = outputs, node_rows, element_rows
        self.step_rows, self.event_rows = steps, events

    def _dataset(self, name):
        """The dataset ``name`` of the open file (looked up once per file)."""
        if self._handles[0] is not self.file:
            self._handles = (self.file, {})
        found = self._handles[1]
        if name not in found:
            found[name] = self.file[name]
        return found[name]

    def _append(self, name, values):
        ds = self._dataset(name)
        n = ds.shape[0]
        ds.resize(n + len(values), axis=0)
        ds[n:] = values

    # -- what the run calls -----------------------------------------------------------------------
    def write_output(self, time, output_rows: dict):
        """Queue one output time, its rows ``output_rows`` (name -> array); written at the next
        flush."""
        self._buffer.append((time, output_rows))
        size = 1
        for value in output_rows.values():      # (np.size of a scalar costs ~3 us)
            size += value.size if isinstance(value, (np.ndarray, np.generic)) else \
                1 if isinstance(value, (float, int)) else np.size(value)
        self._buffer_bytes += 8 * size
        self._sim_time = time
        # The first output creates the datasets and turns SWMR on at once.
        if len(self._buffer) >= self.flush_every or self.flush_due() or not self._datasets \
                or self._buffer_bytes > FLUSH_BYTES:
            self.flush()

    def write_steps(self, steps: dict):
        """Queue per-step solver statistics (dict of equal-length lists)."""
        for name in STEP_FIELDS:
            self._steps[name].extend(steps.get(name, []))

    def write_remesh(self, events):
        """Queue the remesh events not yet written (``events``: all events so far)."""
        self._events = list(events[self.event_rows:])

    def flush_due(self):
        return wallclock.perf_counter() - self._last_flush > self.flush_seconds

    def heartbeat(self, sim_time):
        """Flush what is queued (at least the heartbeat) if ``flush_seconds`` have passed."""
        self._sim_time = sim_time
        if self.flush_due():
            self.flush()

    def _batch_bytes(self):
        return self._buffer_bytes + 8 * (len(self._steps["time"]) * len(STEP_FIELDS) + 8 * len(self._events))

    def _check_space(self, extra=0):
        """Refuse (OutputError) to write without room for twice the batch (:func:`check_free_space`)."""
        check_free_space(self.path, 2 * (self._batch_bytes() + extra),
                         f"the {self.outputs} outputs written so far are intact")

    def reserve(self, nbytes):
        """Check that the disk can take ``nbytes`` more (another file's write) besides the queue."""
        self._check_space(nbytes)

    def flush(self):
        """Commit what is queued (module doc: everything else first, ``/time`` last)."""
        self._check_space()
        try:
            self._write_batch()
        except (OSError, RuntimeError) as error:         # h5py reports some I/O failures as RuntimeError
            raise OutputError(f"{self.path}: cannot write ({error}); the {self.outputs} outputs committed "
                              f"before are intact") from None
        self._last_flush = wallclock.perf_counter()

    def _write_batch(self):
        queued_outputs = [output_rows for _, output_rows in self._buffer]
        if self.file is None:
            self._create_file(queued_outputs[0] if queued_outputs else None)
        f = self.file
        if queued_outputs and "time" not in f:          # created before the first output
            self._create(f, queued_outputs[0])
            f.swmr_mode = True
        self._datasets = self._datasets or bool(queued_outputs)
        if queued_outputs:
            for name in queued_outputs[0]:
                if name in RAGGED_NODE or name in RAGGED_ELEMENT:
                    # (one output, the usual case of a large tether: written as it is, not copied)
                    rows = [np.asarray(one[name], float) for one in queued_outputs]
                    self._append(name, rows[0] if len(rows) == 1 else np.concatenate(rows))
                else:
                    self._append(name, np.asarray([one[name] for one in queued_outputs], dtype=float))
            node_off, element_off = [], []
            for one in queued_outputs:
                self.node_rows += len(one["tether/material_coordinate"])
                self.element_rows += len(one["tether/element_tension"])
                node_off.append(self.node_rows)
                element_off.append(self.element_rows)
            self._append("tether/node_offset", np.asarray(node_off, np.int64))
            self._append("tether/element_offset", np.asarray(element_off, np.int64))
        if self._steps["time"] and "solver/time" in f:
            for name in STEP_FIELDS[::-1]:                       # solver/time last
                self._append(f"solver/{name}", np.asarray(self._steps[name], dtype=float))
            self.step_rows += len(self._steps["time"])
            for v in self._steps.values():
                v.clear()
        if self._events and "remesh/kind" in f:
            for key in REMESH_NUMBERS:
                self._append(f"remesh/{key}", np.array([e[key] for e in self._events], dtype=float))
            self._append("remesh/kind", np.array([e["kind"] for e in self._events], dtype=object))
            self.event_rows += len(self._events)
            self._events = []
        f.flush()
        if queued_outputs:
            self._append("time", np.asarray([t for t, _ in self._buffer], dtype=float))
            self.outputs += len(queued_outputs)
            self._buffer.clear()
            self._buffer_bytes = 0
        self._dataset("heartbeat")[:] = [wallclock.time(), self._sim_time]
        f.flush()

    def set(self, **attrs):
        self.flush()
        for key, value in attrs.items():
            self.file.attrs[key] = _attribute(value)
        self.file.flush()

    def close(self):
        if self.file is None or self.file:
            try:
                self.flush()
            finally:
                if self.file is not None:
                    self.file.close()
                self.file = None
