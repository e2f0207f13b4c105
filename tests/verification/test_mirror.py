"""Mirror symmetry (NOTES "Checks learned in use"): with equal end masses, three climbers going
down from the main satellite and the same climbers going up from the sub satellite (p -> L - p)
are the same motion turned by 180 deg about the orbit normal (Hill's equations are invariant
under (x, z) -> (-x, -z)), up to the O(L/R) asymmetry of the exact gravity field.  So line k of
one is line q - k of the other: a test that single-climber scenes cannot make, since it needs
the lines in tether order whatever order the scene lists the climbers in."""

import numpy as np
import pytest

from tts_petsc import load_scene, simulate

from commands import REPO
L_OVER_R = 1e4 / 6.6e6


@pytest.fixture(scope="module")
def pair():
    runs = {}
    for way in ("up", "down"):
        scene = load_scene(REPO / f"runs/paper/three_climbers_{way}.toml", ["time.end=1000", "time.output=10"])
        runs[way] = simulate(scene)
    return runs["up"], runs["down"]


@pytest.mark.slow
def test_mirrored_scenes_give_the_same_lines_in_reverse_order(pair):
    up, down = pair
    amplitude = np.abs(up.alpha).max()
    assert amplitude > np.radians(1.0)                            # the climbers do excite libration
    np.testing.assert_allclose(down.alpha[:, ::-1], up.alpha, rtol=0, atol=L_OVER_R * amplitude)
    assert np.abs(up.beta).max() == 0.0 and np.abs(down.beta).max() == 0.0   # planar start


@pytest.mark.slow
def test_mirrored_scenes_give_opposite_drive_forces_and_swapped_tensions(pair):
    up, down = pair
    force = np.abs(up.drive_force).max()
    np.testing.assert_allclose(-down.drive_force, up.drive_force, rtol=0, atol=2 * L_OVER_R * force)
    t_up, t_down = up.series["climbers/tension_adjacent"], down.series["climbers/tension_adjacent"]
    np.testing.assert_allclose(t_down[:, :, ::-1], t_up, rtol=0, atol=L_OVER_R * np.abs(t_up).max())
    assert [(e["time"], e["kind"]) for e in up.remesh_events] == [(e["time"], e["kind"]) for e in down.remesh_events]
