"""The J2 scene keys (gravity.j2, gravity.earth_radius, orbit.inclination_deg): defaults, the
round trip through to_dict, and the one-line refusals naming the key, the value and the fix."""
import pytest

from scenes import CASE2, make_scene
from tts_petsc.scene import SceneError, scene_from_dict


def test_defaults_are_the_earths_and_round_trip():
    scene = make_scene(gravity={"model": "j2"}, orbit={"inclination_deg": 97.8})
    assert scene.gravity.j2 == 1.08262668e-3 and scene.gravity.earth_radius == 6378137.0
    assert scene.orbit.inclination_deg == 97.8
    assert make_scene().orbit.inclination_deg == 0.0
    assert scene_from_dict(scene.to_dict()) == scene


@pytest.mark.parametrize("changes, key, words", [
    (dict(gravity={"model": "j2"}, orbit={"inclination_deg": -5.0}), "orbit.inclination_deg", "0 to 180"),
    (dict(gravity={"model": "j2"}, orbit={"inclination_deg": 180.5}), "orbit.inclination_deg", "0 to 180"),
    (dict(orbit={"inclination_deg": 30.0}), "orbit.inclination_deg", "set gravity.model = 'j2'"),
    (dict(gravity={"model": "uniform"}, orbit={"inclination_deg": 30.0}), "orbit.inclination_deg", "remove it"),
    (dict(gravity={"model": "j2", "j2": 0.5}), "gravity.j2", "at most 0.1"),
    (dict(gravity={"model": "j2", "j2": -1e-3}), "gravity.j2", "non-negative"),
    (dict(gravity={"model": "j2", "earth_radius": 0.0}), "gravity.earth_radius", "positive"),
    (dict(gravity={"model": "j2", "earth_radius": 6.595e6}), "gravity.earth_radius", "inside the body"),
    (dict(gravity={"model": "j2"}, orbit={"inclination_deg": "polar"}), "orbit.inclination_deg", "not a string"),
    (dict(gravity={"model": "j3"}), "gravity.model", "'j2'"),
])
def test_bad_j2_values_are_refused_in_one_line(changes, key, words):
    with pytest.raises(SceneError) as error:
        make_scene(**changes)
    message = str(error.value)
    assert error.value.key == key and message.startswith(key + " = ") and words in message, message
    assert "\n" not in message


def test_j2_parameters_under_another_model_are_unused_but_accepted():
    """As gravity.g under central gravity: the keys of another model are not read."""
    data = dict(CASE2, gravity={"model": "central", "j2": 2e-3, "earth_radius": 6.0e6})
    assert scene_from_dict(data).gravity.j2 == 2e-3
