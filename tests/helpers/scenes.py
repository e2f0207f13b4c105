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


def make_scene(**changes):
    """CASE2 with sections replaced or updated: make_scene(time={"end": 50}, climbers=[])."""
    data = {k: (dict(v) if isinstance(v, dict) else list(v) if isinstance(v, list) else v) for k, v in CASE2.items()}
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    return scene_from_dict(data)
