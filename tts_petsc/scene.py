"""Scene files: frozen dataclasses and a strict TOML loader (SI units).

A scene describes one simulation: orbit, gravity model, the two satellites, the tether, the
climbers, the initial state, the time grid and solver options for PETSc. The keys, their units
and defaults are listed in the README ("Scene files"). Loading is strict: an unknown key, a value
of the wrong type or an impossible value raises `SceneError` with a one-line message of the form
``<key> = <value>: <what is allowed>`` so that a user can fix the file without reading code.

Nothing here imports PETSc, and nothing from a scene file or command line is ever evaluated:
values are parsed as TOML only.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .physics.gravity import MODELS as GRAVITY_MODELS
from .physics import profiles

__all__ = [
    "SceneError",
    "Orbit",
    "Gravity",
    "Body",
    "Tether",
    "Climber",
    "Initial",
    "Time",
    "Scene",
    "load_scene",
    "scene_from_dict",
    "parse_override",
]


class SceneError(ValueError):
    """An invalid scene: the one-line message names the key, the value and what is allowed.

    Attributes
    ----------
    key : str or None
        Dotted key the error is about (``"tether.length"``, ``"climbers[0].speed"``), if any.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


# ---------------------------------------------------------------------------------------------
# The scene
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Orbit:
    """Circular reference orbit.

    Attributes
    ----------
    radius : float
        Radius of the circular orbit of the system's centre of mass (or of a fixed main
        satellite), m.
    mu : float
        Gravitational parameter of the central body, m^3/s^2.
    """

    radius: float = 6.6e6
    mu: float = 3.986004418e14


@dataclass(frozen=True)
class Gravity:
    """Gravity model.

    Attributes
    ----------
    model : str
        ``"central"`` (inverse-square field of `Orbit.mu`) or ``"uniform"`` (field `g` along -z).
    g : float
        Uniform field strength, m/s^2 (model ``"uniform"`` only).
    quadrature : int
        Gauss points per element for the tether's gravity load, 1..8.
    """

    model: str = "central"
    g: float = 9.81
    quadrature: int = 3


@dataclass(frozen=True)
class Body:
    """A satellite (point mass): the ``[main]`` or ``[sub]`` table.

    Attributes
    ----------
    mass : float or None
        Mass, kg; required unless `fixed` (a prescribed body's mass enters no equation; given,
        it is counted in the energies).
    fixed : bool
        The body moves on a prescribed path (circular orbit, or a fixed point under uniform
        gravity) instead of being integrated.
    """

    mass: float | None = None
    fixed: bool = False


@dataclass(frozen=True)
class Tether:
    """The tether, discretised into `elements` two-node elements.

    Attributes
    ----------
    length : float
        Unstretched length L, m.
    density : float
        Material density, kg/m^3.
    youngs_modulus : float
        Young's modulus E, Pa.
    area : float
        Cross-section area A, m^2.
    elements : int
        Number of elements at t = 0.
    damping : float
        Kelvin-Voigt strain-rate time constant, s (0: no damping).
    """

    length: float
    density: float = 1440.0
    youngs_modulus: float = 72e9
    area: float = 2e-6
    elements: int = 2
    damping: float = 0.0

    @property
    def linear_density(self) -> float:
        """Mass per unit unstretched length rho A, kg/m."""
        return self.density * self.area

    @property
    def axial_stiffness(self) -> float:
        """Axial stiffness E A, N."""
        return self.youngs_modulus * self.area

    @property
    def mass(self) -> float:
        """Total tether mass rho A L, kg."""
        return self.linear_density * self.length


@dataclass(frozen=True)
class Climber:
    """A climber moving along the tether on a prescribed path of material coordinate p(t).

    Attributes
    ----------
    mass : float
        Mass, kg.
    start : float
        Material coordinate at t = 0, m from the main satellite (0 < start < L).
    direction : str
        ``"up"`` (toward the main satellite, p decreasing) or ``"down"``.
    speed : float
        Constant speed, or cruise speed V_cr of the start-stop profile, m/s.
    distance : float
        Path length (L_eq of the start-stop profile), m.
    profile : str
        ``"constant"`` or ``"start-stop"`` (paper Eq. 26).
    tau : float
        Start-stop acceleration fraction, 0 < tau <= 1.
    delay : float
        Time before the climber sets off, s.
    """

    mass: float
    start: float
    direction: str
    speed: float
    distance: float
    profile: str = "constant"
    tau: float = 0.2
    delay: float = 0.0

    @property
    def sign(self) -> float:
        """Direction of travel in p: -1.0 for ``"up"``, +1.0 for ``"down"``."""
        return -1.0 if self.direction == "up" else 1.0

    @property
    def end(self) -> float:
        """Material coordinate where the climber stops, m."""
        return self.start + self.sign * self.distance


@dataclass(frozen=True)
class Initial:
    """Initial state.

    Attributes
    ----------
    state : str
        ``"equilibrium"`` (static equilibrium in the frame rotating with the orbit) or
        ``"unstretched"``.
    pitch_deg, roll_deg : float
        Rigid tilt of the initial tether, degrees.
    """

    state: str = "equilibrium"
    pitch_deg: float = 0.0
    roll_deg: float = 0.0


@dataclass(frozen=True)
class Remesh:
    """Dividing and merging elements next to climbers (paper Sec. II.D).  Absent: fixed mesh.

    Attributes
    ----------
    standard_length : float
        L_s, length of a new constant-length element, m.
    max_length : float
        L_max: a variable-length element longer than this is divided, m.
    min_length : float
        L_min: a variable-length element shorter than this is merged with its neighbour, m.
    tolerance : float
        delta_e: the node to remove must lie within this distance of the line through its
        neighbours, m.
    """

    standard_length: float
    max_length: float
    min_length: float
    tolerance: float = 1e-3


@dataclass(frozen=True)
class Time:
    """Time grid.

    Attributes
    ----------
    end : float
        End time, s.
    dt : float
        Time step, s (with `tolerance`: the first step, and the largest unless `dt_max` is set).
    output : float
        Output interval, s. ``None`` at construction means `dt`; the stored value is never None.
    tolerance : float or None
        Error-controlled (adaptive) steps: the error allowed in every node's position by the end
        of the run, m (README "Scene files"; :func:`tts_petsc.adaptive.local_tolerance`); None:
        fixed steps of `dt`.
    dt_max : float or None
        Largest adaptive step, s (None: `dt`); only with `tolerance`.
    """

    end: float
    dt: float
    output: float | None = None
    tolerance: float | None = None
    dt_max: float | None = None

    def __post_init__(self):
        if self.output is None:
            object.__setattr__(self, "output", self.dt)


@dataclass(frozen=True)
class Scene:
    """A validated scene. Build it with `load_scene` or `scene_from_dict`.

    Attributes
    ----------
    petsc : tuple of (str, str)
        PETSc options, name without the leading dash -> value (``""`` for a flag).
    source : str
        Path of the scene file it came from (``""`` if none). Not part of `to_dict`.
    """

    name: str
    orbit: Orbit
    gravity: Gravity
    main: Body
    sub: Body
    tether: Tether
    climbers: tuple[Climber, ...]
    initial: Initial
    time: Time
    petsc: tuple[tuple[str, str], ...] = ()
    source: str = ""
    remesh: Remesh | None = None

    def to_dict(self) -> dict:
        """Plain, JSON-able nested dict of the effective scene (defaults and overrides applied).

        ``scene_from_dict(scene.to_dict(), scene.source) == scene``.
        """
        return {
            "name": self.name,
            "orbit": dataclasses.asdict(self.orbit),
            "gravity": dataclasses.asdict(self.gravity),
            "main": dataclasses.asdict(self.main),
            "sub": dataclasses.asdict(self.sub),
            "tether": dataclasses.asdict(self.tether),
            "climbers": [dataclasses.asdict(c) for c in self.climbers],
            "initial": dataclasses.asdict(self.initial),
            "time": {k: v for k, v in dataclasses.asdict(self.time).items() if v is not None},
            "petsc": self.petsc_options(),
            **({"remesh": dataclasses.asdict(self.remesh)} if self.remesh else {}),
        }

    def petsc_options(self) -> dict[str, str]:
        """PETSc options as a dict, names without the leading dash (``{"ts_type": "bdf"}``)."""
        return dict(self.petsc)


# ---------------------------------------------------------------------------------------------
# Key specifications: how each value is type-checked and range-checked
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    """How one key is checked: `convert` raises `_Reject(allowed)`; `allowed` is the fix."""

    convert: Callable[[Any], Any]
    allowed: str


class _Reject(Exception):
    """Internal: the value of a key is not allowed; the argument says what is."""


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


def _number(rule: str, unit: str) -> _Spec:
    """A finite float (ints accepted); `rule` is ``"any"``, ``">0"`` or ``">=0"``."""
    adjective = {"any": "", ">0": " positive", ">=0": " non-negative"}[rule]
    allowed = f"must be a finite{adjective} number ({unit})"

    def convert(value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _Reject(f"{allowed}, not {_type_name(value)}")
        value = float(value)
        if not math.isfinite(value) or (rule == ">0" and value <= 0) or (
                rule == ">=0" and value < 0):
            raise _Reject(allowed)
        return value

    return _Spec(convert, allowed)


def _integer(low: int, high: int | None, what: str) -> _Spec:
    bounds = f">= {low}" if high is None else f"from {low} to {high}"
    allowed = f"must be an integer {bounds} ({what})"

    def convert(value):
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Reject(f"{allowed}, not {_type_name(value)}")
        if value < low or (high is not None and value > high):
            raise _Reject(allowed)
        return value

    return _Spec(convert, allowed)


def _boolean(what: str) -> _Spec:
    allowed = f"must be true or false ({what})"

    def convert(value):
        if not isinstance(value, bool):
            raise _Reject(f"{allowed}, not {_type_name(value)}")
        return value

    return _Spec(convert, allowed)


def _choice(*options: str) -> _Spec:
    allowed = "must be one of " + ", ".join(repr(o) for o in options)

    def convert(value):
        if value not in options or not isinstance(value, str):
            raise _Reject(allowed)
        return value

    return _Spec(convert, allowed)


def _name_spec() -> _Spec:
    allowed = "must be a non-empty string (the scene name)"

    def convert(value):
        if not isinstance(value, str) or not value.strip():
            raise _Reject(allowed)
        return value

    return _Spec(convert, allowed)


# Range checks that depend on other keys (orbit radius for model "central", tau for start-stop,
# climber start against the tether length, time.dt against time.end) are in `_build_scene`.
_SECTIONS: dict[str, tuple[type, dict[str, _Spec]]] = {
    "orbit": (Orbit, {
        "radius": _number("any", "m"),
        "mu": _number("any", "m^3/s^2"),
    }),
    "gravity": (Gravity, {
        "model": _choice(*GRAVITY_MODELS),
        "g": _number(">=0", "m/s^2"),
        "quadrature": _integer(1, 8, "Gauss points per element"),
    }),
    "main": (Body, {
        "mass": _number(">0", "kg"),
        "fixed": _boolean("prescribed motion"),
    }),
    "sub": (Body, {
        "mass": _number(">0", "kg"),
        "fixed": _boolean("prescribed motion"),
    }),
    "tether": (Tether, {
        "length": _number(">0", "metres"),
        "density": _number(">0", "kg/m^3"),
        "youngs_modulus": _number(">0", "Pa"),
        "area": _number(">0", "m^2"),
        "elements": _integer(1, None, "number of tether elements"),
        "damping": _number(">=0", "Kelvin-Voigt time constant, s; 0 = none"),
    }),
    "climbers": (Climber, {
        "mass": _number(">0", "kg"),
        "start": _number("any", "m"),
        "direction": _choice("up", "down"),
        "speed": _number(">0", "m/s"),
        "distance": _number(">0", "m"),
        "profile": _choice(*profiles.PROFILES),
        "tau": _number("any", "acceleration fraction"),
        "delay": _number(">=0", "s"),
    }),
    "initial": (Initial, {
        "state": _choice("equilibrium", "unstretched"),
        "pitch_deg": _number("any", "degrees"),
        "roll_deg": _number("any", "degrees"),
    }),
    "remesh": (Remesh, {
        "standard_length": _number(">0", "m"),
        "max_length": _number(">0", "m"),
        "min_length": _number(">0", "m"),
        "tolerance": _number(">0", "m"),
    }),
    "time": (Time, {
        "end": _number(">0", "s"),
        "dt": _number(">0", "s"),
        "output": _number(">0", "s; default time.dt"),
        "tolerance": _number(">0", "m, the position error allowed by the end of the run; absent = fixed steps"),
        "dt_max": _number(">0", "s, the largest adaptive step; default time.dt"),
    }),
}
_TOP_LEVEL = ("name", "orbit", "gravity", "main", "sub", "tether", "climbers", "initial",
              "time", "petsc", "remesh")
_PETSC_NAME = re.compile(r"[A-Za-z0-9_]+")


# ---------------------------------------------------------------------------------------------
# Limits that keep a scene computable (README "Scene files", "Limits")
# ---------------------------------------------------------------------------------------------

#: Closest a climber may come to a satellite or to another climber, as a fraction of the tether
#: length L.  Material coordinates are stored in double precision on the scale of L, so an element
#: of length l carries a relative length error ulp(L) / l ~ 2.2e-16 L / l, which enters its strain
#: directly: at 1e-6 L that is 2.2e-10, below the strains a scene resolves (a tether in orbit is
#: strained 1e-5 to 1e-2); at 1 nm on a 10 km tether (1e-13 L) it is 2e-3, the strain itself.
MIN_GAP_FRACTION = 1e-6

#: Largest ``tether.elements``: a bound on the scene, whatever the machine (2e6 elements take
#: ~25 GiB a rank and ~80 s of set-up). Whether a run fits in the memory of the machine it starts
#: on is checked when it starts, against the measured peak per element (`tts_petsc.memory`).
MAX_ELEMENTS = 2_000_000

#: Most time steps a run may take (``time.end / time.dt``): the TS step limit set in
#: `tts_petsc.solver.create_ts`; a longer run would stop there short of ``time.end``.
MAX_STEPS = 10 ** 9

#: Bound on the static strain estimate eps ~ 3 mu M L / (R^3 E A) (central gravity; g M / (E A)
#: under uniform gravity), M the mass hanging on the tether: an upper estimate, 4 to 6 times the strain the
#: static equilibrium then has.  The equilibrium start is computable up to an estimate of ~10
#: (measured: 6.5 works, 15 fails); 2 means strains of ~40 %, beyond any tether material.
MAX_STRAIN_ESTIMATE = 2.0

#: The gravity-gradient strain estimate must exceed the round-off strain of positions at the orbit
#: radius this many times (measured: three climbers queued 20 m apart fail at 0.9 of the radius
#: where the two are equal, and converge at 0.5 of it).
ROUNDOFF_MARGIN = 10.0

#: Range of ``time.tolerance`` as fractions of the tether length: below 1e-12 L a step's local
#: error is at the level Newton stops at (its step tolerance -snes_stol 1e-11 relative); above
#: 0.01 L the "accuracy" would be a hundredth of the tether, no accuracy at all.
TOLERANCE_RANGE = (1e-12, 0.01)

#: Unit round-off of double precision: positions at orbit radius R carry an error ~2.2e-16 R.
_ULP = 2.2e-16


# ---------------------------------------------------------------------------------------------
# Messages
# ---------------------------------------------------------------------------------------------


def _show(value: Any) -> str:
    """`repr` of a value (a boolean as TOML writes it), on one line and at most 60 characters."""
    text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _num(x: float) -> str:
    """A number for a message: 100.0 -> '100', 0.25 -> '0.25'."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def _bad(key: str, value: Any, allowed: str) -> SceneError:
    return SceneError(f"{key} = {_show(value)}: {allowed}", key=key)


def _unknown(key: str, value: Any, where: str, allowed_keys: Sequence[str]) -> SceneError:
    last = key.rsplit(".", 1)[-1]
    close = difflib.get_close_matches(last, allowed_keys, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return _bad(key, value, f"unknown key; {where} allows: {', '.join(allowed_keys)}{hint}")


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


def _read_table(key: str, table: Any, section: str, where: str) -> tuple[type, dict]:
    """Type- and range-check one table against `_SECTIONS[section]`; fill in defaults."""
    cls, specs = _SECTIONS[section]
    if not isinstance(table, dict):
        raise _bad(key, table, f"must be a table ({where})")
    for name, value in table.items():
        if name not in specs:
            raise _unknown(f"{key}.{name}", value, where, list(specs))
    values = {}
    for field in dataclasses.fields(cls):
        value = table.get(field.name)
        if value is None:  # absent (TOML has no null; a dict may say None for "default")
            if field.default is dataclasses.MISSING:
                raise SceneError(
                    f"{key}.{field.name}: missing; required, it {specs[field.name].allowed}",
                    key=f"{key}.{field.name}")
            values[field.name] = field.default
            continue
        try:
            values[field.name] = specs[field.name].convert(value)
        except _Reject as reject:
            raise _bad(f"{key}.{field.name}", value, str(reject)) from None
    return cls, values


def _read_petsc(table: Any) -> tuple[tuple[str, str], ...]:
    """``[petsc]`` -> option pairs: true -> ``""``, false -> dropped, numbers -> text."""
    if not isinstance(table, dict):
        raise _bad("petsc", table, "must be a table ([petsc]) of PETSc options")
    options = []
    for name, value in table.items():
        key = f"petsc.{name}"
        if name.startswith("-"):
            raise _bad(key, value, f"option names go without the leading dash "
                                   f"(write {name.lstrip('-')} = ...)")
        if not _PETSC_NAME.fullmatch(name):
            raise _bad(key, value, "option names may contain only letters, digits and '_'")
        if isinstance(value, bool):
            if value and name.endswith("_type"):
                raise _bad(key, value, f"names a type: give the type's name as a string "
                                       f"(e.g. {name} = \"...\"), or false to drop it")
            if value:
                options.append((name, ""))
        elif isinstance(value, (int, float)):
            options.append((name, repr(value)))
        elif isinstance(value, str):
            options.append((name, value))
        else:
            raise _bad(key, value, f"must be a string, number or boolean, "
                                   f"not {_type_name(value)}")
    return tuple(options)


def _positions(climber: Climber, times) -> np.ndarray:
    """Material coordinate of `climber` at `times` (s), m: the solver's own path
    (:func:`tts_petsc.physics.profiles.climber_path`)."""
    return np.array([profiles.climber_path(climber, t)[0] for t in times])


def _check_climber_order(climbers: Sequence[Climber], gap: float = 0.0) -> None:
    """Refuse climbers that share a start, or whose paths p_i(t) come closer than `gap` (m),
    touch or cross.

    Climbers adjacent in start order are compared at their breakpoints plus a fine uniform
    sample: if no adjacent pair ever meets, the order along the tether never changes.
    """
    order = sorted(range(len(climbers)), key=lambda i: climbers[i].start)
    t_last = max(max(profiles.breakpoints(c)) for c in climbers)
    times = np.union1d(np.linspace(0.0, t_last, 20001),
                       [t for c in climbers for t in profiles.breakpoints(c)])
    for lower, upper in zip(order, order[1:]):
        a, b = climbers[lower], climbers[upper]
        pair = f"climbers[{lower}] and climbers[{upper}]"
        key = f"climbers[{max(lower, upper)}].start"
        value = climbers[max(lower, upper)].start
        if a.start == b.start:
            raise _bad(key, value, f"{pair} start at the same point; climbers need "
                                   f"distinct starts")
        if not a.end < b.end:
            raise _bad(f"climbers[{max(lower, upper)}].distance",
                       climbers[max(lower, upper)].distance,
                       f"{pair} would end at p={_num(a.end)} and p={_num(b.end)} m, swapping "
                       f"or sharing places; climbers may not pass each other")
        if b.start - a.start < gap:
            raise _bad(key, value, f"{pair} start {_num(b.start - a.start)} m apart; "
                                   f"{_gap_rule(gap, 'another climber')}")
        if b.end - a.end < gap:
            raise _bad(f"climbers[{max(lower, upper)}].distance",
                       climbers[max(lower, upper)].distance,
                       f"{pair} would end {_num(b.end - a.end)} m apart; "
                       f"{_gap_rule(gap, 'another climber')}")
        path_a = _positions(a, times)
        apart = _positions(b, times) - path_a
        k = int(np.argmax(apart < gap)) if gap > 0.0 else int(np.argmax(apart <= 0.0))
        if apart[k] <= 0.0 or apart[k] < gap:
            where = float(path_a[k])
            meet = "meet" if apart[k] <= 0.0 else f"come within {apart[k]:.3g} m"
            raise _bad(key, value, f"{pair} would {meet} near p={_num(round(where, 3))} m at "
                                   f"t={_num(round(float(times[k]), 3))} s; climbers may not "
                                   f"touch or pass and stay at least {gap:.6g} m apart (change "
                                   f"start, speed, distance or delay)")


def _satellite_distance(p: float, length: float) -> float:
    return min(p, length - p)


def _nearest_satellite(p: float, length: float) -> str:
    return "main" if p <= length - p else "sub"


def _gap_rule(gap: float, other: str = "a satellite") -> str:
    return (f"a climber must stay at least {MIN_GAP_FRACTION:g} L = {gap:.6g} m from {other} "
            f"(the material coordinate's round-off, ulp(L), would swamp the strain of a "
            f"shorter element)")


def _check_gravity_strain(orbit: Orbit, gravity: Gravity, tether: Tether, main: Body, sub: Body,
                          climbers: Sequence[Climber]) -> None:
    """Refuse gravity that stretches the tether beyond any material, or too little to resolve.

    The static strain is estimated from an upper bound on the tension: 3 omega^2 M L (the
    gravity-gradient load, omega^2 = mu / R^3) or g M, with M the mass that can hang on the
    tether: all of it but a prescribed (``fixed``) satellite, and for two free satellites all but
    the heavier one (the tension at a cut is the load of the lighter side).  Central gravity also
    needs the estimate to exceed the round-off strain of positions at the orbit radius,
    2.2e-16 R / l over the shortest initial element l: the initial state is built at absolute
    radii.  Measured: the static equilibrium of Case 2 fails from R = 1.5e9 m, where the two are
    equal for its 5 km elements; three climbers queued 20 m apart fail 50 times lower.
    """
    m_main, m_sub = main.mass or 0.0, sub.mass or 0.0      # a fixed body may leave it out
    mass = m_main + m_sub + tether.mass + sum(c.mass for c in climbers)
    if main.fixed or sub.fixed:
        mass -= m_main * main.fixed + m_sub * sub.fixed
    else:
        mass -= max(m_main, m_sub)
    L, EA = tether.length, tether.axial_stiffness
    if not GRAVITY_MODELS[gravity.model].orbiting:
        strain = gravity.g * mass / EA
        if strain > MAX_STRAIN_ESTIMATE:
            raise _bad("gravity.g", gravity.g,
                       f"stretches the tether by ~{strain:.3g} (estimate g M / (E A), M = "
                       f"{mass:.6g} kg hanging on it): at most {MAX_STRAIN_ESTIMATE:g}, i.e. g <= "
                       f"{MAX_STRAIN_ESTIMATE * EA / mass:.3g} m/s^2 for this tether")
        return
    R, mu = orbit.radius, orbit.mu
    if R <= L:
        raise _bad("orbit.radius", R,
                   f"must exceed the tether length {_num(L)} m (central gravity: the whole "
                   f"tether must stay on one side of the centre of attraction)")
    load = 3.0 * mu * mass * L / EA           # strain estimate times R^3
    strain = load / R ** 3
    if strain > MAX_STRAIN_ESTIMATE:
        raise _bad("orbit.radius", R,
                   f"the gravity gradient would stretch the tether by ~{strain:.3g} (estimate "
                   f"3 mu M L / (R^3 E A), M = {mass:.6g} kg hanging on it; at most "
                   f"{MAX_STRAIN_ESTIMATE:g}): the radius must be at least "
                   f"{(load / MAX_STRAIN_ESTIMATE) ** (1 / 3):.4g} m for this tether")
    stations = sorted({0.0, L, *(c.start for c in climbers)})
    element = min(L / tether.elements, float(np.diff(stations).min()))
    roundoff = _ULP * R / element
    if strain < ROUNDOFF_MARGIN * roundoff:
        raise _bad("orbit.radius", R,
                   f"the gravity-gradient strain (~{strain:.3g}, estimate 3 mu M L / (R^3 E A)) "
                   f"is less than {ROUNDOFF_MARGIN:g} times the round-off strain of positions at "
                   f"this radius over the shortest element, {element:.6g} m (2.2e-16 R / l = "
                   f"{roundoff:.3g}): the tether's stretch cannot be resolved; the radius must "
                   f"be at most {(load * element / (ROUNDOFF_MARGIN * _ULP)) ** 0.25:.4g} m for "
                   f"this tether and these climber starts")


def _check_adaptive(time: Time, length: float) -> None:
    """Refuse an error tolerance outside `TOLERANCE_RANGE` (relative to the tether length) and a
    ``time.dt_max`` without a tolerance or below ``time.dt``."""
    if time.tolerance is not None:
        low, high = (f * length for f in TOLERANCE_RANGE)
        if not low <= time.tolerance <= high:
            raise _bad("time.tolerance", time.tolerance,
                       f"must be from {low:.3g} to {high:.3g} m ({TOLERANCE_RANGE[0]:g} to "
                       f"{TOLERANCE_RANGE[1]:g} of tether.length = {_num(length)} m): a smaller one is "
                       f"below what Newton resolves, a larger one is no accuracy")
    if time.dt_max is not None:
        if time.tolerance is None:
            raise _bad("time.dt_max", time.dt_max, "is the largest adaptive step: set time.tolerance "
                                                   "(m) too, or remove it (fixed steps are time.dt)")
        if time.dt_max < time.dt:
            raise _bad("time.dt_max", time.dt_max, f"must be at least time.dt = {_num(time.dt)} s "
                                                   f"(the first step)")


def _check_elements(elements: int) -> None:
    """Refuse a mesh that cannot fit in memory (see `MAX_ELEMENTS`)."""
    if elements > MAX_ELEMENTS:
        raise _bad("tether.elements", elements,
                   f"at most {MAX_ELEMENTS:,} (~12.6 kB an element with the compiled kernels: "
                   f"{12.6e-6 * elements:.3g} GB here)")


def _build_scene(data: Any, source: str) -> Scene:
    """Validate a plain nested dict (the TOML document) and build the `Scene`."""
    if not isinstance(data, dict):
        raise SceneError(f"scene must be a table of sections, not {_type_name(data)}")
    for name, value in data.items():
        if name not in _TOP_LEVEL:
            raise _unknown(name, value, "a scene file", _TOP_LEVEL)

    default_name = Path(source).stem if source else "scene"
    name = data.get("name")
    try:
        name = default_name if name is None else _name_spec().convert(name)
    except _Reject as reject:
        raise _bad("name", name, str(reject)) from None

    sections = {}
    for section in ("orbit", "gravity", "main", "sub", "tether", "initial", "time"):
        cls, values = _read_table(section, data.get(section, {}), section, f"[{section}]")
        sections[section] = (cls, values)
        if section in ("main", "sub") and values["mass"] is None and not values["fixed"]:
            raise SceneError(f"{section}.mass: missing; required unless {section}.fixed = true, it "
                             f"{_SECTIONS[section][1]['mass'].allowed}", key=f"{section}.mass")

    gravity = Gravity(**sections["gravity"][1])
    orbit_values = sections["orbit"][1]
    if GRAVITY_MODELS[gravity.model].orbiting:
        for key, unit in (("radius", "m"), ("mu", "m^3/s^2")):
            if orbit_values[key] <= 0:
                raise _bad(f"orbit.{key}", orbit_values[key],
                           f"must be a positive number ({unit}) for gravity.model = "
                           f"{gravity.model!r} (an orbit)")
    tether = Tether(**sections["tether"][1])
    length = tether.length

    raw_climbers = data.get("climbers", [])
    if not isinstance(raw_climbers, list):
        raise _bad("climbers", raw_climbers,
                   "must be an array of tables: write each climber as a [[climbers]] table")
    climbers = []
    gap = MIN_GAP_FRACTION * length
    wave_speed = math.sqrt(tether.youngs_modulus / tether.density)
    for index, table in enumerate(raw_climbers):
        key = f"climbers[{index}]"
        _, values = _read_table(key, table, "climbers", "a [[climbers]] table")
        climber = Climber(**values)
        if not 0.0 < climber.start < length:
            raise _bad(f"{key}.start", climber.start,
                       f"must lie strictly inside the tether, 0 < start < {_num(length)} m "
                       f"(a climber cannot start on a satellite node)")
        if min(climber.start, length - climber.start) < gap:
            raise _bad(f"{key}.start", climber.start,
                       f"is {_num(_satellite_distance(climber.start, length))} m from the "
                       f"{_nearest_satellite(climber.start, length)} satellite; {_gap_rule(gap)}")
        if not 0.0 <= climber.end <= length:
            raise _bad(f"{key}.distance", climber.distance,
                       f"path from p={_num(climber.start)} to p={_num(climber.end)} leaves "
                       f"the tether [0, {_num(length)}] m")
        if min(climber.end, length - climber.end) < gap:
            raise _bad(f"{key}.distance", climber.distance,
                       f"path from p={_num(climber.start)} ends at p={_num(climber.end)}, "
                       f"{_num(_satellite_distance(climber.end, length))} m from the "
                       f"{_nearest_satellite(climber.end, length)} satellite; {_gap_rule(gap)} "
                       f"(the element between them would vanish)")
        if not 0.0 < climber.tau <= 1.0:
            # Checked for every profile (a constant profile ignores tau), so that a typo does not
            # wait for a later switch to start-stop.
            raise _bad(f"{key}.tau", climber.tau,
                       "must satisfy 0 < tau <= 1 (the start-stop profile accelerates for "
                       "a fraction tau of the cruise time)")
        if climber.speed >= wave_speed:
            raise _bad(f"{key}.speed", climber.speed,
                       f"must be below the tether's axial wave speed sqrt(E/rho) = "
                       f"{wave_speed:.6g} m/s (a climber faster than the tether's own elastic "
                       f"waves is unphysical)")
        climbers.append(climber)
    if len(climbers) > 1:
        _check_climber_order(climbers, gap)
    initial = Initial(**sections["initial"][1])
    _check_elements(tether.elements)
    main, sub = Body(**sections["main"][1]), Body(**sections["sub"][1])
    _check_gravity_strain(Orbit(**orbit_values), gravity, tether, main, sub, climbers)

    time = Time(**sections["time"][1])
    if time.dt > time.end:
        raise _bad("time.dt", time.dt, f"must be positive and at most time.end = "
                                       f"{_num(time.end)} s")
    _check_adaptive(time, length)
    if time.output < time.dt and time.tolerance is None:
        raise _bad("time.output", time.output, f"must be at least time.dt = "
                                               f"{_num(time.dt)} s (output interval)")
    ratio = time.output / time.dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio and time.tolerance is None:
        below, above = math.floor(ratio) * time.dt, math.ceil(ratio) * time.dt
        raise _bad("time.output", time.output,
                   f"must be a multiple of time.dt = {_num(time.dt)} s (outputs are written at "
                   f"time steps), e.g. {below:.12g} or {above:.12g}")
    if time.end / time.dt > MAX_STEPS:
        raise _bad("time.dt", time.dt,
                   f"time.end / time.dt = {time.end / time.dt:.3g} steps: at most "
                   f"{MAX_STEPS:.0e} (the time stepper's step limit)")

    remesh = None
    if "remesh" in data:
        _, values = _read_table("remesh", data["remesh"], "remesh", "[remesh]")
        remesh = Remesh(**values)
        if not remesh.min_length < remesh.standard_length < remesh.max_length:
            raise _bad("remesh.standard_length", remesh.standard_length,
                       f"must lie between remesh.min_length = {_num(remesh.min_length)} and "
                       f"remesh.max_length = {_num(remesh.max_length)} m")
        if remesh.min_length + remesh.max_length <= 2.0 * remesh.standard_length:
            raise _bad("remesh.max_length", remesh.max_length,
                       f"must satisfy min_length + max_length > 2 standard_length (paper Sec. II.D: "
                       f"otherwise a divide and a merge can follow each other); here "
                       f"{_num(remesh.min_length)} + {_num(remesh.max_length)} <= "
                       f"2 x {_num(remesh.standard_length)}")
        if remesh.max_length >= length:
            raise _bad("remesh.max_length", remesh.max_length,
                       f"must be shorter than the tether ({_num(length)} m)")

    return Scene(
        name=name,
        orbit=Orbit(**orbit_values),
        gravity=gravity,
        main=main,
        sub=sub,
        tether=tether,
        climbers=tuple(climbers),
        initial=initial,
        time=time,
        petsc=_read_petsc(data.get("petsc", {})),
        source=source,
        remesh=remesh,
    )


# ---------------------------------------------------------------------------------------------
# Overrides
# ---------------------------------------------------------------------------------------------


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


def _apply_override(data: dict, path: list[str], value: Any, text: str) -> str:
    """Write one override into the raw scene dict; return the key as messages name it."""
    head = path[0]
    if head not in _TOP_LEVEL:
        close = difflib.get_close_matches(head, _TOP_LEVEL, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise _bad(".".join(path), value, f"unknown section {head!r}; a scene file allows: "
                                          f"{', '.join(_TOP_LEVEL)}{hint}")
    if len(path) == 1:
        data[head] = value
        return head
    if head == "name":
        raise _bad(".".join(path), value, "name is a top-level key: write name=...")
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
            raise _bad(f"climbers[{index}]", climbers[index], "must be a [[climbers]] table")
        climbers[index][path[2]] = value
        return f"climbers[{index}].{path[2]}"
    if len(path) != 2:
        raise SceneError(f"{text!r}: an override must be section.key=value "
                         f"(e.g. tether.elements=8)", key=head)
    table = data.setdefault(head, {})
    if not isinstance(table, dict):
        raise _bad(head, table, f"must be a table ([{head}])")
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
        return _build_scene(data, source)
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
        overridden[_apply_override(data, path_parts, value, text)] = text

    try:
        return _build_scene(data, source)
    except SceneError as error:
        origin = overridden.get(error.key)
        where = f"from override {origin!r}" if origin else f"in {source}"
        raise SceneError(f"{error} ({where})", key=error.key) from None
