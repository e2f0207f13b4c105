"""Command-line overrides and the entry points: `parse_override`, `load_scene`,
`scene_from_dict`."""

from __future__ import annotations

import copy
import difflib
import tomllib
from typing import Any, Sequence

from .build import build_scene
from .schema import Scene, SceneError
from .specs import TOP_LEVEL, bad_value


def parse_override(text: str) -> tuple[list[str], object]:
    """Split a command-line override ``section.key=value`` into key path and value.

    The value is read as a TOML value (``2`` -> int, ``0.5`` -> float, ``true`` -> bool,
    ``"x"`` -> str) and, if it is not one, taken as plain text (``bdf`` -> ``"bdf"``).

    Examples
    --------
    >>> parse_override("time.dt=0.5")
    (['time', 'dt'], 0.5)
    >>> parse_override("climbers.0.speed=2")
    (['climbers', '0', 'speed'], 2)
    """
    key, equals, raw = text.partition("=")
    path = [part.strip() for part in key.split(".")]
    if not equals or not all(path):
        raise SceneError(f"{text!r}: an override must be written section.key=value "
                         f"(e.g. time.dt=0.5 or climbers.0.speed=2)")
    try:
        parsed = tomllib.loads("v = " + raw)
        value = parsed["v"] if list(parsed) == ["v"] else raw
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def apply_override(data: dict, path: list[str], value: Any, text: str) -> str:
    """Write one override into the raw scene dict; return the key as messages name it."""
    head = path[0]
    if head not in TOP_LEVEL:
        close = difflib.get_close_matches(head, TOP_LEVEL, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise bad_value(".".join(path), value, f"unknown section {head!r}; a scene file allows: "
                                               f"{', '.join(TOP_LEVEL)}{hint}")
    if len(path) == 1:
        data[head] = value
        return head
    if head == "name":
        raise bad_value(".".join(path), value, "name is a top-level key: write name=...")
    if head == "climbers":
        climbers = data.get("climbers", [])
        if len(path) != 3 or not path[1].isdigit():
            raise SceneError(f"{text!r}: address a climber by its 0-based index, "
                             f"e.g. climbers.0.speed=2", key="climbers")
        index = int(path[1])
        if not isinstance(climbers, list) or index >= len(climbers):
            count = len(climbers) if isinstance(climbers, list) else 0
            raise SceneError(f"{text!r}: the scene has {count} climber(s); valid indices "
                             f"are 0..{count - 1}" if count else
                             f"{text!r}: the scene has no climbers", key="climbers")
        if not isinstance(climbers[index], dict):
            raise bad_value(f"climbers[{index}]", climbers[index], "must be a [[climbers]] table")
        climbers[index][path[2]] = value
        return f"climbers[{index}].{path[2]}"
    if len(path) != 2:
        raise SceneError(f"{text!r}: an override must be section.key=value "
                         f"(e.g. tether.elements=8)", key=head)
    table = data.setdefault(head, {})
    if not isinstance(table, dict):
        raise bad_value(head, table, f"must be a table ([{head}])")
    table[path[1]] = value
    return ".".join(path)


# ---------------------------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------------------------


def scene_from_dict(data: dict, source: str = "") -> Scene:
    """Validate a nested dict shaped like a scene file and build the `Scene`.

    Parameters
    ----------
    data : dict
        Sections as in a TOML scene file (e.g. the output of `Scene.to_dict`).
    source : str
        Where the data came from; named in error messages and stored in `Scene.source`.

    Raises
    ------
    SceneError
        On any unknown key, wrong type or impossible value.
    """
    try:
        return build_scene(data, source)
    except SceneError as error:
        if not source:
            raise
        raise SceneError(f"{error} (in {source})", key=error.key) from None


def load_scene(path, overrides: Sequence[str] = ()) -> Scene:
    """Read, override and validate a TOML scene file.

    Parameters
    ----------
    path : str or os.PathLike
        Scene file.
    overrides : sequence of str
        Command-line overrides ``section.key=value``, applied in order after the file is read
        (``time.dt=0.5``, ``climbers.0.speed=2``, ``petsc.ts_type=bdf``).

    Raises
    ------
    SceneError
        If the file is missing or not TOML, an override is malformed, or the resulting scene
        is invalid. The message is one line.
    """
    source = str(path)
    try:
        with open(path, "rb") as stream:
            raw = stream.read()
        # A UTF-8 byte-order mark (some Windows editors write one) is not TOML; it carries no
        # meaning in UTF-8, so it is dropped rather than reported as an "invalid statement".
        data = tomllib.loads(raw.removeprefix(b"\xef\xbb\xbf").decode("utf-8"))
    except FileNotFoundError:
        raise SceneError(f"{source}: no such scene file") from None
    except OSError as error:
        raise SceneError(f"{source}: cannot read the scene file: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        first_line = (str(error).splitlines() or ["?"])[0]
        raise SceneError(f"{source}: not valid TOML: {first_line}") from None
    except UnicodeDecodeError:
        raise SceneError(f"{source}: not valid TOML: the file is not UTF-8 text") from None

    if isinstance(overrides, str):
        overrides = [overrides]
    overridden = {}
    data = copy.deepcopy(data)
    for text in overrides:
        path_parts, value = parse_override(text)
        overridden[apply_override(data, path_parts, value, text)] = text

    try:
        return build_scene(data, source)
    except SceneError as error:
        origin = overridden.get(error.key)
        where = f"from override {origin!r}" if origin else f"in {source}"
        raise SceneError(f"{error} ({where})", key=error.key) from None
