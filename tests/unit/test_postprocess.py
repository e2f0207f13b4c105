"""postprocess/plot_result.py on synthetic result files with README's "Outputs" schema."""

from __future__ import annotations

import ast
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from commands import REPO

SCRIPT = REPO / "postprocess" / "plot_result.py"
FIGURES = {
    "libration.png",
    "climber_trajectory.png",
    "satellite_displacement.png",
    "tension_profile.png",
    "climber_tension.png",
    "energy.png",
    "tether_geometry.png",
    "libration_vs_material.png",
    "climber_speed.png",
}
TETHER_LENGTH = 1000.0


def write_fake_result(path: Path, name: str = "fake scene", nt: int = 5, drop: tuple[str, ...] = ()):
    """Write a result.h5 with 1 climber and 3 tether nodes (main, climber, sub) per output.

    The climber climbs at 2 m/s from p = 900 m; the CM sits at mid-length, so in the orbital
    frame (Z_o toward the Earth) the main satellite is at Z_o = -500 m. ``drop`` lists datasets
    to leave out.
    """
    t = np.linspace(0.0, 40.0, nt)
    p_climber = 900.0 - 2.0 * t
    node_p = np.stack([np.zeros(nt), p_climber, np.full(nt, TETHER_LENGTH)], axis=1)
    node_xo = np.zeros((nt, 3, 3))
    node_xo[..., 0] = 5.0 * np.sin(0.1 * t)[:, None] * node_p / TETHER_LENGTH
    node_xo[..., 2] = node_p - TETHER_LENGTH / 2
    tension = np.stack([100.0 + t, 90.0 + t], axis=1)  # elements main-climber, climber-sub
    kinetic = 10.0 + 0.5 * t
    strain = 5.0 + 0.1 * t
    gravity = -1.0e3 + 0.4 * t
    total = kinetic + strain + gravity
    data = {
        "/time": t,
        "/libration/alpha": np.radians(np.stack([2.0 * np.sin(0.1 * t), -1.0 * np.sin(0.1 * t)], 1)),
        "/libration/beta": np.radians(np.stack([0.1 * t, 0.05 * t], 1)),
        "/climbers/material_coordinate": p_climber[:, None],
        "/climbers/position_orbital": node_xo[:, 1:2, :],
        "/climbers/drive_force": np.full((nt, 1), -3.0),
        "/climbers/tension_adjacent": tension[:, None, :],
        "/satellites/position_orbital": node_xo[:, [0, 2], :],
        "/cm/position_inertial": np.tile([6.6e6, 0.0, 0.0], (nt, 1)),
        "/cm/radius": np.full(nt, 6.6e6),
        "/energy/kinetic": kinetic,
        "/energy/strain": strain,
        "/energy/gravity": gravity,
        "/energy/total": total,
        "/energy/drive_work": total - total[0] - 1e-3 * t,
        "/tether/node_offset": 3 * np.arange(nt + 1),
        "/tether/element_offset": 2 * np.arange(nt + 1),
        "/tether/position_inertial": node_xo.reshape(-1, 3) + [6.6e6, 0.0, 0.0],
        "/tether/position_orbital": node_xo.reshape(-1, 3),
        "/tether/velocity_inertial": np.zeros((3 * nt, 3)),
        "/tether/material_coordinate": node_p.ravel(),
        "/tether/element_tension": tension.ravel(),
        "/tether/element_strain": tension.ravel() / 1e6,
        "/solver/time": t[1:],
        "/solver/dt": np.diff(t),
    }
    with h5py.File(path, "w") as f:
        for key, value in data.items():
            if key not in drop:
                f[key] = value
        f.attrs["scene"] = json.dumps({"name": name, "tether": {"length": TETHER_LENGTH}})
        f.attrs["petsc_options"] = "-ts_type bdf"
        f.attrs["version"] = "0.1.0"
        f.attrs["git_revision"] = "0" * 40
        f.attrs["mpi_size"] = 1
        f.attrs["status"] = "completed"
    return path


def run_script(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)],
                          capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def plot_result():
    sys.path.insert(0, str(SCRIPT.parent))        # as when the script runs: its folder on sys.path
    spec = importlib.util.spec_from_file_location("plot_result", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["plot_result"] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    yield module
    del sys.modules["plot_result"]


@pytest.mark.slow
def test_writes_every_figure(tmp_path):
    result = write_fake_result(tmp_path / "result.h5")
    out = tmp_path / "figures"
    proc = run_script(result, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert {p.name for p in out.iterdir()} == FIGURES
    for png in out.iterdir():
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert sorted(Path(line).name for line in proc.stdout.split()) == sorted(FIGURES)


@pytest.mark.slow
def test_default_outdir_is_next_to_the_result(tmp_path):
    result = write_fake_result(tmp_path / "result.h5")
    proc = run_script(result)
    assert proc.returncode == 0, proc.stderr
    assert FIGURES <= {p.name for p in tmp_path.iterdir()}


def test_compare_overlays_libration_labelled_by_scene(tmp_path, plot_result, monkeypatch):
    first = plot_result.load_result(write_fake_result(tmp_path / "a.h5", name="case A"))
    second = plot_result.load_result(write_fake_result(tmp_path / "b.h5", name="case B"))
    figures = {}
    monkeypatch.setattr(plot_result, "_save", lambda fig, path: figures.setdefault(path.name, fig))
    plot_result.plot_all(first, [second], tmp_path / "out")
    axes = figures["libration.png"].axes
    assert len(axes) == 4  # 2 virtual lines x (alpha, beta)
    assert [line.get_label() for line in axes[0].get_lines()] == ["case A", "case B"]
    # line 2 (climber - sub), alpha, in degrees
    np.testing.assert_allclose(axes[2].get_lines()[1].get_ydata(), np.degrees(second.alpha[:, 1]))
    assert axes[0].get_ylabel().startswith("line 1: main - climber 0")
    assert axes[2].get_ylabel().startswith("line 2: climber 0 - sub")
    assert "case A" in figures["libration.png"]._suptitle.get_text()


@pytest.mark.slow
def test_compare_on_the_command_line(tmp_path):
    result = write_fake_result(tmp_path / "a.h5", name="case A")
    other = write_fake_result(tmp_path / "b.h5", name="case B")
    proc = run_script(result, "-o", tmp_path / "out", "--compare", other)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "libration.png").stat().st_size > 0


def test_tension_profile_at_element_midpoints(tmp_path, plot_result):
    res = plot_result.load_result(write_fake_result(tmp_path / "result.h5"))
    p_climber = 900.0 - 2.0 * res.time
    for k in range(res.time.size):
        np.testing.assert_allclose(res.element_midpoints(k),
                                   [p_climber[k] / 2, (p_climber[k] + TETHER_LENGTH) / 2])
        np.testing.assert_allclose(res.element_tensions(k), [100.0 + res.time[k], 90.0 + res.time[k]])


@pytest.mark.slow
def test_climber_trajectory_has_z_down(tmp_path, plot_result, monkeypatch):
    res = plot_result.load_result(write_fake_result(tmp_path / "result.h5"))
    figures = {}
    monkeypatch.setattr(plot_result, "_save", lambda fig, path: figures.setdefault(path.name, fig))
    plot_result.plot_all(res, [], tmp_path / "out")
    ax = figures["climber_trajectory.png"].axes[0]
    assert ax.yaxis_inverted()
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), res.climber_xo[:, 0, 2])
    assert "(m" in ax.get_xlabel() and "(m" in ax.get_ylabel()
    residual = figures["energy.png"].axes[1].get_lines()[0].get_ydata()
    np.testing.assert_allclose(residual, 1e-3 * res.time, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("missing", ["/energy/drive_work", "/tether/element_offset", "/libration/beta"])
def test_missing_dataset_is_a_clear_error(tmp_path, missing):
    result = write_fake_result(tmp_path / "result.h5", drop=(missing,))
    proc = run_script(result, "-o", tmp_path / "out")
    assert proc.returncode == 2
    assert f"missing dataset {missing}" in proc.stderr
    assert str(result) in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_wrong_shape_is_a_clear_error(tmp_path):
    result = write_fake_result(tmp_path / "result.h5", drop=("/climbers/tension_adjacent",))
    with h5py.File(result, "a") as f:
        f["/climbers/tension_adjacent"] = np.zeros((5, 1))
    proc = run_script(result, "-o", tmp_path / "out")
    assert proc.returncode == 2
    assert "/climbers/tension_adjacent has shape (5, 1), expected (5, 1, 2)" in proc.stderr


def test_reads_the_file_only():
    tree = ast.parse(SCRIPT.read_text())
    imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
                for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module}
    assert "tts_petsc" not in imported
    assert {"h5py", "numpy", "matplotlib"} <= imported


OVERLAY = REPO / "postprocess" / "overlay.py"


@pytest.fixture(scope="module")
def overlay(plot_result):
    spec = importlib.util.spec_from_file_location("overlay", OVERLAY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    yield module
    module.plt.close("all")


def _figures_of(monkeypatch, overlay):
    """The figures ``overlay`` saves, by file name, kept open instead of written."""
    figures = {}

    def keep(fig, path):
        figures[path.name] = fig
        return path
    monkeypatch.setattr(overlay, "_save", keep)
    return figures


def test_overlay_case1_plots_each_result_in_the_papers_panels(tmp_path, plot_result, overlay, monkeypatch):
    """Figs. 3-6: alpha_1, beta_1, alpha_2, beta_2 in that order, the trajectory, the forces; one
    line a result, labelled."""
    first = plot_result.load_result(write_fake_result(tmp_path / "a.h5", name="case A"))
    path = write_fake_result(tmp_path / "b.h5", name="case B")
    with h5py.File(path, "a") as f:
        f["/libration/alpha"][...] *= 2.0
        f["/climbers/drive_force"][...] = 7.0
    second = plot_result.load_result(path)
    figures = _figures_of(monkeypatch, overlay)
    written = overlay.overlay([first, second], ["elastic", "rigid"], "case1", tmp_path / "out")
    assert [p.name for p in written] == ["case1_libration.png", "case1_climber_trajectory.png",
                                         "case1_climber_forces.png"]
    axes = figures["case1_libration.png"].axes
    assert [ax.get_title().split()[0] for ax in axes] == [r"$\alpha_1$", r"$\beta_1$", r"$\alpha_2$", r"$\beta_2$"]
    for ax, (field, line) in zip(axes, [("alpha", 0), ("beta", 0), ("alpha", 1), ("beta", 1)]):
        assert [l.get_label() for l in ax.get_lines()] == ["elastic", "rigid"]
        for drawn, res in zip(ax.get_lines(), (first, second)):
            np.testing.assert_allclose(drawn.get_xdata(), res.time)
            np.testing.assert_allclose(drawn.get_ydata(), np.degrees(getattr(res, field)[:, line]))
    trajectory = figures["case1_climber_trajectory.png"].axes[0]
    assert trajectory.yaxis_inverted()
    lines = [l for l in trajectory.get_lines() if l.get_label() in ("elastic", "rigid")]
    np.testing.assert_allclose(lines[1].get_xdata(), second.climber_xo[:, 0, 0])
    np.testing.assert_allclose(lines[1].get_ydata(), second.climber_xo[:, 0, 2])
    above, below, drive = figures["case1_climber_forces.png"].axes[:3]
    np.testing.assert_allclose(above.get_lines()[0].get_ydata(), first.tension_adjacent[:, 0, 0])
    np.testing.assert_allclose(below.get_lines()[1].get_ydata(), second.tension_adjacent[:, 0, 1])
    np.testing.assert_allclose(drive.get_lines()[1].get_ydata(), 7.0)
    np.testing.assert_allclose(drive.get_lines()[0].get_ydata(), -3.0)


def test_overlay_case2_adds_the_cm_radius_change(tmp_path, plot_result, overlay, monkeypatch):
    """Fig. 9(a): r - r(0) of the CM comes first."""
    path = write_fake_result(tmp_path / "a.h5", name="case A")
    with h5py.File(path, "a") as f:
        f["/cm/radius"][...] = 6.6e6 + 10.0 * f["/time"][()]
    res = plot_result.load_result(path)
    figures = _figures_of(monkeypatch, overlay)
    overlay.overlay([res, res], ["a", "b"], "case2", tmp_path / "out")
    axes = figures["case2_libration.png"].axes
    assert axes[0].get_title() == "CM orbit radius change" and not axes[1].get_visible()
    np.testing.assert_allclose(axes[0].get_lines()[0].get_ydata(), 10.0 * res.time)
    assert [ax.get_title().split()[0] for ax in axes[2:]] == [r"$\alpha_1$", r"$\beta_1$", r"$\alpha_2$",
                                                             r"$\beta_2$"]


@pytest.mark.slow
def test_overlay_on_the_command_line(tmp_path):
    a = write_fake_result(tmp_path / "a.h5", name="case A")
    b = write_fake_result(tmp_path / "b.h5", name="case B")
    proc = subprocess.run([sys.executable, str(OVERLAY), a, b, "--figure", "case1", "--labels", "one", "two",
                           "-o", tmp_path / "out"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    names = {"case1_libration.png", "case1_climber_trajectory.png", "case1_climber_forces.png"}
    assert {p.name for p in (tmp_path / "out").iterdir()} == names
    for png in (tmp_path / "out").iterdir():
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    bad = subprocess.run([sys.executable, str(OVERLAY), a, tmp_path / "missing.h5", "--figure", "case2"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "overlay.py: error:" in bad.stderr and "missing.h5" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_overlay_reads_the_files_only():
    tree = ast.parse(OVERLAY.read_text())
    modules = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    modules |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    assert "plot_result" in modules and not any(m.startswith("tts_petsc") for m in modules)
