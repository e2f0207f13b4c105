"""Checkpoints and restart (README "What survives a fault"): a run stopped part-way and continued
from its checkpoint appends to the same files and ends where the uninterrupted run ends.

Backward Euler is a one-step method, so its restart differs from the uninterrupted run only by
the Newton tolerance and round-off (the node reference positions are reset); BDF2 loses its
history at the restart and takes one first-order step, so it is compared against its own
time-step error (the uninterrupted run against a run at dt / 2)."""

import h5py
import numpy as np
import pytest

from tts_petsc import load_scene
from tts_petsc.driver import Simulation, restart
from tts_petsc.io.results import open_result

from commands import REPO
from events import StopAt

SCENE = REPO / "runs" / "paper" / "discretization_10.toml"     # remeshing: a merge at 435 s
SPAN = ["time.end=600", "time.output=10"]


def interrupted_then_restarted(tmp, overrides, stop_at, ranks_note=""):
    scene = load_scene(SCENE, SPAN + overrides)
    with pytest.raises(KeyboardInterrupt):
        Simulation(scene).run(tmp, progress=False, hooks=[StopAt(stop_at)])
    with h5py.File(tmp / "result.h5", "r") as f:
        assert f.attrs["status"] == "interrupted"
    sim = restart(tmp)
    assert sim.state.time == pytest.approx(stop_at)
    result = sim.run(tmp, progress=False, resume=True)
    assert result.status == "completed"
    return result


def datasets(path):
    with open_result(path) as f:
        out = {}
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
        return out, dict(f.attrs)


def uninterrupted(tmp, overrides):
    Simulation(load_scene(SCENE, SPAN + overrides)).run(tmp, progress=False)
    return datasets(tmp / "result.h5")[0]


@pytest.mark.slow
@pytest.mark.parametrize("integrator, overrides", [
    ("beuler", ["petsc.ts_type=beuler", "petsc.ts_bdf_order=false"]),
    ("bdf2", []),
])
def test_restart_appends_and_ends_where_the_uninterrupted_run_ends(tmp_path, integrator, overrides):
    ref = uninterrupted(tmp_path / "ref", overrides)
    interrupted_then_restarted(tmp_path / "cut", overrides, stop_at=300.0)
    got, attrs = datasets(tmp_path / "cut" / "result.h5")
    assert attrs["status"] == "completed"
    np.testing.assert_array_equal(got["time"], ref["time"])          # no gap, no duplicate
    assert list(got["remesh/kind"]) == list(ref["remesh/kind"])
    np.testing.assert_array_equal(got["solver/time"], ref["solver/time"])
    alpha_err = np.abs(got["libration/alpha"] - ref["libration/alpha"]).max()
    force_err = np.abs(got["climbers/drive_force"] - ref["climbers/drive_force"]).max()
    if integrator == "beuler":
        assert alpha_err <= 1e-9 * np.abs(ref["libration/alpha"]).max()        # measured 1.5e-10
        assert force_err <= 1e-8 * np.abs(ref["climbers/drive_force"]).max()
    else:
        half = uninterrupted(tmp_path / "half", overrides + ["time.dt=0.5"])
        scale = np.abs(ref["libration/alpha"] - half["libration/alpha"]).max()
        assert 0 < alpha_err < scale                                   # below the integrator's own error
    grids = (tmp_path / "cut" / "tether.xdmf").read_text().count('GridType="Uniform"')
    assert grids == len(ref["time"])
