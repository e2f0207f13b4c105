"""A sweep's records and summary files (no PETSc).

Each member that ran leaves ``DIR/members/<name>/member.json``: its row (index, name,
parameters, status, reason, run counters, figures of :mod:`.figures`, samples) and the sweep's
fingerprint.  The summary files are built from the rows, a row per member in index order, and
replaced whole (written to a temporary file, then renamed) after each member, so that a sweep
stopped at any moment leaves both consistent:

``summary.csv``
    ``index, name``, one column per parameter, ``status, reason``, the run counters
    (:data:`RUN_FIELDS`), then the figures: a scalar figure is one column; a per-line or
    per-climber figure is a column with the largest entry (``max_abs_alpha_deg``) followed by one
    column per entry (``max_abs_alpha_deg.line0``, ``max_drive_force_N.climber1``).  Floats are
    written in full precision (``repr``); a cell the member does not have is empty.

``summary.h5``
    The same columns as datasets: ``/index``, ``/name``, ``/status``, ``/reason``,
    ``/parameters/<key>`` (float, NaN where missing, or strings), ``/run/<field>``,
    ``/figures/<column>``; ``/samples/time`` (ns,) and ``/samples/<name>`` (members, ns, ...)
    NaN-padded; attributes ``sweep``, ``fingerprint``, ``sweep_file``, ``members_total``,
    ``columns`` (the CSV's column order, JSON), ``version``.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from .figures import FIGURES

RECORD = "member.json"
MANIFEST = "sweep.json"
SUMMARY_CSV, SUMMARY_H5 = "summary.csv", "summary.h5"
#: Per-member run counters of the summary, after its status and reason.
RUN_FIELDS = ("group", "ranks", "wall_time_s", "end_time_s", "steps", "newton_iterations", "step_retries",
              "remesh_events")
SAMPLES = ("climbers_position_orbital_m", "alpha_deg", "beta_deg")


def member_dir(directory, name) -> Path:
    return Path(directory) / "members" / name


def write_atomically(path: Path, write) -> None:
    """``write(temporary_path)``, then rename it over ``path`` (fsynced first)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp")
    write(temporary)
    with open(temporary, "rb") as stream:
        os.fsync(stream.fileno())
    os.replace(temporary, path)


def write_json(path: Path, data) -> None:
    write_atomically(path, lambda p: p.write_text(json.dumps(data, indent=1, allow_nan=True) + "\n"))


def read_json(path: Path):
    """The JSON content of ``path``, or None if it is missing or not JSON."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def write_record(directory, row: dict) -> None:
    folder = member_dir(directory, row["name"])
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / RECORD, row)


def read_record(directory, name: str, fingerprint: str):
    """The member's row from an earlier run of the same sweep, or None."""
    row = read_json(member_dir(directory, name) / RECORD)
    if not isinstance(row, dict) or row.get("fingerprint") != fingerprint or row.get("name") != name:
        return None
    return row


# ---------------------------------------------------------------------------------------------
# Columns
# ---------------------------------------------------------------------------------------------


def _max(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    return max(values) if values else math.nan


def figure_columns(rows):
    """[(column, function row -> value or None)] of the figures, in :data:`FIGURES` order."""
    out = []
    for name, index in FIGURES.items():
        if index is None:
            out.append((name, lambda row, n=name: row.get("figures", {}).get(n)))
            continue
        length = max((len(row.get("figures", {}).get(name, [])) for row in rows), default=0)
        out.append((name, lambda row, n=name: _max(row["figures"][n]) if row.get("figures", {}).get(n) else None))
        for k in range(length):
            def entry(row, n=name, k=k):
                values = row.get("figures", {}).get(n, [])
                return values[k] if k < len(values) else None
            out.append((f"{name}.{index}{k}", entry))
    return out


def parameter_keys(rows):
    keys = []
    for row in rows:
        for key in row.get("parameters", {}):
            if key not in keys:
                keys.append(key)
    return keys


def table(rows):
    """Column names and, per column, the rows' values (None where missing)."""
    rows = sorted(rows, key=lambda r: r["index"])
    columns = [("index", lambda r: r["index"]), ("name", lambda r: r["name"])]
    columns += [(key, lambda r, k=key: r.get("parameters", {}).get(k)) for key in parameter_keys(rows)]
    columns += [("status", lambda r: r["status"]), ("reason", lambda r: r.get("reason", ""))]
    columns += [(key, lambda r, k=key: r.get(k)) for key in RUN_FIELDS]
    columns += figure_columns(rows)
    return [name for name, _ in columns], {name: [get(r) for r in rows] for name, get in columns}


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def csv_text(rows) -> str:
    names, values = table(rows)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    for i in range(len(rows)):
        writer.writerow([_cell(values[name][i]) for name in names])
    return out.getvalue()


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------


def _dataset(group, name, values):
    """Numbers (NaN where missing) or strings ("" where missing)."""
    import h5py
    present = [v for v in values if v is not None]
    if all(isinstance(v, (int, float)) for v in present):         # also none present: all NaN
        integral = bool(present) and all(isinstance(v, int) for v in present) and len(present) == len(values)
        data = np.array([np.nan if v is None else v for v in values], dtype=np.int64 if integral else float)
        group.create_dataset(name, data=data)
    else:
        group.create_dataset(name, data=np.array(["" if v is None else _cell(v) for v in values], dtype=object),
                             dtype=h5py.string_dtype())


def write_summary(directory, rows, attributes: dict) -> None:
    """``summary.csv`` and ``summary.h5`` of ``rows`` in ``directory`` (each replaced whole)."""
    import h5py
    directory = Path(directory)
    rows = sorted(rows, key=lambda r: r["index"])
    write_atomically(directory / SUMMARY_CSV, lambda p: p.write_text(csv_text(rows)))
    names, values = table(rows)
    keys = parameter_keys(rows)
    figures = {name for name, _ in figure_columns(rows)}

    def write(path):
        with h5py.File(path, "w") as h5:
            for key, value in attributes.items():
                h5.attrs[key] = value
            h5.attrs["columns"] = json.dumps(names)
            for name in names:
                group = h5["/"] if name in ("index", "name", "status", "reason") else \
                    h5.require_group("parameters" if name in keys else "figures" if name in figures else "run")
                _dataset(group, name, values[name])
            with_samples = [r for r in rows if r.get("samples")]
            if with_samples:
                samples = h5.create_group("samples")
                samples.create_dataset("time", data=np.asarray(with_samples[0]["samples"]["time"], float))
                for name in SAMPLES:
                    arrays = [np.asarray(r.get("samples", {}).get(name, []), float) for r in rows]
                    shape = np.max([a.shape for a in arrays if a.size] or [[0]], axis=0)
                    data = np.full((len(rows), *shape), np.nan)
                    for i, a in enumerate(arrays):
                        if a.size:
                            data[(i, *[slice(0, n) for n in a.shape])] = a
                    samples.create_dataset(name, data=data)
    write_atomically(directory / SUMMARY_H5, write)


def summary_fingerprint(directory):
    """The fingerprint of the sweep whose summary or manifest is in ``directory`` (None if
    neither is there; ``"unreadable"`` if one is there but cannot be read)."""
    directory = Path(directory)
    manifest = directory / MANIFEST
    if manifest.exists():
        data = read_json(manifest)
        return data.get("fingerprint", "unreadable") if isinstance(data, dict) else "unreadable"
    summary = directory / SUMMARY_H5
    if summary.exists():
        import h5py
        try:
            with h5py.File(summary, "r") as h5:
                return str(h5.attrs.get("fingerprint", "unreadable"))
        except OSError:
            return "unreadable"
    return None


# ---------------------------------------------------------------------------------------------
# The sweep's directory, and what is in it
# ---------------------------------------------------------------------------------------------


def check_directory(text, sweep, force: bool) -> Path:
    """``DIR`` if this sweep may write there; raises ``SweepError`` (one line) otherwise.

    Creates nothing.  Refused: an empty name; a path that is not a directory; a directory (or
    the nearest existing ancestor of a new one) that is not writable; the sweep's own files
    (``summary.csv``, ``summary.h5``, ``sweep.json``, ``members``) as symbolic links or of the
    wrong type (results are never written through links); and, without ``force``, a directory
    that holds another sweep's summary (another sweep file, or the same one with other members or
    scenes: its fingerprint differs).
    """
    from .spec import SweepError
    if not str(text).strip():
        raise SweepError(f"-o {text!r}: the output directory name is empty")
    directory = Path(text)
    if directory.is_symlink() and not directory.exists():
        raise SweepError(f"-o {directory}: a dangling symbolic link (to {os.readlink(directory)})")
    if not directory.exists():
        ancestor = next(p for p in directory.absolute().parents if p.exists())
        if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
            raise SweepError(f"-o {directory}: cannot create the output directory: {ancestor} is not a "
                             f"writable directory")
        return directory
    if not directory.is_dir():
        raise SweepError(f"-o {directory}: exists and is not a directory; choose a directory")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise SweepError(f"-o {directory}: the directory is not writable")
    for name, kind in ((SUMMARY_CSV, "file"), (SUMMARY_H5, "file"), (MANIFEST, "file"), ("members", "dir")):
        path = directory / name
        if path.is_symlink():
            raise SweepError(f"{path} is a symbolic link (to {os.readlink(path)}); results are not written "
                             f"through links: remove it or choose another -o directory")
        if path.exists() and not (path.is_file() if kind == "file" else path.is_dir()):
            raise SweepError(f"{path} exists and is not a {'regular file' if kind == 'file' else 'directory'}: "
                             f"remove it or choose another -o directory")
    found = summary_fingerprint(directory)
    if found is not None and found != sweep.fingerprint and not force:
        other = read_json(directory / MANIFEST) or {}
        what = f"of sweep {other['sweep']!r}" if isinstance(other, dict) and "sweep" in other else "that cannot be read"
        if found != "unreadable":
            what += " with other members or scenes" if other.get("sweep") == sweep.name else ""
        raise SweepError(f"-o {directory} holds the summary {what}, not of this sweep ({sweep.path}); choose "
                         f"another -o directory, or add --force to run this sweep there (every member runs again)")
    return directory


def listing(sweep, directory=None) -> str:
    """``tts-petsc sweep --list``: every member, its overrides and whether its scene loads (and,
    with ``directory``, its status there)."""
    from ..scene import SceneError
    lines = [f"sweep {sweep.name} ({sweep.path}): {len(sweep.members)} member(s) of {sweep.scene}, "
             f"fingerprint {sweep.fingerprint[:12]}"]
    if sweep.common:
        lines.append("every member: " + " ".join(sweep.common))
    width = max(len(m.name) for m in sweep.members)
    for member in sweep.members:
        try:
            _, overrides = member.load_scene()
            problem = ""
        except SceneError as error:
            overrides, problem = member.overrides, f"  REFUSED: {' '.join(str(error).split())}"
        own = [o for o in overrides if o not in sweep.common and not o.startswith("name=")]
        status = ""
        if directory is not None:
            row = read_record(directory, member.name, sweep.fingerprint)
            status = f"[{row['status'] if row else 'to run'}] "
        lines.append(f"  {member.name:<{width}}  {status}{' '.join(own)}"
                     + (f"  (scene {member.scene_path.name})" if member.scene_path != sweep.scene else "")
                     + problem)
    return "\n".join(lines)
