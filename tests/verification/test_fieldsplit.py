"""PCFIELDSPLIT over the state (X, V, p, w) and multiplier (lambda) fields works from options and
gives the direct solve's answer."""
import h5py
import numpy as np
import pytest

from commands import CASE2, run_program

SCHUR = ["-pc_type", "fieldsplit", "-pc_fieldsplit_type", "schur", "-pc_fieldsplit_schur_fact_type", "full",
         "-fieldsplit_state_pc_type", "lu", "-fieldsplit_multiplier_pc_type", "none", "-ksp_type", "gmres",
         "-ksp_rtol", "1e-14", "-ksp_view"]


def run(tmp_path, name, extra):
    out = tmp_path / name
    proc = run_program(CASE2, "-o", out, "--quiet", "time.end=60", "time.output=10", *extra)
    assert proc.returncode == 0, proc.stderr
    return out / "result.h5", proc.stdout


@pytest.mark.slow
def test_schur_fieldsplit_matches_direct_solve(tmp_path):
    direct, _ = run(tmp_path, "lu", [])
    split, log = run(tmp_path, "schur", SCHUR)
    assert "type: fieldsplit" in log and "Split number 0" in log and "Split number 1" in log
    assert "fieldsplit_state_" in log and "fieldsplit_multiplier_" in log
    with h5py.File(direct) as a, h5py.File(split) as b:
        for name in ("libration/alpha", "climbers/drive_force", "tether/position_orbital"):
            x, y = a[name][:], b[name][:]
            assert np.abs(x - y).max() <= 1e-8 * np.abs(x).max(), name


def test_schur_fieldsplit_from_the_python_api_under_the_runs_prefix():
    """options= of an API run reach the split's sub-solvers under the run's prefix
    (<prefix>fieldsplit_state_*), and give the direct solve's answer."""
    from petsc4py import PETSc

    from tts_petsc import load_scene
    from tts_petsc.driver import Simulation
    scene = load_scene("runs/paper/case2_up.toml", ["time.end=20", "time.output=10"])
    split_options = {SCHUR[i].lstrip("-"): SCHUR[i + 1] for i in range(0, len(SCHUR) - 1, 2)}
    direct = Simulation(scene).run(None, keep_rows=True)
    sim = Simulation(scene, options=split_options)
    result = sim.run(None, keep_rows=True)
    state, multiplier = sim.ts.getSNES().getKSP().getPC().getFieldSplitSubKSP()
    assert state.getOptionsPrefix() == sim.options_prefix + "fieldsplit_state_"
    assert (state.getPC().getType(), multiplier.getPC().getType()) == ("lu", "none")
    assert not any(k.startswith(sim.options_prefix) for k in PETSc.Options().getAll())
    x = np.array([f["libration/alpha"] for f in direct.rows])
    y = np.array([f["libration/alpha"] for f in result.rows])
    assert np.abs(x - y).max() <= 1e-8 * np.abs(x).max()
    sim.ts.destroy()
