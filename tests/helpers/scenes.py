"""Small scenes for the tests, built from the paper's Case 2 data (Sec. III.A), and scene dicts
written as TOML files."""
import json
import math
from pathlib import Path

from tts_petsc.scene import scene_from_dict

CASE2 = {
    "name": "test_case2",
    "orbit": {"radius": 6.6e6},
    "main": {"mass": 1000.0},
    "sub": {"mass": 1000.0},
    "tether": {"length": 10000.0, "elements": 2},
    "climbers": [{"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 9800.0}],
    "time": {"end": 100.0, "dt": 1.0},
}

#: A 1 km tether of 100 elements hanging from a fixed main body under uniform gravity, released
#: horizontal and unstretched (tests/verification/test_extremes.py: it falls slack and snaps).
SWING = {
    "name": "swing",
    "gravity": {"model": "uniform"},
    "main": {"fixed": True},
    "sub": {"mass": 10.0},
    "tether": {"length": 1000.0, "elements": 100},
    "initial": {"state": "unstretched", "roll_deg": 90.0},     # horizontal, hanging from the main
    "time": {"end": 60.0, "dt": 0.01, "output": 0.5},
}


def make_scene(**changes):
    """CASE2 with sections replaced or updated: make_scene(time={"end": 50}, climbers=[])."""
    data = {k: (dict(v) if isinstance(v, dict) else list(v) if isinstance(v, list) else v) for k, v in CASE2.items()}
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    return scene_from_dict(data)


#: Paper, Sec. III.A, Case 2 as runs/paper/case2_up.toml has it (one climber moving up 9800 m at
#: 1 m/s on a 10 km tether), with solver options: the base of the scene-file and bad-input tests.
PAPER_CASE2 = {
    "name": "case2_up",
    "orbit": {"radius": 6.6e6},
    "main": {"mass": 1000.0},
    "sub": {"mass": 1000.0},
    "tether": {"length": 10000.0},
    "climbers": [{"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0,
                  "distance": 9800.0}],
    "time": {"end": 9800.0, "dt": 1.0},
    "petsc": {"ts_type": "beuler", "snes_max_it": 10, "snes_rtol": 1e-11,
              "ts_monitor": True, "snes_view": False},
}


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(value)


def to_toml(data):
    """Write a scene dict as TOML (scalars, tables, arrays of tables: all a scene needs)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, (dict, list))
             or (isinstance(v, list) and not all(isinstance(x, dict) for x in v))]
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"\n[{key}]")
            lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()]
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for table in value:
                lines.append(f"\n[[{key}]]")
                lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def write_scene(directory, data, stem="scene"):
    path = Path(directory) / f"{stem}.toml"
    path.write_text(to_toml(data))
    return path
