"""XDMF index of the tether mesh, for ParaView, with heavy data that survives the writer's death.

The tether is a polyline whose node count changes when the mesh is divided or merged (remeshing
between time steps), so a temporal collection with one fixed topology cannot describe it. Every
output time here is its own uniform grid with its own topology, geometry and attributes.

``DIR/tether.h5`` (heavy data) stores the output times RAGGED, one extendible dataset per
quantity; output ``k`` owns rows ``node_offset[k]:node_offset[k+1]`` of the nodal datasets and
rows ``cell_offset[k]:cell_offset[k+1]`` of the segment datasets::

    /time              (nt,)                 float64  output times, s; len = complete outputs
    /node_offset       (nt+1,)               int64    first node row of each output, and the end
    /cell_offset       (nt+1,)               int64    first segment row of each output, and the end
    /geometry          (sum n, 3)            float64  node positions, m
    /topology          (sum n-1, 2)          int64    LOCAL node indices: segment i of an output
                                                      joins its nodes i and i+1
    /point/<name>      (sum n,) or (sum n, 3)
    /cell/<name>       (sum n-1,) or (sum n-1, 3)

with the root attributes given to the writer (provenance) and ``layout``. The set of arrays,
their dtypes and row shapes are fixed by the first output. Datasets may hold rows past the
offsets of output ``len(/time)``: they belong to a write that did not finish and are ignored.

Two indexes (XDMF 3, light data) describe the same outputs, because ParaView's XDMF libraries
accept different ways of naming rows of a dataset:

* ``DIR/tether.xdmf``, for ``Xdmf3ReaderS`` and ``Xdmf3ReaderT``: each array is an ``HDF``
  DataItem whose text adds ``|start:stride:count:dataspace`` to ``tether.h5:/dataset`` (parsed
  by ``XdmfCoreItemFactory::generateHeavyDataControllers``). These readers skip every
  ``ItemType="HyperSlab"`` DataItem ("Skipping unrecognized array type [None]": VTK asks the
  array's type before reading it, and a HyperSlab has none until read), so they read nothing of
  the index below.
* ``DIR/tether_xdmf2.xdmf``, for the legacy ``XDMFReader``: each array is an
  ``ItemType="HyperSlab"`` DataItem (the form in the XDMF specification): a 3 x rank XML item
  (start, stride, count) and the ``HDF`` item of the whole dataset. That reader cannot open the
  ``|`` form.

In both, the dataspace of a dataset is given as the rows that exist once that output is
committed (``offset[k+1]``), so the indexes can be rebuilt from ``tether.h5`` alone
(:func:`recover`) and come out the same. Each is a ``Temporal`` collection of ``Uniform`` grids,
each with ``<Time Value=...>`` (written with ``repr``, so the time reads back bit for bit), a
``Polyline`` topology with ``NodesPerElement="2"``, an ``XYZ`` geometry and one ``Attribute`` per
array (``Center="Node"`` or ``"Cell"``, ``Scalar`` or ``Vector``).

ParaView 5.11's three readers read their index exactly (``tests/test_paraview.py`` checks each
value by value, at every output time). Each element arrives as a two-point VTK_POLY_LINE cell:
all three readers map XDMF ``Polyline`` to VTK_POLY_LINE whatever ``NodesPerElement`` is, and
XDMF has no topology that maps to VTK_LINE.

Crash safety (``tests/test_xdmf_crash.py`` kills a writer with SIGKILL at random times):

* ``tether.h5`` is only ever modified in HDF5's single-writer/multiple-reader (SWMR) mode, whose
  ordered metadata flushes keep the file valid whenever the writer dies (h5py documentation,
  "Single Writer Multiple Reader"), or replaced whole by a finished file (temporary name,
  fsync, :func:`os.replace`). SWMR mode can only resize and write existing datasets, so every
  dataset is created, empty, at the first output, in a new file that replaces the old one.
* Each :meth:`TetherXdmfWriter.write` opens the file directly in SWMR mode, appends the
  rows and the offsets, flushes, then appends ``/time``, flushes again and closes the file: so
  ``len(/time)`` counts complete outputs. Then it appends the new grid to each index in place of
  the closing tags with one ``pwrite`` of ``grid + closing tags``. So an index is always a
  complete document that references only committed rows, and the cost of a write does not grow
  with the number of outputs written.
* Between writes ``tether.h5`` is closed, so ParaView and a plain ``h5py.File(path, "r")`` can read
  a run in progress (HDF5 refuses to open a file that a writer holds open). Conversely, a
  process that has ``tether.h5`` open, even in SWMR mode, holds its lock: the next write waits
  for it to close the file, up to :data:`tts_petsc.io.swmr.LOCK_WAIT` (then the run stops with a
  message saying why): open it to read and close it again.
* A writer killed during a write leaves ``tether.h5`` marked as open for writing: it opens with
  ``h5py.File(path, "r", swmr=True)`` but not with a plain ``h5py.File(path, "r")``, and no
  ParaView reader reads it: ``Xdmf3ReaderS`` and ``Xdmf3ReaderT`` abort pvbatch ("Number of
  dimensions in light data description in Xdmf does not match number of dimensions in hdf5
  file"), ``XDMFReader`` prints HDF5 errors and returns arrays of the right sizes holding
  garbage. :func:`recover` rewrites it into a clean file that all of them read; a restarted run
  does the same through ``TetherXdmfWriter(..., resume_steps=k)``.
* This guards against the process dying, not the machine: a write is not fsynced (only the
  files that replace others are), so after a power cut an index may reference rows that never
  reached the disk.

:func:`export_snapshot` writes a single tether state with :func:`meshio.write` (for a script that
wants one configuration as its own file; the run itself writes the temporal collection above).

The pieces: the index text in :mod:`tts_petsc.io.xdmf_index`, the heavy-data file and its
recovery in :mod:`tts_petsc.io.tether_h5`; this module holds the writer and its array checks.
"""

from __future__ import annotations

import functools
import os
import re
import time as wallclock
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .swmr import open_swmr_writer
from .tether_h5 import new_file, recover, replace_file, rewrite, write_text
from .xdmf_index import HEAD, TAIL, dataset_layout, grid_xml, index_paths

__all__ = ["TetherXdmfWriter", "export_snapshot", "recover"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _as_stored_array(name: str, values, n_rows: int, what: str) -> np.ndarray:
    """Check one attribute array and convert it to the dtype stored in the HDF5 file.

    Floats are stored as float64; int32 and int64 are kept; other integers and booleans become
    int64 (the XDMF readers do not all accept unsigned or 1-byte integers).
    """
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"{what} name {name!r} is not allowed: use letters, digits and '_' "
            "(it becomes an HDF5 dataset name and a ParaView array name)"
        )
    array = np.asarray(values)
    if array.shape not in ((n_rows,), (n_rows, 3)):
        raise ValueError(
            f"{what} {name!r} has shape {array.shape}; expected ({n_rows},) or ({n_rows}, 3)"
        )
    if array.dtype.kind == "f":
        return np.ascontiguousarray(array, dtype=np.float64)
    if array.dtype.kind in "iub":
        if array.dtype in (np.int32, np.int64):
            return np.ascontiguousarray(array)
        if array.dtype.kind == "u" and array.size and array.max() > np.iinfo(np.int64).max:
            raise ValueError(f"{what} {name!r} has values beyond the int64 range")
        return np.ascontiguousarray(array, dtype=np.int64)
    raise TypeError(f"{what} {name!r} has dtype {array.dtype}; expected a float or integer array")


@functools.lru_cache(maxsize=4)
def _segments(n):
    """The polyline's segments i -> i + 1 of n points, (n - 1, 2) int64, read-only (made once per
    node count)."""
    segments = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).astype(np.int64)
    segments.flags.writeable = False
    return segments


def _check_mesh(points, point_data, cell_data):
    """Validated (points, segments, point arrays, cell arrays) of one tether polyline."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
        raise ValueError(f"points must have shape (n, 3) with n >= 2, got {points.shape}")
    if points.dtype.kind not in "fiu":
        raise TypeError(f"points must be a real array, got dtype {points.dtype}")
    points = np.ascontiguousarray(points, dtype=np.float64)
    n = points.shape[0]
    segments = _segments(n)
    point_arrays = {k: _as_stored_array(k, v, n, "point_data") for k, v in point_data.items()}
    cell_arrays = {k: _as_stored_array(k, v, n - 1, "cell_data") for k, v in cell_data.items()}
    return points, segments, point_arrays, cell_arrays


def _conform(arrays: dict, datasets: dict, what: str) -> dict:
    """``arrays`` in the order, dtypes and row shapes of the datasets the first output made."""
    if sorted(arrays) != sorted(datasets):
        raise ValueError(
            f"{what} names {sorted(arrays)} differ from the first output's {sorted(datasets)}: "
            "every output time must carry the same arrays (each is one dataset in the HDF5 file)"
        )
    out = {}
    for name, (dtype, row_shape) in datasets.items():
        array = arrays[name]
        if array.shape[1:] != row_shape:
            raise ValueError(f"{what} {name!r} has rows of shape {array.shape[1:]}; the first "
                             f"output's had {row_shape}")
        if array.dtype != dtype:
            if not np.can_cast(array.dtype, dtype, "safe"):
                raise ValueError(f"{what} {name!r} has dtype {array.dtype}; the first output's "
                                 f"was {dtype}")
            array = array.astype(dtype)
        out[name] = array
    return out


class TetherXdmfWriter:
    """Temporal XDMF output of the tether polyline, one topology per output time.

    Writes ``DIR/<basename>.h5`` (heavy data) and two indexes of it, ``DIR/<basename>.xdmf`` (for
    ParaView's ``Xdmf3ReaderS`` and ``Xdmf3ReaderT``) and ``DIR/<basename>_xdmf2.xdmf`` (for its
    legacy ``XDMFReader``); the layout is in the module docstring. Without ``resume_steps``,
    existing files of these names are replaced.

    The writer is serial: construct and call it on rank 0 only, with arrays gathered there.

    Parameters
    ----------
    directory : str or path-like
        Output directory, created if missing.
    basename : str
        Stem of the file names.
    attributes : mapping of str to str, optional
        Root attributes of the HDF5 file (provenance: effective scene, PETSc options, version,
        git revision). On a resume they are added to the file's, replacing those of equal name.
    resume_steps : int, optional
        Continue the files of an earlier writer (possibly killed: :func:`recover` is applied)
        after their first ``resume_steps`` outputs; later outputs are removed from ``tether.h5``
        and the indexes, and the next :meth:`write` is output ``resume_steps``. ``tether.h5``
        must hold at least that many complete outputs; the indexes are rebuilt from it.
    flush_every, flush_seconds, flush_bytes : int, float, int
        Outputs are committed in batches: :meth:`write` queues one and commits the queue once it
        holds ``flush_every`` outputs or ``flush_bytes`` bytes, or ``flush_seconds`` of wall time
        have passed since the last commit (and always at the first output, and on
        :meth:`flush` and :meth:`close`). The default commits every output at once; a run
        batches like ``result.h5`` (one open, one resize per dataset and two HDF5 flushes per
        output cost ~2.7 ms: more than a Case 2 step). What is queued is lost if the process
        dies; what is committed survives (module doc).

    Examples
    --------
    >>> with TetherXdmfWriter(out_dir) as writer:                      # doctest: +SKIP
    ...     writer.write(t, x_orbital_m, {"velocity": v}, {"tension": T})
    """

    def __init__(self, directory, basename: str = "tether",
                 attributes: Mapping[str, str] | None = None, resume_steps: int | None = None,
                 flush_every: int = 1, flush_seconds: float = 0.0, flush_bytes: int = 1 << 20):
        if not _NAME.match(basename):
            raise ValueError(f"basename {basename!r} is not allowed: use letters, digits and '_'")
        self.directory = Path(directory)
        self.h5_path = self.directory / f"{basename}.h5"
        self._index_paths = index_paths(self.directory, basename)
        self.xdmf_path = self._index_paths["xdmf3"]
        self.xdmf2_path = self._index_paths["xdmf2"]
        self._closed = False
        self.flush_every, self.flush_seconds, self.flush_bytes = int(flush_every), float(flush_seconds), int(flush_bytes)
        self._queue = []                 # outputs accepted by write() and not yet committed
        self._queued_bytes = 0
        self._last_flush = wallclock.perf_counter()
        if resume_steps is None:
            self.directory.mkdir(parents=True, exist_ok=True)
            # Indexes first: an old index must not outlive the old tether.h5.
            for path in self._index_paths.values():
                write_text(path, HEAD.format(name=basename) + TAIL)
            tmp = self.h5_path.with_name(self.h5_path.name + ".tmp")
            new_file(tmp, attributes or {})
            replace_file(tmp, self.h5_path)
        else:
            if not self.h5_path.exists():
                raise FileNotFoundError(f"cannot resume: {self.h5_path} does not exist")
            rewrite(self.directory, basename, resume_steps, attributes)
        with h5py.File(self.h5_path, "r") as h5:
            self._n_steps = h5["time"].shape[0] if "time" in h5 else 0
            self._last_time = float(h5["time"][-1]) if self._n_steps else -np.inf
            self._committed_time = self._last_time
            self._node_rows = int(h5["node_offset"][-1]) if "time" in h5 else 0
            self._cell_rows = int(h5["cell_offset"][-1]) if "time" in h5 else 0
            self._point_sets = dataset_layout(h5, "point") if "time" in h5 else None
            self._cell_sets = dataset_layout(h5, "cell") if "time" in h5 else None
        self._tail_offsets = {form: path.stat().st_size - len(TAIL.encode("utf-8"))
                              for form, path in self._index_paths.items()}

    @property
    def n_steps(self) -> int:
        """Number of output times written so far."""
        return self._n_steps

    def write(self, time: float, points: np.ndarray,
              point_data: Mapping[str, np.ndarray],
              cell_data: Mapping[str, np.ndarray]) -> None:
        """Append one output time.

        Parameters
        ----------
        time : float
            Simulation time, s; strictly greater than the previous call's.
        points : (n, 3) array
            Node positions, m (orbital frame at the centre of mass), n >= 2, in tether order.
        point_data : mapping of name to (n,) or (n, 3) array
            Nodal fields, e.g. ``material_coordinate``, ``velocity``, ``node_kind``; the same
            names, dtypes and shapes per node at every output time.
        cell_data : mapping of name to (n-1,) or (n-1, 3) array
            Element fields on the segments i -> i+1, e.g. ``tension``, ``strain``; the same
            names at every output time.
        """
        if self._closed:
            raise RuntimeError(f"{self.xdmf_path} writer is closed")
        time = float(time)
        if not np.isfinite(time) or time <= self._last_time:
            raise ValueError(
                f"output time {time!r} must be finite and greater than the previous one "
                f"({self._last_time!r})"
            )
        points, segments, point_arrays, cell_arrays = _check_mesh(points, point_data, cell_data)
        if self._point_sets is None:
            self._create_datasets(point_arrays, cell_arrays)
        point_arrays = _conform(point_arrays, self._point_sets, "point_data")
        cell_arrays = _conform(cell_arrays, self._cell_sets, "cell_data")

        self._queue.append((time, points, segments, point_arrays, cell_arrays))
        self._queued_bytes += points.nbytes + segments.nbytes + sum(
            a.nbytes for arrays in (point_arrays, cell_arrays) for a in arrays.values())
        self._last_time = time
        if self._n_steps == 0 or len(self._queue) >= self.flush_every or self._queued_bytes >= self.flush_bytes \
                or wallclock.perf_counter() - self._last_flush >= self.flush_seconds:
            self.flush()

    @property
    def queued(self) -> int:
        """Number of outputs accepted by :meth:`write` and not yet committed."""
        return len(self._queue)

    def flush(self) -> None:
        """Commit the queued outputs: their rows and offsets, an HDF5 flush, then ``/time``, a
        flush, then their grids appended to each index in one ``pwrite`` (module doc). Refuses
        (:class:`~tts_petsc.io.results.OutputError`, nothing written) when the disk cannot
        hold twice the batch and a margin: HDF5 that hits a full disk mid-write may crash."""
        if not self._queue:
            self._last_flush = wallclock.perf_counter()
            return
        from .results import check_free_space
        queue = self._queue
        try:
            check_free_space(self.h5_path, 2 * self._queued_bytes,
                             f"the {self._n_steps} outputs committed before are intact")
            self._commit(queue)
        except BaseException:
            # Nothing of the queue is committed (or it is uncommitted by the next write): drop
            # it, so that the writer goes on as if these writes had not been made.
            self._queue, self._queued_bytes = [], 0
            self._last_time = self._committed_time
            raise
        self._committed_time = queue[-1][0]
        self._queue, self._queued_bytes = [], 0
        self._last_flush = wallclock.perf_counter()

    def _commit(self, queue) -> None:
        k, n0, c0 = self._n_steps, self._node_rows, self._cell_rows
        node_ends = n0 + np.cumsum([len(entry[1]) for entry in queue])
        cell_ends = c0 + np.cumsum([len(entry[2]) for entry in queue])
        with open_swmr_writer(self.h5_path) as h5:
            if h5["time"].shape[0] > k:
                # Committed by a write whose index update failed (never in the index): uncommit
                # it before its rows are overwritten.
                h5["time"].resize(k, axis=0)
                h5.flush()
            _put(h5["geometry"], n0, np.concatenate([entry[1] for entry in queue]))
            _put(h5["topology"], c0, np.concatenate([entry[2] for entry in queue]))
            for name in self._point_sets:
                _put(h5["point"][name], n0, np.concatenate([entry[3][name] for entry in queue]))
            for name in self._cell_sets:
                _put(h5["cell"][name], c0, np.concatenate([entry[4][name] for entry in queue]))
            _put(h5["node_offset"], k + 1, node_ends)
            _put(h5["cell_offset"], k + 1, cell_ends)
            h5.flush()
            _put(h5["time"], k, np.array([entry[0] for entry in queue]))
            h5.flush()

        starts_n, starts_c = np.concatenate([[n0], node_ends[:-1]]), np.concatenate([[c0], cell_ends[:-1]])
        for form, path in self._index_paths.items():
            grids = "".join(
                grid_xml(form, self.h5_path.name, k + j, entry[0], (int(starts_n[j]), int(node_ends[j])),
                          (int(starts_c[j]), int(cell_ends[j])), self._point_sets, self._cell_sets)
                for j, entry in enumerate(queue)).encode("utf-8")
            _append_grid(path, self._tail_offsets[form], grids)
            self._tail_offsets[form] += len(grids)
        self._n_steps, self._node_rows, self._cell_rows = k + len(queue), int(node_ends[-1]), int(cell_ends[-1])

    def _create_datasets(self, point_arrays, cell_arrays) -> None:
        """Every dataset, empty, shaped after the first output's arrays, in a new file that
        replaces the one holding only the attributes (SWMR mode cannot create datasets)."""
        point_sets = {name: (a.dtype, a.shape[1:]) for name, a in point_arrays.items()}
        cell_sets = {name: (a.dtype, a.shape[1:]) for name, a in cell_arrays.items()}
        with h5py.File(self.h5_path, "r") as h5:
            attributes = dict(h5.attrs)
        tmp = self.h5_path.with_name(self.h5_path.name + ".tmp")
        new_file(tmp, attributes, point_sets, cell_sets)
        replace_file(tmp, self.h5_path)
        self._point_sets, self._cell_sets = point_sets, cell_sets

    def close(self, commit: bool = True) -> None:
        """Commit what is queued (unless ``commit`` is false: then it is dropped) and stop
        accepting writes."""
        if not self._closed:
            self._closed = True
            if commit:
                self.flush()
            self._queue, self._queued_bytes = [], 0

    def __enter__(self) -> TetherXdmfWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _append_grid(path: Path, tail_offset: int, grid: bytes) -> None:
    """Overwrite the closing tags at ``tail_offset`` with ``grid`` and the closing tags, in one
    ``pwrite``: the index is a complete document before and after it."""
    chunk = grid + TAIL.encode("utf-8")
    fd = os.open(path, os.O_WRONLY)
    try:
        written = os.pwrite(fd, chunk, tail_offset)
        if written != len(chunk):
            raise OSError(f"short write to {path} ({written} of {len(chunk)} bytes)")
    finally:
        os.close(fd)


def _put(ds: h5py.Dataset, start: int, rows: np.ndarray) -> None:
    """Rows ``start:start+len(rows)`` of ``ds``, which ends there afterwards."""
    ds.resize(start + len(rows), axis=0)
    ds[start:] = rows


def export_snapshot(path, points: np.ndarray,
                    point_data: Mapping[str, np.ndarray],
                    cell_data: Mapping[str, np.ndarray]) -> Path:
    """Write one tether state as a single-time XDMF file with :func:`meshio.write`.

    meshio puts the heavy data next to ``path`` with the suffix ``.h5`` (``snap.xdmf`` ->
    ``snap.h5``), replacing any file of that name: do not export to ``tether.xdmf`` in a run
    directory, whose ``tether.h5`` belongs to :class:`TetherXdmfWriter`.

    Parameters
    ----------
    path : str or path-like
        Target ``.xdmf`` file.
    points, point_data, cell_data
        As in :meth:`TetherXdmfWriter.write`.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    try:
        import meshio
    except ImportError as error:  # meshio is a system package, not a hard dependency
        raise ImportError("export_snapshot needs meshio (Debian: apt-get install python3-meshio; "
                          "else pip install meshio)") from error
    points, segments, point_arrays, cell_arrays = _check_mesh(points, point_data, cell_data)
    path = Path(path)
    if path.suffix not in (".xdmf", ".xmf"):
        raise ValueError(f"snapshot path {path} must end in .xdmf or .xmf")
    mesh = meshio.Mesh(points, [("line", segments)], point_data=point_arrays,
                       cell_data={name: [array] for name, array in cell_arrays.items()})
    meshio.write(path, mesh, file_format="xdmf")
    return path
