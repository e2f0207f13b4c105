"""From the plain nested dict of a scene file to the validated `Scene`: each section read by
:mod:`.specs`, then checked against the others by :mod:`.limits`, in a fixed order (the first
problem found is the one reported)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .limits import (MIN_GAP_FRACTION, check_climber, check_climber_order, check_elements,
                     check_gravity_strain, check_j2, check_mass, check_model, check_orbit, check_remesh,
                     check_time_grid)
from .schema import Body, Climber, Gravity, Initial, Orbit, Remesh, Scene, SceneError, Tether, Time
from .specs import (SECTIONS, TOP_LEVEL, Reject, bad_value, name_spec, read_petsc, read_table,
                    type_name, unknown_key)

#: Sections read as one table each, in this order (``climbers``, ``remesh`` and ``petsc`` apart).
_TABLES = ("orbit", "gravity", "main", "sub", "tether", "initial", "time")


def build_scene(data: Any, source: str) -> Scene:
    """Validate a plain nested dict (the TOML document) and build the `Scene`."""
    if not isinstance(data, dict):
        raise SceneError(f"scene must be a table of sections, not {type_name(data)}")
    for name, value in data.items():
        if name not in TOP_LEVEL:
            raise unknown_key(name, value, "a scene file", TOP_LEVEL)
    name = _read_name(data, source)
    sections = _read_tables(data)
    sections["tether"]["mass_model"] = _read_mass_model(data.get("tether", {}))

    gravity = Gravity(**sections["gravity"])
    check_orbit(sections["orbit"], gravity)
    orbit = Orbit(**sections["orbit"])
    tether = Tether(**sections["tether"])
    climbers = _read_climbers(data, tether)
    initial = Initial(**sections["initial"])
    check_elements(tether.elements)
    main, sub = Body(**sections["main"]), Body(**sections["sub"])
    check_gravity_strain(orbit, gravity, tether, main, sub, climbers)
    check_j2(orbit, gravity, tether)
    time = Time(**sections["time"])
    check_time_grid(time, tether.length)
    remesh = _read_remesh(data, tether.length)
    check_mass(tether, climbers, remesh, time, orbit)
    check_model(tether, remesh, time, orbit)

    return Scene(
        name=name,
        orbit=orbit,
        gravity=gravity,
        main=main,
        sub=sub,
        tether=tether,
        climbers=tuple(climbers),
        initial=initial,
        time=time,
        petsc=read_petsc(data.get("petsc", {})),
        source=source,
        remesh=remesh,
    )


def _read_name(data: dict, source: str) -> str:
    """The scene's ``name``; absent: the scene file's stem (``"scene"`` without a file)."""
    default_name = Path(source).stem if source else "scene"
    name = data.get("name")
    try:
        return default_name if name is None else name_spec().convert(name)
    except Reject as reject:
        raise bad_value("name", name, str(reject)) from None


def _read_mass_model(table) -> str:
    """``tether.mass``, stored as :attr:`Tether.mass_model` (``Tether.mass`` is the tether's mass)."""
    value = table.get("mass") if isinstance(table, dict) else None
    if value is None:
        return "consistent"
    try:
        return SECTIONS["tether"][1]["mass"].convert(value)
    except Reject as reject:
        raise bad_value("tether.mass", value, str(reject)) from None


def _read_tables(data: dict) -> dict[str, dict]:
    """The `_TABLES` sections, each checked key by key with its defaults filled in; a satellite
    needs a mass unless it is fixed."""
    sections = {}
    for section in _TABLES:
        _, values = read_table(section, data.get(section, {}), section, f"[{section}]")
        sections[section] = values
        if section in ("main", "sub") and values["mass"] is None and not values["fixed"]:
            raise SceneError(f"{section}.mass: missing; required unless {section}.fixed = true, it "
                             f"{SECTIONS[section][1]['mass'].allowed}", key=f"{section}.mass")
    return sections


def _read_climbers(data: dict, tether: Tether) -> list[Climber]:
    """The ``[[climbers]]`` tables, each checked against the tether, then against each other."""
    raw_climbers = data.get("climbers", [])
    if not isinstance(raw_climbers, list):
        raise bad_value("climbers", raw_climbers,
                        "must be an array of tables: write each climber as a [[climbers]] table")
    climbers = []
    for index, table in enumerate(raw_climbers):
        key = f"climbers[{index}]"
        _, values = read_table(key, table, "climbers", "a [[climbers]] table")
        climber = Climber(**values)
        check_climber(key, climber, tether)
        climbers.append(climber)
    if len(climbers) > 1:
        check_climber_order(climbers, MIN_GAP_FRACTION * tether.length)
    return climbers


def _read_remesh(data: dict, length: float) -> Remesh | None:
    """The ``[remesh]`` table, checked against the tether length `length` (m); absent: None."""
    if "remesh" not in data:
        return None
    _, values = read_table("remesh", data["remesh"], "remesh", "[remesh]")
    remesh = Remesh(**values)
    check_remesh(remesh, length)
    return remesh
