"""Scene files: frozen dataclasses and a strict TOML loader (SI units).

A scene describes one simulation: orbit, gravity model, the two satellites, the tether, the
climbers, the initial state, the time grid and solver options for PETSc. The keys, their units
and defaults are listed in the README ("Scene files"). Loading is strict: an unknown key, a value
of the wrong type or an impossible value raises `SceneError` with a one-line message of the form
``<key> = <value>: <what is allowed>`` so that a user can fix the file without reading code.

Nothing here imports PETSc, and nothing from a scene file or command line is ever evaluated:
values are parsed as TOML only.  The pieces, one responsibility each:

* :mod:`.schema`: `SceneError` and the dataclasses (`Scene`, `Tether`, `Climber`, ...);
* :mod:`.specs`: how each key is type- and range-checked, the messages, the table readers;
* :mod:`.limits`: the limits that keep a scene computable and the checks across keys;
* :mod:`.build`: the nested dict of a scene file -> `Scene`, section by section;
* :mod:`.loader`: ``section.key=value`` overrides, `load_scene`, `scene_from_dict`.
"""

from .limits import (MAX_ELEMENTS, MAX_STEPS, MAX_STRAIN_ESTIMATE, MIN_GAP_FRACTION,
                     ROUNDOFF_MARGIN, TOLERANCE_RANGE)
from .loader import load_scene, parse_override, scene_from_dict
from .schema import Body, Climber, Gravity, Initial, Orbit, Remesh, Scene, SceneError, Tether, Time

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
