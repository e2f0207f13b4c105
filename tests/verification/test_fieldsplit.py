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
