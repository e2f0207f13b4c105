"""Scene files: loading, defaults, round trip, overrides, and one-line errors for bad scenes."""

import copy
import json

import pytest

from tts_petsc.scene import (Climber, SceneError, Tether, load_scene, parse_override,
                             scene_from_dict)

from commands import REPO, run_program
from scene_files import PAPER_CASE2 as CASE2, write_scene


@pytest.fixture
def case2_file(tmp_path):
    return write_scene(tmp_path, CASE2, stem="case2_up")


# --------------------------------------------------------------------------------------------
# Good scenes
# --------------------------------------------------------------------------------------------


def test_case2_loads_with_defaults(case2_file):
    scene = load_scene(case2_file)
    assert scene.name == "case2_up"
    assert scene.source == str(case2_file)
    assert scene.orbit.radius == 6.6e6 and scene.orbit.mu == 3.986004418e14
    assert scene.gravity.model == "central" and scene.gravity.quadrature == 3
    assert scene.main.mass == 1000.0 and scene.main.fixed is False
    assert scene.tether.elements == 2 and isinstance(scene.tether.elements, int)
    assert scene.tether.linear_density == pytest.approx(2.88e-3, rel=1e-12)
    assert scene.tether.axial_stiffness == pytest.approx(1.44e5, rel=1e-12)
    assert scene.tether.mass == pytest.approx(28.8, rel=1e-12)
    assert scene.tether.strain == "green"
    (climber,) = scene.climbers
    assert climber.sign == -1.0 and climber.end == 100.0
    assert climber.profile == "constant" and climber.delay == 0.0
    assert scene.initial.state == "equilibrium"
    assert scene.time.output == scene.time.dt == 1.0
    # true -> bare flag, false -> dropped, numbers -> text
    assert scene.petsc_options() == {"ts_type": "beuler", "snes_max_it": "10",
                                     "snes_rtol": "1e-11", "ts_monitor": ""}


def test_round_trip_through_to_dict(case2_file):
    scene = load_scene(case2_file)
    data = scene.to_dict()
    assert json.loads(json.dumps(data)) == data
    assert scene_from_dict(data, source=scene.source) == scene
    assert scene_from_dict(copy.deepcopy(data)).to_dict() == data


def test_name_defaults_to_file_stem(tmp_path):
    data = {k: v for k, v in CASE2.items() if k != "name"}
    assert load_scene(write_scene(tmp_path, data, stem="my_run")).name == "my_run"


def test_no_climbers_is_allowed():
    data = {k: v for k, v in CASE2.items() if k != "climbers"}
    assert scene_from_dict(data).climbers == ()


def test_the_engineering_strain_law_is_accepted_and_round_trips():
    data = copy.deepcopy(CASE2)
    data["tether"] = dict(data["tether"], strain="engineering")
    scene = scene_from_dict(data)
    assert scene.tether.strain == "engineering"
    assert scene_from_dict(scene.to_dict()) == scene


def test_orbit_radius_is_free_under_uniform_gravity():
    data = copy.deepcopy(CASE2)
    data["gravity"] = {"model": "uniform", "g": 9.81}
    data["orbit"] = {"radius": 0.0}
    assert scene_from_dict(data).gravity.model == "uniform"


def test_two_climbers_that_keep_their_order_are_accepted():
    data = copy.deepcopy(CASE2)
    data["climbers"] = [
        {"mass": 50.0, "start": 100.0, "direction": "down", "speed": 1.0, "distance": 400.0,
         "profile": "start-stop", "tau": 0.3},
        {"mass": 50.0, "start": 500.0, "direction": "down", "speed": 1.0, "distance": 400.0,
         "profile": "start-stop", "delay": 5.0},
    ]
    scene = scene_from_dict(data)
    assert [c.end for c in scene.climbers] == [500.0, 900.0]


def test_dataclass_properties():
    tether = Tether(length=80000.0, density=970.0, area=1.0e-6)
    assert tether.mass == pytest.approx(77.6)
    climber = Climber(mass=1.0, start=10.0, direction="down", speed=2.0, distance=5.0)
    assert (climber.sign, climber.end) == (1.0, 15.0)


# --------------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, path, value", [
    ("time.dt=0.5", ["time", "dt"], 0.5),
    ("tether.elements=8", ["tether", "elements"], 8),
    ("climbers.0.speed=2", ["climbers", "0", "speed"], 2),
    ("petsc.ts_type=bdf", ["petsc", "ts_type"], "bdf"),
    ("main.fixed=true", ["main", "fixed"], True),
    ('name="run 7"', ["name"], "run 7"),
    ("name=run 7", ["name"], "run 7"),
    ("initial.state=unstretched", ["initial", "state"], "unstretched"),
])
def test_parse_override(text, path, value):
    parsed_path, parsed_value = parse_override(text)
    assert parsed_path == path
    assert parsed_value == value and type(parsed_value) is type(value)


def test_overrides_change_the_effective_scene(case2_file):
    scene = load_scene(case2_file, ["time.dt=0.5", "tether.elements=8", "climbers.0.speed=2",
                                    "petsc.ts_type=bdf", "petsc.ts_adapt_type=none",
                                    "petsc.ts_monitor=false"])
    assert scene.time.dt == 0.5 and scene.time.output == 0.5
    assert scene.tether.elements == 8
    assert scene.climbers[0].speed == 2.0
    assert scene.petsc_options() == {"ts_type": "bdf", "snes_max_it": "10",
                                     "snes_rtol": "1e-11", "ts_adapt_type": "none"}
    effective = scene.to_dict()
    assert effective["time"]["dt"] == 0.5 and effective["climbers"][0]["speed"] == 2.0
    assert scene_from_dict(effective, scene.source) == scene


@pytest.mark.parametrize("override, key", [
    ("time.dt", "time.dt"),                       # no "="
    ("=5", "override"),
    ("tether.lenght=5", "tether.lenght"),         # unknown key
    ("orbitt.radius=7e6", "orbitt.radius"),       # unknown section
    ("climbers.1.speed=2", "climbers.1.speed"),   # no such climber
    ("climbers.speed=2", "climbers.speed"),       # no index
    ("climbers.0.speed=-1", "climbers[0].speed"),
    ("time.dt=fast", "time.dt"),
])
def test_bad_overrides_raise(case2_file, override, key):
    with pytest.raises(SceneError) as info:
        load_scene(case2_file, [override])
    message = str(info.value)
    assert (key in message) if key != "override" else ("override" in message)
    assert "\n" not in message


def test_error_from_override_says_so(case2_file):
    with pytest.raises(SceneError, match=r"from override 'climbers.0.speed=-1'"):
        load_scene(case2_file, ["climbers.0.speed=-1"])


# --------------------------------------------------------------------------------------------
# Bad scenes: each raises SceneError naming the key (and its file), on one line
# --------------------------------------------------------------------------------------------


def _edit(section, key, value, index=None):
    def apply(data):
        table = data[section][index] if index is not None else data.setdefault(section, {})
        table[key] = value
    return apply


def _drop(section, key):
    def apply(data):
        del data[section][key]
    return apply


def _set(key, value):
    def apply(data):
        data[key] = value
    return apply


def _climbers(*tables):
    base = {"mass": 50.0, "direction": "down", "speed": 1.0, "distance": 400.0}
    return _set("climbers", [{**base, **t} for t in tables])


BAD_SCENES = {
    # id: (edit of CASE2, text the message must contain)
    "negative-length": (_edit("tether", "length", -5.0), "tether.length = -5.0"),
    "unknown-key": (_edit("tether", "lenght", 10000.0), "tether.lenght"),
    "unknown-section": (_set("orbitt", {"radius": 7e6}), "orbitt"),
    "missing-mass": (_drop("main", "mass"), "main.mass"),
    "float-elements": (_edit("tether", "elements", 2.5), "tether.elements = 2.5"),
    "bool-elements": (_edit("tether", "elements", True), "tether.elements = true"),
    "string-mass": (_edit("sub", "mass", "1000"), "sub.mass = '1000'"),
    "string-bool": (_edit("main", "fixed", "yes"), "main.fixed = 'yes'"),
    "unknown-model": (_edit("gravity", "model", "flat"), "gravity.model = 'flat'"),
    "quadrature": (_edit("gravity", "quadrature", 9), "gravity.quadrature = 9"),
    "negative-damping": (_edit("tether", "damping", -1.0), "tether.damping"),
    "strain-law": (_edit("tether", "strain", "hooke"),
                   "tether.strain = 'hooke': must be one of 'green', 'engineering'"),
    "strain-law-number": (_edit("tether", "strain", 1), "tether.strain = 1: must be one of"),
    "zero-radius": (_edit("orbit", "radius", 0.0), "orbit.radius"),
    "path-leaves-tether": (_edit("climbers", "distance", 9950.0, index=0),
                           "climbers[0].distance = 9950.0: path from p=9900 to p=-50 leaves "
                           "the tether [0, 10000] m"),
    "start-on-node": (_edit("climbers", "start", 10000.0, index=0), "climbers[0].start"),
    "direction": (_edit("climbers", "direction", "sideways", index=0),
                  "climbers[0].direction = 'sideways'"),
    "zero-speed": (_edit("climbers", "speed", 0, index=0), "climbers[0].speed = 0"),
    "tau": (lambda d: (_edit("climbers", "profile", "start-stop", 0)(d),
                       _edit("climbers", "tau", 1.5, 0)(d)), "climbers[0].tau = 1.5"),
    "climber-unknown-key": (_edit("climbers", "sped", 1.0, index=0), "climbers[0].sped"),
    "climbers-not-array": (_set("climbers", {"mass": 1.0}), "climbers"),
    "equal-starts": (_climbers({"start": 100.0}, {"start": 100.0}), "climbers[1].start"),
    "order-swaps": (_climbers({"start": 100.0, "distance": 1000.0, "speed": 2.0},
                              {"start": 500.0}), "climbers[1].distance"),
    "paths-meet": (_climbers({"start": 100.0, "distance": 800.0, "speed": 4.0},
                             {"start": 500.0, "distance": 500.0, "delay": 10.0}),
                   "climbers[1].start"),
    "dt-above-end": (_edit("time", "dt", 1e5), "time.dt = 100000.0"),
    "output-below-dt": (_edit("time", "output", 0.5), "time.output = 0.5"),
    "nan-end": (_edit("time", "end", float("nan")), "time.end = nan"),
    "dashed-petsc": (_edit("petsc", "-ts_type", "bdf"), "petsc.-ts_type"),
    "petsc-array": (_edit("petsc", "ts_type", ["bdf"]), "petsc.ts_type"),
    "empty-name": (_set("name", ""), "name = ''"),
}


def bad_scene(kind):
    edit, expected = BAD_SCENES[kind]
    data = copy.deepcopy(CASE2)
    edit(data)
    return data, expected


@pytest.mark.parametrize("kind", sorted(BAD_SCENES))
def test_bad_scene_dict_raises_naming_the_key(kind):
    data, expected = bad_scene(kind)
    with pytest.raises(SceneError) as info:
        scene_from_dict(data)
    message = str(info.value)
    assert expected in message
    assert "\n" not in message and ": " in message


@pytest.mark.parametrize("kind", sorted(BAD_SCENES))
def test_bad_scene_file_raises_naming_the_key_and_file(tmp_path, kind):
    data, expected = bad_scene(kind)
    path = write_scene(tmp_path, data)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert expected in message and f"(in {path})" in message
    assert "\n" not in message


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(path)


def test_invalid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[tether\nlength = 1\n")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"{path}: not valid TOML: ")
    assert "\n" not in str(info.value)


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    """A scene saved by an editor that writes a UTF-8 BOM reads as the same scene."""
    plain = write_scene(tmp_path, CASE2, stem="plain")
    marked = tmp_path / "bom.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    assert load_scene(marked).to_dict() == load_scene(plain).to_dict()


def test_python_requirement_matches_the_standard_library_used():
    """The scene reader imports tomllib, new in Python 3.11: pyproject must not promise less."""
    import tomllib
    with open(REPO / "pyproject.toml", "rb") as stream:
        requires = tomllib.load(stream)["project"]["requires-python"]
    assert requires.replace(" ", "") == ">=3.11"


# --------------------------------------------------------------------------------------------
# The command line turns a SceneError into one line on stderr and exit code 2
# --------------------------------------------------------------------------------------------

CLI_KINDS = ["negative-length", "unknown-key", "unknown-section", "missing-mass",
             "float-elements", "string-bool", "unknown-model", "path-leaves-tether",
             "start-on-node", "paths-meet", "dt-above-end", "dashed-petsc"]


def run_cli(scene_path, output_dir, *extra):
    return run_program(scene_path, "-o", output_dir, *extra)


def assert_one_line_error(completed, expected):
    assert completed.returncode == 2, completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].strip(), completed.stderr
    assert lines[0].startswith("tts-petsc: error: ")
    assert expected in lines[0]
    assert "Traceback" not in completed.stderr + completed.stdout


@pytest.mark.slow
@pytest.mark.parametrize("kind", CLI_KINDS)
def test_cli_bad_scene_exits_2_with_one_line(tmp_path, kind):
    data, expected = bad_scene(kind)
    completed = run_cli(write_scene(tmp_path, data), tmp_path / "out")
    assert_one_line_error(completed, expected)
    assert not (tmp_path / "out" / "result.h5").exists()


@pytest.mark.slow
def test_cli_missing_and_broken_files(tmp_path):
    assert_one_line_error(run_cli(tmp_path / "nope.toml", tmp_path / "out"),
                          "no such scene file")
    broken = tmp_path / "broken.toml"
    broken.write_text("[tether\n")
    assert_one_line_error(run_cli(broken, tmp_path / "out"), "not valid TOML")


@pytest.mark.slow
def test_cli_bad_override(case2_file, tmp_path):
    completed = run_cli(case2_file, tmp_path / "out", "tether.elements=0")
    assert_one_line_error(completed, "tether.elements = 0")
