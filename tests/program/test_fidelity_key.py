"""``tether.model``: the fidelity level's scene key.  A bad value, and what the rigid levels cannot
represent (remeshing, damping, a strain law, an inclined J2 orbit, error-controlled steps,
several ranks), are refused with one
line naming the key, the value and the fix; the slack of a rigid piece ends the run with exit 3
and one line saying so; the rigid level writes every dataset the elastic level writes."""
import h5py
import pytest

from tts_petsc import load_scene
from tts_petsc.scene import SceneError

from commands import REPO, one_error_line, run_program

CASE1 = REPO / "runs" / "paper" / "case1_up.toml"
THREE = REPO / "runs" / "paper" / "three_climbers_up.toml"


def test_default_is_elastic():
    assert load_scene(CASE1).tether.model == "elastic"
    assert load_scene(CASE1, ["tether.model=rigid_massless"]).tether.model == "rigid_massless"


@pytest.mark.parametrize("scene, overrides, fragment", [
    (CASE1, ["tether.model=stiff"], "tether.model = 'stiff': must be one of 'elastic', 'rigid', 'rigid_massless'"),
    (THREE, ["tether.model=rigid"], "[remesh] with tether.model = 'rigid'"),
    (CASE1, ["tether.model=rigid", "tether.damping=0.1"], "tether.damping = 0.1: must be 0 with tether.model"),
    (CASE1, ["tether.model=rigid_massless", "time.tolerance=0.01"], "time.tolerance = 0.01: is not available"),
    (CASE1, ["tether.model=rigid", "tether.strain=engineering"], "tether.strain = 'engineering': has no meaning"),
    (CASE1, ["tether.model=rigid", "gravity.model=j2", "orbit.inclination_deg=51.6"],
     "orbit.inclination_deg = 51.6: must be 0 with tether.model = 'rigid'"),
])
def test_what_the_rigid_level_cannot_represent_is_refused(scene, overrides, fragment):
    with pytest.raises(SceneError) as error:
        load_scene(scene, overrides)
    assert fragment in str(error.value)
    assert "\n" not in str(error.value)


def test_the_program_refuses_a_bad_model_with_one_line(tmp_path):
    done = run_program(CASE1, "-o", tmp_path / "out", "tether.model=Rigid")
    line = one_error_line(done)
    assert "tether.model = 'Rigid'" in line and "'rigid'" in line
    assert not (tmp_path / "out").exists()


def test_a_rigid_run_writes_the_elastic_runs_datasets(tmp_path):
    """Same datasets (names, shapes per output) in result.h5 as the elastic level's run."""
    names = {}
    for model in ("elastic", "rigid"):
        done = run_program(CASE1, "-o", tmp_path / model, f"tether.model={model}", "time.end=40", "time.output=20",
                           "--quiet")
        assert done.returncode == 0, done.stderr
        with h5py.File(tmp_path / model / "result.h5", "r") as f:
            found = {}
            f.visititems(lambda name, obj: found.__setitem__(name, obj.shape) if isinstance(obj, h5py.Dataset) else None)
            names[model] = found
            assert f.attrs["status"] == "completed"
    assert set(names["rigid"]) == set(names["elastic"])
    for name, shape in names["elastic"].items():
        if not name.startswith(("solver/", "heartbeat")):
            assert names["rigid"][name] == shape, name


def test_a_slack_piece_ends_the_run_with_one_line(tmp_path):
    scene = tmp_path / "braking.toml"
    scene.write_text('name = "braking"\n[gravity]\nmodel = "uniform"\n[main]\nmass = 1000.0\nfixed = true\n'
                     '[sub]\nmass = 100.0\n[tether]\nlength = 1000.0\nmodel = "rigid"\n'
                     '[[climbers]]\nmass = 100.0\nstart = 100.0\ndirection = "down"\nprofile = "start-stop"\n'
                     'speed = 50.0\ndistance = 500.0\ntau = 0.1\n[time]\nend = 5.0\ndt = 0.01\noutput = 0.1\n')
    done = run_program(scene, "-o", tmp_path / "out", "--quiet")
    line = one_error_line(done, code=3)
    assert "went slack" in line and "rigid model" in line
    with h5py.File(tmp_path / "out" / "result.h5", "r") as f:
        assert f.attrs["status"] == "failed"


@pytest.mark.mpi
def test_the_rigid_level_on_two_ranks_is_refused_on_every_rank(tmp_path):
    done = run_program(CASE1, "-o", tmp_path / "out", "tether.model=rigid", ranks=2)
    line = one_error_line(done, ranks=2)
    assert "runs on one rank (2 given)" in line
