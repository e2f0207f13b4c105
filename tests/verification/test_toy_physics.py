"""Adding a gravity model or a climber profile is one class (plus its branch in the one compiled
dispatch): a toy of each (tests/oracle/toy.py) runs through the compiled passes and through the
numpy oracle, which agree on the residual and the Jacobian at round-off and over a short run."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_a_toy_gravity_model_and_climber_profile_run_compiled_and_in_the_oracle(tmp_path):
    out = tmp_path / "toy.json"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))      # nothing cached without the toys
    done = subprocess.run([sys.executable, "-c", "import sys; sys.path[:0] = [sys.argv[1], sys.argv[1] + '/helpers']; "
                           "from oracle import toy; toy.main(sys.argv[2])", str(TESTS), str(out)],
                          capture_output=True, text=True, timeout=900, cwd=TESTS.parent, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    data = json.loads(out.read_text())
    fast, ref = data["compiled"], data["oracle"]
    F, F_ref = np.array(fast["F"]), np.array(ref["F"])
    assert np.abs(F - F_ref).max() <= 1e-12 * np.abs(F_ref).max()
    J, J_ref = np.array(fast["J"]), np.array(ref["J"])
    scale = np.maximum(np.abs(J_ref).max(axis=1, keepdims=True), 1e-300)
    assert (np.abs(J - J_ref) / scale).max() < 1e-12
    for key, series in fast["run"].items():
        a, b = np.array(series, dtype=float), np.array(ref["run"][key], dtype=float)
        assert np.abs(a - b).max() <= 1e-7 * max(np.abs(b).max(), 1e-300), key
    # The toys act: the climber's drive force changes as the ramp accelerates it, then stops it.
    drive = np.array(fast["run"]["climbers/drive_force"])[:, 0]
    assert np.ptp(drive) > 1.0
