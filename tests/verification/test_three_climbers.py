"""Paper Sec. III.C: three climbers of 33.333 kg launched 100 s apart (start-stop, tau = 0.2,
V_cr = 4 m/s) up and down a 10 km tether meshed with L_s = 1 km, with divides and merges."""
import numpy as np
import pytest

from tts_petsc.driver import Simulation
from tts_petsc.scene import load_scene


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["up", "down"])
def test_three_climbers_run_and_shift_the_satellites_by_the_mass_balance(direction):
    """The run completes with remeshing; in the orbital frame both satellites move along Z_o by
    sum_j m_j d_j / M (d_j: climber j's travel; M includes the 28.8 kg tether) -- 462.6 m here, the
    paper's rigid value 463 m -- within 2 % (the paper: 459 m and 467 m)."""
    scene = load_scene(f"runs/paper/three_climbers_{direction}.toml", ["time.output=100"])
    result = Simulation(scene).run(None, keep_rows=True)
    assert result.status == "completed"
    kinds = [e["kind"] for e in result.remesh_events]
    assert kinds.count("divide") >= 5 and len(kinds) >= 10
    M = scene.main.mass + scene.sub.mass + sum(c.mass for c in scene.climbers) + scene.tether.mass
    expected = sum(c.mass * c.distance for c in scene.climbers) / M
    shift = result.rows[-1]["satellites/position_orbital"][:, 2] - result.rows[0]["satellites/position_orbital"][:, 2]
    sign = 1.0 if direction == "up" else -1.0     # up: the CM rises toward the main satellite
    np.testing.assert_allclose(sign * shift, [expected, expected], rtol=0.02)
    # The climbers arrived: material coordinates at the ends of their paths.
    np.testing.assert_allclose(result.rows[-1]["climbers/material_coordinate"], [c.end for c in scene.climbers],
                               atol=1e-9)
    # Energy balance through ~20 remeshes (merges change it by at most ~0.03 J each).
    f0, f1 = result.rows[0], result.rows[-1]
    assert abs(f1["energy/total"] - f0["energy/total"] - f1["energy/drive_work"]) < 2.0
