"""Regenerate the regression results of the paper scenes (``tests/regression/*.h5``).

Each paper scene (``runs/paper/*.toml``) is run for a short span (``SPANS``, chosen so that the
remeshed scenes reach their first divide or merge) with outputs every ``OUTPUT`` seconds, and its
``result.h5`` is stored without the wall-time datasets.  ``tests/test_regression.py`` compares a
fresh run against these files, dataset by dataset, to 1e-10 relative.

Run it only on purpose, when a change is meant to alter the numbers, and say why in the commit:

    .venv/bin/python tests/regression/make_regression.py [SCENE_STEM ...]
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import h5py

HERE = Path(__file__).resolve().parent
PAPER = HERE.parents[1] / "runs" / "paper"
OUTPUT = 20.0          # s between outputs
DEFAULT_SPAN = 600.0   # s simulated
#: Longer spans where the first remesh event comes later (4 elements; the slow starts of cruise_1 and cruise_2).
SPANS = {"discretization_4": 1500.0, "cruise_2": 1000.0}
#: Datasets that differ from run to run by their nature.
VOLATILE = ("solver/wall_time", "heartbeat")


def overrides(stem: str, end: float) -> list[str]:
    span = SPANS.get(stem, DEFAULT_SPAN)
    return [f"time.end={min(span, end):g}", f"time.output={OUTPUT:g}"]


def scenes():
    return sorted(PAPER.glob("*.toml"))


def regenerate(stems=None):
    import petsc4py
    petsc4py.init([])
    from tts_petsc.scene import load_scene
    from tts_petsc.driver import Simulation, simulate
    sys.path.insert(0, str(HERE.parent))
    from oracle.problem import OracleProblem
    Simulation.problem_class = OracleProblem       # the numpy oracle, as the files were made

    for path in scenes():
        if stems and path.stem not in stems:
            continue
        end = load_scene(path).time.end
        scene = load_scene(path, overrides(path.stem, end))
        with tempfile.TemporaryDirectory() as tmp:
            simulate(scene, output_dir=tmp)            # the oracle's callbacks (problem_class, below)
            with h5py.File(Path(tmp) / "result.h5", "r") as src, \
                    h5py.File(HERE / f"{path.stem}.h5", "w") as dst:
                def copy(name, obj):
                    if isinstance(obj, h5py.Dataset) and name not in VOLATILE:
                        dst.create_dataset(name, data=obj[()], compression="gzip")
                src.visititems(copy)
                dst.attrs["scene"] = src.attrs["scene"]
        print(f"{path.stem}: t_end = {scene.time.end:g} s", flush=True)


if __name__ == "__main__":
    regenerate(set(sys.argv[1:]) or None)
