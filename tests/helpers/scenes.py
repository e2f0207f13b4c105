"""Small scenes for the physics tests, built from the paper's Case 2 data (Sec. III.A)."""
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
