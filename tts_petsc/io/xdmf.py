"""XDMF index of the tether mesh, for ParaView.

The tether is a polyline whose node count changes when the mesh is divided or merged (remeshing
between time steps), so a temporal collection with one fixed topology cannot describe it. Every
output time here is its own uniform grid with its own topology, geometry and attributes:

``DIR/tether.h5`` (heavy data), one group per output time ``k``::

    /step_{k:06d}/geometry        (n, 3)     float64  node positions, m
    /step_{k:06d}/topology        (n-1, 2)   int64    segment i joins nodes i and i+1
    /step_{k:06d}/point/<name>    (n,) or (n, 3)
    /step_{k:06d}/cell/<name>     (n-1,) or (n-1, 3)

each group carrying the attributes ``time`` (s) and ``index`` (k).

``DIR/tether.xdmf`` (XDMF 3, light data): a ``Temporal`` collection of ``Uniform`` grids, each with
``<Time Value=...>`` (written with ``repr``, so the time reads back bit for bit), a ``Polyline``
topology with ``NodesPerElement="2"``, an ``XYZ`` geometry and one ``Attribute`` per array
(``Center="Node"`` or ``"Cell"``, ``Scalar`` or ``Vector``).

ParaView 5.11 reads this with ``Xdmf3ReaderS``, ``Xdmf3ReaderT`` and the legacy ``XDMFReader``
(``tests/test_paraview.py`` checks all three value by value, at every output time). Each element
arrives as a two-point VTK_POLY_LINE cell: all three readers map XDMF ``Polyline`` to
VTK_POLY_LINE whatever ``NodesPerElement`` is, and XDMF has no topology that maps to VTK_LINE.

Crash safety: each :meth:`TetherXdmfWriter.write` first writes the step's heavy data and closes
``tether.h5``, then appends the new grid to ``tether.xdmf`` in place of the closing tags with one
``pwrite`` of ``grid + closing tags``. So between writes the index is a complete document that
references only heavy data already on disk, and the cost of a write does not grow with the number
of steps written. Closing the HDF5 file also releases HDF5's file lock: ParaView cannot open an
HDF5 file that another process holds open for writing ("unable to lock the file"), so a run in
progress can be watched.

:func:`export_snapshot` writes a single tether state with :func:`meshio.write` (for a script that
wants one configuration as its own file; the run itself writes the temporal collection above).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

__all__ = ["TetherXdmfWriter", "export_snapshot"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

_HEAD = (
    '<?xml version="1.0" encoding="utf-8"?>\n'
    '<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">\n'
    "  <Domain>\n"
    '    <Grid Name="{name}" GridType="Collection" CollectionType="Temporal">\n'
)
_TAIL = "    </Grid>\n  </Domain>\n</Xdmf>\n"


def _xdmf_number_type(dtype: np.dtype) -> tuple[str, int]:
    if dtype.kind == "f":
        return "Float", dtype.itemsize
    if dtype.kind == "i":
        return "Int", dtype.itemsize
    raise TypeError(f"no XDMF number type for dtype {dtype}")  # _as_stored_array prevents this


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


def _check_mesh(points, point_data, cell_data):
    """Validated (points, segments, point arrays, cell arrays) of one tether polyline."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
        raise ValueError(f"points must have shape (n, 3) with n >= 2, got {points.shape}")
    if points.dtype.kind not in "fiu":
        raise TypeError(f"points must be a real array, got dtype {points.dtype}")
    points = np.ascontiguousarray(points, dtype=np.float64)
    n = points.shape[0]
    segments = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).astype(np.int64)
    point_arrays = {k: _as_stored_array(k, v, n, "point_data") for k, v in point_data.items()}
    cell_arrays = {k: _as_stored_array(k, v, n - 1, "cell_data") for k, v in cell_data.items()}
    return points, segments, point_arrays, cell_arrays


def _data_item(h5_name: str, path: str, array: np.ndarray, indent: str) -> str:
    number_type, precision = _xdmf_number_type(array.dtype)
    dims = " ".join(str(d) for d in array.shape)
    return (
        f'{indent}<DataItem Dimensions="{dims}" NumberType="{number_type}" '
        f'Precision="{precision}" Format="HDF">{h5_name}:{path}</DataItem>\n'
    )


class TetherXdmfWriter:
    """Temporal XDMF output of the tether polyline, one topology per output time.

    Writes ``DIR/<basename>.xdmf`` (the index) and ``DIR/<basename>.h5`` (heavy data); the layout
    is in the module docstring. Existing files of these names are replaced.

    The writer is serial: construct and call it on rank 0 only, with arrays gathered there.

    Parameters
    ----------
    directory : str or path-like
        Output directory, created if missing.
    basename : str
        Stem of the two file names.
    attributes : mapping of str to str, optional
        Root attributes of the HDF5 file (provenance: effective scene, PETSc options, version,
        git revision).

    Examples
    --------
    >>> with TetherXdmfWriter(out_dir) as writer:                      # doctest: +SKIP
    ...     writer.write(t, x_orbital_m, {"velocity": v}, {"tension": T})
    """

    def __init__(self, directory, basename: str = "tether",
                 attributes: Mapping[str, str] | None = None):
        if not _NAME.match(basename):
            raise ValueError(f"basename {basename!r} is not allowed: use letters, digits and '_'")
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.xdmf_path = self.directory / f"{basename}.xdmf"
        self.h5_path = self.directory / f"{basename}.h5"
        self._n_steps = 0
        self._last_time = -np.inf
        self._closed = False

        with h5py.File(self.h5_path, "w") as h5:
            h5.attrs["layout"] = "tts-petsc tether mesh, one group step_NNNNNN per output time"
            for key, value in (attributes or {}).items():
                h5.attrs[key] = value

        head = _HEAD.format(name=basename)
        tmp = self.xdmf_path.with_name(self.xdmf_path.name + ".tmp")
        tmp.write_text(head + _TAIL, encoding="utf-8")
        os.replace(tmp, self.xdmf_path)
        self._tail_offset = len(head.encode("utf-8"))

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
            Nodal fields, e.g. ``material_coordinate``, ``velocity``, ``node_kind``.
        cell_data : mapping of name to (n-1,) or (n-1, 3) array
            Element fields on the segments i -> i+1, e.g. ``tension``, ``strain``.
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

        group = f"step_{self._n_steps:06d}"
        with h5py.File(self.h5_path, "a") as h5:
            if group in h5:  # left by a write whose index update failed; never in the index
                del h5[group]
            g = h5.create_group(group)
            g.attrs["time"] = time
            g.attrs["index"] = self._n_steps
            g.create_dataset("geometry", data=points)
            g.create_dataset("topology", data=segments)
            for sub, arrays in (("point", point_arrays), ("cell", cell_arrays)):
                for name, array in arrays.items():
                    g.create_dataset(f"{sub}/{name}", data=array)

        grid = self._grid_xml(group, time, points, segments, point_arrays, cell_arrays)
        chunk = (grid + _TAIL).encode("utf-8")
        fd = os.open(self.xdmf_path, os.O_WRONLY)
        try:
            written = os.pwrite(fd, chunk, self._tail_offset)
            if written != len(chunk):
                raise OSError(f"short write to {self.xdmf_path} ({written} of {len(chunk)} bytes)")
        finally:
            os.close(fd)
        self._tail_offset += len(grid.encode("utf-8"))
        self._n_steps += 1
        self._last_time = time

    def _grid_xml(self, group, time, points, segments, point_arrays, cell_arrays) -> str:
        h5_name = self.h5_path.name
        i4, i5 = " " * 8, " " * 10
        lines = [
            f'      <Grid Name="{group}" GridType="Uniform">\n',
            f'{i4}<Time Value="{time!r}"/>\n',
            f'{i4}<Topology TopologyType="Polyline" NodesPerElement="2" '
            f'NumberOfElements="{len(segments)}">\n',
            _data_item(h5_name, f"/{group}/topology", segments, i5),
            f"{i4}</Topology>\n",
            f'{i4}<Geometry GeometryType="XYZ">\n',
            _data_item(h5_name, f"/{group}/geometry", points, i5),
            f"{i4}</Geometry>\n",
        ]
        for sub, center, arrays in (("point", "Node", point_arrays), ("cell", "Cell", cell_arrays)):
            for name, array in arrays.items():
                kind = "Scalar" if array.ndim == 1 else "Vector"
                lines.append(f'{i4}<Attribute Name={quoteattr(name)} AttributeType="{kind}" '
                             f'Center="{center}">\n')
                lines.append(_data_item(h5_name, f"/{group}/{sub}/{name}", array, i5))
                lines.append(f"{i4}</Attribute>\n")
        lines.append("      </Grid>\n")
        return "".join(lines)

    def close(self) -> None:
        """Stop accepting writes (the files are complete after every write already)."""
        self._closed = True

    def __enter__(self) -> TetherXdmfWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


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
