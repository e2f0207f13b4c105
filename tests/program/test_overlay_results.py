"""postprocess/overlay.py on real result files: two runs of one scene (Case 2 for 20 s at dt = 1
and 2 s) overlaid in the Case 1 and Case 2 figure sets; each panel's lines are the files' series."""
import importlib.util
import subprocess
import sys

import h5py
import numpy as np

from tts_petsc import simulate
from commands import REPO
from scenes import make_scene

OVERLAY = REPO / "postprocess" / "overlay.py"


def test_overlay_of_two_runs_draws_their_series(tmp_path, monkeypatch):
    paths = []
    for dt in (1.0, 2.0):
        scene = make_scene(time={"end": 20.0, "dt": dt, "output": 2.0})
        simulate(scene, output_dir=tmp_path / f"dt{dt:g}")
        paths.append(tmp_path / f"dt{dt:g}" / "result.h5")
    out = tmp_path / "figures"
    for figure in ("case1", "case2"):
        proc = subprocess.run([sys.executable, str(OVERLAY), *map(str, paths), "--figure", figure,
                               "--labels", "dt = 1 s", "dt = 2 s", "-o", str(out)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert sorted(proc.stdout.split()) == sorted(str(out / f"{figure}_{name}.png") for name in
                                                     ("libration", "climber_trajectory", "climber_forces"))

    monkeypatch.syspath_prepend(str(OVERLAY.parent))          # as when the script runs
    spec = importlib.util.spec_from_file_location("overlay_under_test", OVERLAY)
    overlay = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(overlay)
    figures = {}

    def keep(fig, path):                                      # the figures, not the files
        figures[path.name] = fig
        return path
    monkeypatch.setattr(overlay, "_save", keep)
    results = [overlay.load_result(p) for p in paths]
    overlay.overlay(results, ["a", "b"], "case2", tmp_path / "unused")
    cm, _, alpha_1 = figures["case2_libration.png"].axes[:3]
    drive = figures["case2_climber_forces.png"].axes[2]
    for k, path in enumerate(paths):
        with h5py.File(path, "r") as f:
            np.testing.assert_allclose(alpha_1.get_lines()[k].get_ydata(), np.degrees(f["/libration/alpha"][:, 0]))
            np.testing.assert_allclose(cm.get_lines()[k].get_ydata(), f["/cm/radius"][()] - f["/cm/radius"][0])
            np.testing.assert_allclose(drive.get_lines()[k].get_ydata(), f["/climbers/drive_force"][:, 0])
            assert len(f["/time"]) == 11
    assert not np.allclose(alpha_1.get_lines()[0].get_ydata(), alpha_1.get_lines()[1].get_ydata())
    overlay.plt.close("all")
