"""Sweep files: a base scene and its variations, expanded into numbered, named members.

A sweep file is TOML (README "Sweeps")::

    scene = "../paper/cruise_1.toml"   # the base scene, relative to this file (required)
    name = "cruise_tau"                # default: the file's stem
    group_size = 1                     # MPI ranks per member (--group-size wins); default 1
    member_time_limit = 3600.0         # s of wall time a member may take (default: none)
    time_after_arrival = 1000.0        # each member ends this long (s) after its last arrival
    samples = [100.0, 2000.0]          # output times whose climber positions and libration
                                       # angles summary.h5 keeps (Table 3)

    [set]                              # overrides of every member
    time.output = 10.0

    [grid]                             # every combination; the first key varies slowest
    climbers.0.speed = [1.0, 2.0, 4.0]
    climbers.0.tau = [0.1, 0.3, 0.6, 0.9]

    [[zip]]                            # keys varied together (arrays of one length); several
    climbers.1.delay = [0.0, 100.0]    # [[zip]] tables combine with each other and the grid
    climbers.2.delay = [0.0, 200.0]

    [[variants]]                       # explicit members
    scene = "../paper/discretization_2.toml"   # another base scene for this one (optional)
    tether.elements = 2
    label = { elements = 2 }           # summary parameters that are not scene keys (optional)

Keys are the command line's ``section.key`` override names (climbers by index); TOML's dotted
keys write them unquoted.  Members are the product variants x grid x zip tables, in that order
(without ``[[variants]]``, one empty variant).  A member's overrides are applied in the order
``[set]``, its variant, the grid, the zip tables (a key may be set in one place only), then
``name = "<sweep>/<member>"`` (unless the member sets ``name``), then, with
``time_after_arrival``, ``time.end``.  Each member is what ``tts-petsc run SCENE -o DIR
OVERRIDES...`` would run (:meth:`Member.command`).

Members are numbered from 0 in that order and named from their parameters:
``003_speed=2_tau=0.3`` (each key shortened to its shortest unambiguous dotted suffix).  A
member's parameters are the scalar values it varies (and its ``label`` entries as
``label.<key>``, its ``scene`` as written); they are the summary's parameter columns.

Nothing from the file is evaluated: values are TOML values, written back as TOML in the
overrides.  A file that is not a sweep raises :class:`SweepError` (a ``SceneError``: exit code 2)
with one line naming the key, the value and the fix; a member whose overrides make a bad scene is
not refused here: it fails when it runs, with its reason, and the others go on.
"""
from __future__ import annotations

import datetime
import difflib
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..scene import Scene, SceneError, load_scene
from ..physics.profiles import arrival_time

__all__ = ["SweepError", "Member", "Sweep", "load_sweep", "toml_value"]

#: Keys of a sweep file's top level.
TOP_LEVEL = ("scene", "name", "group_size", "member_time_limit", "time_after_arrival", "samples",
             "set", "grid", "zip", "variants")
#: Keys of a ``[[variants]]`` table that are not overrides.
VARIANT_RESERVED = ("scene", "label")
#: Most members a sweep may have (the product of its tables).
MAX_MEMBERS = 100_000
#: Longest parameter part of a member's name (characters).
MAX_NAME = 100


class SweepError(SceneError):
    """A sweep file that cannot be expanded: one line naming the key, the value and the fix."""


# ---------------------------------------------------------------------------------------------
# Members
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Member:
    """One variant of the base scene: what ``tts-petsc run`` would run, and its folder's name.

    Attributes
    ----------
    index : int
        0-based number in the sweep's order.
    name : str
        ``<index>_<parameters>``: the folder ``DIR/members/<name>/``.
    scene_path : Path
        The base scene file (resolved).
    overrides : tuple of str
        ``section.key=value`` overrides in the order they are applied.
    parameters : dict
        The values this member varies (scalars), by override key (``label.<key>`` for labels).
    time_after_arrival : float or None
        s; ``time.end`` is set to the last climber's arrival plus this when the scene is loaded.
    """

    index: int
    name: str
    scene_path: Path
    overrides: tuple[str, ...]
    parameters: dict = field(default_factory=dict)
    time_after_arrival: float | None = None

    def load_scene(self) -> tuple[Scene, tuple[str, ...]]:
        """The member's scene and the overrides that made it (with ``time.end`` resolved when
        ``time_after_arrival`` is set).  Raises ``SceneError`` for a bad override."""
        scene = load_scene(self.scene_path, self.overrides)
        if self.time_after_arrival is None:
            return scene, self.overrides
        if not scene.climbers:
            raise SceneError(f"time_after_arrival = {self.time_after_arrival:g}: the scene has no climbers, "
                             f"so no arrival to count from; give time.end instead")
        end = max(arrival_time(c) for c in scene.climbers) + self.time_after_arrival
        overrides = self.overrides + (f"time.end={toml_value(float(end))}",)
        return load_scene(self.scene_path, overrides), overrides

    def command(self, directory, overrides=None) -> str:
        """The ``tts-petsc run`` command line that runs this member alone (shell-quoted)."""
        import shlex
        words = ["tts-petsc", "run", str(self.scene_path), "-o", str(directory)]
        return " ".join(shlex.quote(w) for w in words + list(self.overrides if overrides is None else overrides))


def estimated_cost(scene: Scene) -> float:
    """A member's relative cost, to hand out the longest first: (steps + outputs) x (1 + nodes /
    20).  A step's cost is mostly per-step Python work that does not grow with the mesh
    (README "Benchmarks": 2 and 20 elements cost 44 and 72 s), hence the constant."""
    steps = math.ceil(scene.time.end / scene.time.dt)
    outputs = scene.time.end / scene.time.output
    nodes = scene.tether.elements + 1 + (len(scene.climbers) if scene.remesh is not None else 0)
    return (steps + outputs) * (1.0 + nodes / 20.0)


@dataclass(frozen=True)
class Sweep:
    """A sweep file expanded: its members and settings.

    ``fingerprint`` identifies the sweep's results: it hashes every member's base scene content
    and overrides and the ``samples`` times (not ``group_size`` or ``member_time_limit``, which
    change where and how long members run, not what they compute).
    """

    name: str
    path: Path
    scene: Path                             #: the base scene (resolved)
    members: tuple[Member, ...]
    group_size: int | None = None
    member_time_limit: float | None = None
    samples: tuple[float, ...] = ()
    fingerprint: str = ""
    common: tuple[str, ...] = ()            #: the ``[set]`` overrides (and the command line's)

    def member(self, name: str) -> Member:
        return next(m for m in self.members if m.name == name)


# ---------------------------------------------------------------------------------------------
# TOML values written back as override text
# ---------------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_value(value: Any) -> str:
    """``value`` as TOML text that ``tomllib`` reads back to an equal value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        # JSON's escapes are TOML's (ensure_ascii=False: no surrogate pairs); DEL must be escaped too.
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k if _BARE_KEY.fullmatch(k) else toml_value(k)} = {toml_value(v)}"
                               for k, v in value.items()) + "}"
    raise TypeError(f"not a TOML value: {value!r}")


# ---------------------------------------------------------------------------------------------
# Reading a sweep file
# ---------------------------------------------------------------------------------------------


def _show(value: Any) -> str:
    text = toml_value(value) if not isinstance(value, (datetime.date, datetime.time)) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _SweepFile:
    """The sweep file being read, for error messages that name it."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, text: str) -> SweepError:
        return SweepError(f"{self.path}: {text}")

    def bad(self, key: str, value: Any, allowed: str) -> SweepError:
        return self.error(f"{key} = {_show(value)}: {allowed}")


def _check_value(f: _SweepFile, key: str, value: Any) -> None:
    """Scene values are TOML scalars, arrays and inline tables; no dates."""
    if isinstance(value, (datetime.date, datetime.time)):
        raise f.bad(key, value, "dates and times are not scene values; write a number or a string")
    if isinstance(value, list):
        for item in value:
            _check_value(f, key, item)
    elif isinstance(value, dict):
        for k, item in value.items():
            _check_value(f, f"{key}.{k}", item)


def _flatten(f: _SweepFile, table: dict, where: str, prefix: str = "") -> dict[str, Any]:
    """Nested tables (TOML dotted keys) -> ``{"climbers.0.speed": value}``."""
    out = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            if not value:
                raise f.error(f"{where}.{full} is an empty table: give {where}.{full}.KEY = value")
            out.update(_flatten(f, value, where, full))
        else:
            _check_value(f, f"{where}.{full}", value)
            out[full] = value
    return out


def _number(f: _SweepFile, key: str, value: Any, low: float, inclusive: bool, unit: str) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and \
        (value >= low if inclusive else value > low)
    if not ok:
        raise f.bad(key, value, f"must be a number {'>=' if inclusive else '>'} {low:g} ({unit})")
    return float(value)


def _table(f: _SweepFile, data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise f.bad(key, value, f"must be a table ([{key}] with KEY = value lines)")
    return value


def _arrays(f: _SweepFile, table: dict, where: str) -> dict[str, list]:
    """A ``[grid]`` or ``[[zip]]`` table: every key holds a non-empty array of values."""
    out = {}
    for key, values in _flatten(f, table, where).items():
        if not isinstance(values, list):
            raise f.bad(f"{where}.{key}", values, f"must be an array of the values to sweep "
                                                  f"(e.g. {key} = [{_show(values)}, ...])")
        if not values:
            raise f.bad(f"{where}.{key}", values, "is empty: give at least one value")
        out[key] = values
    return out


def _read(path: Path) -> dict:
    f = _SweepFile(path)
    try:
        with open(path, "rb") as stream:
            return tomllib.load(stream)
    except FileNotFoundError:
        raise f.error("no such sweep file") from None
    except IsADirectoryError:
        raise f.error("is a directory, not a sweep file") from None
    except OSError as error:
        raise f.error(f"cannot read the sweep file: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise f.error(f"not valid TOML: {(str(error).splitlines() or ['?'])[0]}") from None
    except UnicodeDecodeError:
        raise f.error("not valid TOML: the file is not UTF-8 text") from None


def _scene_file(f: _SweepFile, key: str, value: Any, folder: Path) -> tuple[Path, str]:
    """A base scene path (relative to the sweep file) and the sha256 of its content."""
    if not isinstance(value, str) or not value.strip():
        raise f.bad(key, value, "must be the path of a scene file (TOML), relative to the sweep file")
    path = (folder / value).resolve()
    try:
        content = path.read_bytes()
    except FileNotFoundError:
        raise f.bad(key, value, f"no such scene file ({path})") from None
    except IsADirectoryError:
        raise f.bad(key, value, f"{path} is a directory; name a scene file") from None
    except OSError as error:
        raise f.bad(key, value, f"cannot read {path}: {error.strerror}") from None
    return path, hashlib.sha256(content).hexdigest()


def _short_keys(keys) -> dict[str, str]:
    """Each dotted key's shortest suffix of whole parts that no other key ends with."""
    keys = list(keys)
    short = {}
    for key in keys:
        parts = key.split(".")
        for n in range(1, len(parts) + 1):
            suffix = ".".join(parts[-n:])
            if not any(other != key and (other == suffix or other.endswith("." + suffix)) for other in keys):
                break
        short[key] = suffix
    return short


def _name_part(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return format(value, ".6g")
    return str(value)


def _safe_file_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "-", text)


@dataclass
class _Variant:
    """One ``[[variants]]`` table: its own base scene (as written, resolved, content hash), its
    labels and its overrides."""
    scene: tuple[str, Path, str] | None = None
    label: dict = field(default_factory=dict)
    keys: dict = field(default_factory=dict)


def _settings(f: _SweepFile, data: dict, path: Path) -> dict:
    """The top-level keys that are not tables, checked."""
    for key, value in data.items():
        if key not in TOP_LEVEL:
            close = difflib.get_close_matches(key, TOP_LEVEL, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise f.bad(key, value, f"unknown key; a sweep file has {', '.join(TOP_LEVEL)}{hint}")
    if "scene" not in data:
        raise f.error('scene: missing; name the base scene file (scene = "path/to/scene.toml", '
                      'relative to the sweep file)')
    base, base_hash = _scene_file(f, "scene", data["scene"], path.resolve().parent)
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name.strip():
        raise f.bad("name", name, "must be a non-empty string (the sweep's name)")
    group_size = data.get("group_size")
    if group_size is not None and (not isinstance(group_size, int) or isinstance(group_size, bool) or group_size < 1):
        raise f.bad("group_size", group_size, "must be an integer >= 1 (MPI ranks per member)")
    limit = data.get("member_time_limit")
    if limit is not None:
        limit = _number(f, "member_time_limit", limit, 0.0, False, "s of wall time per member")
    after = data.get("time_after_arrival")
    if after is not None:
        after = _number(f, "time_after_arrival", after, 0.0, True, "s after the last climber's arrival")
    samples = data.get("samples", [])
    if not isinstance(samples, list):
        raise f.bad("samples", samples, "must be an array of output times (s), e.g. [100.0, 2000.0]")
    samples = tuple(_number(f, "samples", s, 0.0, True, "output times, s") for s in samples)
    return dict(base=base, base_hash=base_hash, name=name, group_size=group_size, limit=limit, after=after,
                samples=samples)


def _zip_groups(f: _SweepFile, data: dict) -> list[dict[str, list]]:
    zips = data.get("zip", [])
    if isinstance(zips, dict):
        zips = [zips]
    if not isinstance(zips, list) or not all(isinstance(z, dict) for z in zips):
        raise f.bad("zip", zips, "must be a table ([zip]) or tables ([[zip]]) of equally long arrays")
    groups = []
    for i, table in enumerate(zips):
        where = "zip" if len(zips) == 1 else f"zip[{i}]"
        arrays = _arrays(f, table, where)
        lengths = {key: len(values) for key, values in arrays.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise f.error(f"{where}: {shown} values; zipped keys vary together and need the same number of values")
        if arrays:
            groups.append(arrays)
    return groups


def _variants(f: _SweepFile, data: dict, folder: Path) -> list[_Variant]:
    tables = data.get("variants", [])
    if not isinstance(tables, list) or not all(isinstance(v, dict) for v in tables):
        raise f.bad("variants", tables, "must be tables ([[variants]] with KEY = value lines)")
    variants = []
    for i, table in enumerate(tables):
        where = f"variants[{i}]"
        table = dict(table)
        variant = _Variant()
        if "scene" in table:
            written = table.pop("scene")
            variant.scene = (written,) + _scene_file(f, f"{where}.scene", written, folder)
        variant.label = table.pop("label", {})
        if not isinstance(variant.label, dict) or \
                not all(isinstance(v, (bool, int, float, str)) for v in variant.label.values()):
            raise f.bad(f"{where}.label", variant.label, "must be a table of numbers or strings, "
                                                         "e.g. label = { climbers = 2 }")
        variant.keys = _flatten(f, table, where)
        variants.append(variant)
    return variants or [_Variant()]


def _check_places(f: _SweepFile, common, overrides, grid, zip_groups, variants, after) -> set[str]:
    """Each key is set in one place only (a variant's keys may repeat across variants); returns
    the keys every member sets."""
    places: dict[str, str] = {}

    def claim(key, place):
        if key in places and places[key] != place:
            raise f.error(f"{key} is set in both {places[key]} and {place}; set it in one place")
        places[key] = place

    for key in common:
        claim(key, "[set]")
    for text in overrides:
        claim(text.partition("=")[0].strip(), "the command line")
    for key in grid:
        claim(key, "[grid]")
    for i, group in enumerate(zip_groups):
        for key in group:
            claim(key, "[zip]" if len(zip_groups) == 1 else f"[[zip]] {i}")
    for i, variant in enumerate(variants):
        for key in variant.keys:
            if key in places:
                raise f.error(f"{key} is set in both {places[key]} and variants[{i}]; set it in one place")
    if after is not None and "time.end" in set(places).union(*(v.keys for v in variants)):
        raise f.error("time.end is set and time_after_arrival too; use one of them")
    return set(places)


def _drafts(variants, grid, zip_groups):
    """(variant, varied overrides, parameters) of every member, in order: variants x grid x zip."""
    grid_keys = list(grid)
    grid_rows = list(itertools.product(*grid.values())) if grid else [()]
    zip_rows = list(itertools.product(*[range(len(next(iter(g.values())))) for g in zip_groups]))
    for variant in variants:
        for grid_row in grid_rows:
            for zip_row in zip_rows:
                varied = dict(variant.keys)
                varied.update(zip(grid_keys, grid_row))
                for group, j in zip(zip_groups, zip_row):
                    varied.update({k: v[j] for k, v in group.items()})
                parameters = {"scene": variant.scene[0]} if variant.scene is not None else {}
                parameters.update({f"label.{k}": v for k, v in variant.label.items()})
                parameters.update({k: v for k, v in varied.items() if isinstance(v, (bool, int, float, str))})
                yield variant, varied, parameters


def load_sweep(path, overrides=()) -> Sweep:
    """Read and expand a sweep file.

    Parameters
    ----------
    path : str or os.PathLike
    overrides : sequence of str
        Command-line overrides ``section.key=value`` for every member (after ``[set]``).

    Raises
    ------
    SweepError
        The file is missing, not TOML, or not a sweep (unknown keys, a grid value that is not an
        array, zipped arrays of different lengths, a key set twice, a missing base scene, ...).
    """
    path = Path(path)
    f = _SweepFile(path)
    data = _read(path)
    settings = _settings(f, data, path)
    for text in overrides:
        key, equals, _ = text.partition("=")
        if not equals or not key.strip():
            raise SweepError(f"{text!r}: an override must be written section.key=value (e.g. time.dt=0.5)")
    common = _flatten(f, _table(f, data, "set"), "set")
    grid = _arrays(f, _table(f, data, "grid"), "grid")
    zip_groups = _zip_groups(f, data)
    variants = _variants(f, data, path.resolve().parent)
    everywhere = _check_places(f, common, overrides, grid, zip_groups, variants, settings["after"])
    count = len(variants) * math.prod(len(v) for v in grid.values()) * \
        math.prod(len(next(iter(g.values()))) for g in zip_groups)
    if count > MAX_MEMBERS:
        raise f.error(f"{count:,} members (the product of [[variants]], [grid] and [[zip]]); at most "
                      f"{MAX_MEMBERS:,}: split the sweep")

    drafts = list(_drafts(variants, grid, zip_groups))
    common_text = tuple(f"{k}={toml_value(v)}" for k, v in common.items()) + tuple(overrides)
    width = max(3, len(str(len(drafts) - 1)))
    short = _short_keys({k for _, _, p in drafts for k in p})
    fingerprint = hashlib.sha256()
    fingerprint.update(json.dumps({"samples": settings["samples"], "time_after_arrival": settings["after"]}).encode())
    members = []
    for index, (variant, varied, parameters) in enumerate(drafts):
        words = [f"{short[key].removeprefix('label.')}="
                 f"{Path(value).stem if key == 'scene' else _name_part(value)}" for key, value in parameters.items()]
        label = _safe_file_name("_".join(words))[:MAX_NAME]
        member_name = f"{index:0{width}d}" + (f"_{label}" if label else "")
        texts = common_text + tuple(f"{k}={toml_value(v)}" for k, v in varied.items())
        if "name" not in everywhere and "name" not in varied:
            texts += (f"name={toml_value(settings['name'] + '/' + member_name)}",)
        scene_path, scene_hash = variant.scene[1:] if variant.scene is not None else \
            (settings["base"], settings["base_hash"])
        members.append(Member(index=index, name=member_name, scene_path=scene_path, overrides=texts,
                              parameters=parameters, time_after_arrival=settings["after"]))
        fingerprint.update(json.dumps([scene_hash, texts]).encode())
    return Sweep(name=settings["name"], path=path, scene=settings["base"], members=tuple(members),
                 group_size=settings["group_size"], member_time_limit=settings["limit"],
                 samples=settings["samples"], fingerprint=fingerprint.hexdigest(), common=common_text)
