"""Scene dicts written as TOML files (the scene-file and bad-input tests)."""
import json
import math
from pathlib import Path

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
