"""The heavy-data file ``tether.h5`` of :class:`tts_petsc.io.xdmf.TetherXdmfWriter`: creating it
with every dataset of the ragged layout (module doc of :mod:`tts_petsc.io.xdmf`), replacing files
atomically (temporary name, fsync, :func:`os.replace`), and rewriting it as a clean closed file
with its indexes (:func:`recover`, a resumed writer)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .xdmf_index import dataset_layout, index_paths, index_texts

_LAYOUT = ("tts-petsc tether mesh, ragged: output k owns rows node_offset[k]:node_offset[k+1] of "
           "/geometry and /point/*, cell_offset[k]:cell_offset[k+1] of /topology and /cell/*; "
           "len(/time) outputs are complete")
#: Bytes per HDF5 chunk: a 10,000-node output spans a few chunks, a 20-node one shares one.
_CHUNK_BYTES = 1 << 16
#: Rows copied at a time by :func:`recover`.
_COPY_BYTES = 64 << 20


def _fsync_path(path) -> None:
    """fsync the file or directory ``path``."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_file(tmp: Path, target: Path) -> None:
    """Move the finished file ``tmp`` onto ``target`` so that either the old or the new one is
    there whenever the process dies (and, with the fsyncs, whenever the machine does)."""
    _fsync_path(tmp)
    os.replace(tmp, target)
    _fsync_path(target.parent)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (`replace_file`)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    replace_file(tmp, path)


def _extendible(h5, name, dtype, row_shape, data=None):
    """A chunked dataset of ``row_shape`` rows that can grow along its first axis (``data``:
    its first rows)."""
    row_shape = tuple(row_shape)
    row_bytes = np.dtype(dtype).itemsize * int(np.prod(row_shape, dtype=np.int64))
    chunk_rows = max(64, _CHUNK_BYTES // row_bytes)
    rows = 0 if data is None else len(data)
    ds = h5.create_dataset(name, shape=(rows,) + row_shape, maxshape=(None,) + row_shape,
                           dtype=dtype, chunks=(chunk_rows,) + row_shape)
    if data is not None:
        ds[:] = data
    return ds


def new_file(path: Path, attributes: Mapping, point_sets=None, cell_sets=None) -> None:
    """A closed ``tether.h5`` at ``path`` with root ``attributes`` and, when ``point_sets`` is
    given, every dataset of the layout, empty (``/node_offset = /cell_offset = [0]``)."""
    with h5py.File(path, "w", libver="latest") as h5:
        for key, value in attributes.items():
            h5.attrs[key] = value
        h5.attrs["layout"] = _LAYOUT
        if point_sets is None:
            return
        _extendible(h5, "time", np.float64, ())
        _extendible(h5, "node_offset", np.int64, (), data=np.zeros(1, np.int64))
        _extendible(h5, "cell_offset", np.int64, (), data=np.zeros(1, np.int64))
        _extendible(h5, "geometry", np.float64, (3,))
        _extendible(h5, "topology", np.int64, (2,))
        for sub, sets in (("point", point_sets), ("cell", cell_sets)):
            group = h5.create_group(sub, track_order=True)
            for name, (dtype, row_shape) in sets.items():
                _extendible(group, name, dtype, row_shape)


def _open_committed(h5_path: Path):
    """``tether.h5`` opened read-only, whether its writer closed it or died (SWMR read)."""
    try:
        return h5py.File(h5_path, "r", swmr=True)
    except FileNotFoundError:
        raise
    except OSError as error:
        raise OSError(f"{h5_path} cannot be opened even in SWMR mode ({error}); it was not "
                      "written by a TetherXdmfWriter, or is damaged") from error


def rewrite(directory, basename: str, keep: int | None, attributes: Mapping | None) -> int:
    """Rewrite ``basename.h5`` as a clean closed file holding its first ``keep`` complete outputs
    (all of them when None), and both indexes to reference exactly those; return the count."""
    directory = Path(directory)
    h5_path = directory / f"{basename}.h5"
    tmp = h5_path.with_name(h5_path.name + ".tmp")
    with _open_committed(h5_path) as src:
        if any(name.startswith("step_") for name in src):
            raise ValueError(f"{h5_path} has the old layout (one group step_NNNNNN per output); "
                             "it is readable as it is and cannot be resumed")
        complete = src["time"].shape[0] if "time" in src else 0
        keep = complete if keep is None else int(keep)
        if not 0 <= keep <= complete:
            raise ValueError(f"cannot keep {keep} outputs of {h5_path}: it holds {complete} "
                             "complete outputs")
        merged = dict(src.attrs)
        merged.update(attributes or {})
        merged.pop("layout", None)
        indexes = index_texts(src, basename, h5_path.name, keep)
        has_datasets = "time" in src
        point_sets, cell_sets = dataset_layout(src, "point"), dataset_layout(src, "cell")
        new_file(tmp, merged, point_sets if has_datasets else None, cell_sets)
        if has_datasets:
            nodes, cells = int(src["node_offset"][keep]), int(src["cell_offset"][keep])
            rows = {"time": keep, "node_offset": keep + 1, "cell_offset": keep + 1,
                    "geometry": nodes, "topology": cells}
            rows.update({f"point/{name}": nodes for name in point_sets})
            rows.update({f"cell/{name}": cells for name in cell_sets})
            with h5py.File(tmp, "r+", libver="latest") as dst:
                for name, n in rows.items():
                    _copy_rows(src[name], dst[name], n)
    # Indexes first: until the new tether.h5 is in place, they reference rows the old one has.
    for form, path in index_paths(directory, basename).items():
        write_text(path, indexes[form])
    replace_file(tmp, h5_path)
    return keep


def _copy_rows(src: h5py.Dataset, dst: h5py.Dataset, n: int) -> None:
    """The first ``n`` rows of ``src`` into ``dst`` (resized to ``n``), `_COPY_BYTES` at a time."""
    dst.resize(n, axis=0)
    row_bytes = src.dtype.itemsize * int(np.prod(src.shape[1:], dtype=np.int64))
    block = max(1, _COPY_BYTES // row_bytes)
    for start in range(0, n, block):
        stop = min(n, start + block)
        dst[start:stop] = src[start:stop]


def recover(directory, basename: str = "tether") -> int:
    """Make the files that a killed :class:`TetherXdmfWriter` left readable by every reader,
    keeping their complete outputs.

    A writer killed in the middle of :meth:`TetherXdmfWriter.write` leaves ``tether.h5`` valid
    but marked as open for writing (SWMR): ``h5py.File(path, "r", swmr=True)`` reads it, a plain
    ``h5py.File(path, "r")`` does not, and all three of ParaView's readers need this function
    first: ``Xdmf3ReaderS`` and ``Xdmf3ReaderT`` abort, ``XDMFReader`` returns garbage (module
    doc). This rewrites ``tether.h5`` into a clean closed file (temporary name, fsync,
    :func:`os.replace`) with the outputs counted by ``/time`` and the same root attributes, and
    rewrites ``tether.xdmf`` and ``tether_xdmf2.xdmf`` to reference exactly those (an output
    whose heavy data was committed just before the kill, and so is missing from an index, is
    added back). On files that need nothing it rewrites the same content. A restarted run gets
    the same through ``TetherXdmfWriter(..., resume_steps=k)``; call it by hand after a crash to
    look at the run in ParaView.

    Parameters
    ----------
    directory : str or path-like
        The run directory holding ``<basename>.h5`` and the two indexes.
    basename : str
        Stem of the file names.

    Returns
    -------
    int
        The number of output times kept.
    """
    return rewrite(directory, basename, None, None)


