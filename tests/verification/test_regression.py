"""Every paper scene gives the stored regression numbers (``tests/regression/*.h5``) to 1e-7
relative, far below the time-step error (~1e-4 in alpha at dt = 1 s).

The stored files were made by ``tests/regression/make_regression.py`` (short spans of each scene of
``runs/paper/``, remesh events included); a refactoring must reproduce them dataset by dataset.
A change that is meant to alter the numbers regenerates them on purpose with that script.
"""
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from commands import REPO

REGRESSION = REPO / "tests" / "regression"
sys.path.insert(0, str(REGRESSION))
import make_regression  # noqa: E402

from oracle.problem import OracleProblem  # noqa: E402
from tts_petsc.driver import Simulation, simulate  # noqa: E402
from tts_petsc.scene import load_scene  # noqa: E402

#: Round-off moves the results at the Newton tolerance: Newton stops from a different last
#: iterate.  The compiled element kernels give the same Jacobian to round-off (measured 2e-9
#: relative in a drive force), and so does another processor: numpy's sin, cos, exp and sqrt
#: dispatch to SIMD code by CPU, a few ulps apart (the files, made on another machine, match on an
#: AMD EPYC to 1.0e-8 in a drive force, 2e-11 in alpha).  1e-7 is far below the time-step error.
TOL = 1e-7
#: The energies are parts of one total whose largest term (the orbital kinetic energy, ~6e10 J)
#: sets their round-off: the gravity energy of a climber scene is ~-7e4 J after that term's
#: cancellation and carries its ~1e-5 J round-off, which 600 steps grow to ~0.03 J (4e-7 of its
#: own size, 4e-13 of the total's terms).  They are compared on the largest energy's scale.
ENERGIES = ("energy/kinetic", "energy/strain", "energy/gravity", "energy/total", "energy/drive_work",
            "remesh/energy_before", "remesh/energy_after")
#: The files were made with the numpy kernels (now the tests' oracle, tests/oracle) and PETSc's
#: default LU ordering of then (nested dissection); the oracle check uses it, so that it compares
#: the physics alone: the default is now the natural (tether) order, which has no fill, and its
#: round-off moves results at the Newton tolerance as the compiled kernels do (measured 2e-9
#: relative in a drive force): the compiled check runs with it.
ORDERING = {"oracle": {"pc_factor_mat_ordering_type": "nd"}, "compiled": {}}
#: Solver statistics are not results: Newton may take one iteration more where the residual
#: lands on -snes_atol after a round-off change.
SKIP = {"solver/newton_iterations", "solver/linear_iterations", "solver/converged_reason"}


def datasets(h5):
    out = {}
    h5.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def mismatches(path, options) -> list[str]:
    """What a fresh run of the regression scene ``path`` with PETSc ``options`` gets wrong
    against its stored file, [] when nothing: every stored dataset there with its shape, datasets a
    later layout added empty or volatile, each value within :data:`TOL` relative on its own
    scale (the energies on the largest energy's)."""
    stored_path = REGRESSION / f"{path.stem}.h5"
    end = load_scene(path).time.end
    scene = load_scene(path, make_regression.overrides(path.stem, end))
    with tempfile.TemporaryDirectory() as tmp:
        simulate(scene, output_dir=tmp, options=options)
        with h5py.File(Path(tmp) / "result.h5", "r") as h5:
            fresh = datasets(h5)
    with h5py.File(stored_path, "r") as h5:
        stored = datasets(h5)
    if not set(stored) <= set(fresh):
        return [f"missing datasets {sorted(set(stored) - set(fresh))}"]
    added = set(fresh) - set(stored) - set(make_regression.VOLATILE)
    wrong = [f"{name}: added and not empty" for name in sorted(added) if len(fresh[name])]
    energy_scale = max(float(np.abs(stored[name]).max(initial=0.0)) for name in ENERGIES if name in stored)
    for name, ref in stored.items():
        new = fresh[name]
        if name in SKIP:
            continue
        if new.shape != ref.shape:
            wrong.append(f"{name}: shape {new.shape}, stored {ref.shape}")
        elif ref.dtype.kind in "SO":
            if list(new) != list(ref):
                wrong.append(f"{name}: {list(new)} != {list(ref)}")
        else:
            scale = energy_scale if name in ENERGIES else max(float(np.abs(ref).max(initial=0.0)), 1e-300)
            err = float(np.abs(new - ref).max(initial=0.0))
            if err > TOL * scale:
                wrong.append(f"{name}: max |diff| = {err:.3e}, scale {scale:.3e}")
    return wrong


@pytest.mark.parametrize("kernels", [pytest.param("oracle", marks=pytest.mark.slow), "compiled"])
@pytest.mark.parametrize("path", make_regression.scenes(), ids=lambda p: p.stem)
def test_paper_scene_matches_regression_file(path, kernels, monkeypatch):
    """The compiled kernels with the default options, and the numpy oracle (with which the files
    were made, and the LU ordering of then), reproduce the stored numbers to :data:`TOL` relative,
    each dataset on its own scale, the energies on the largest energy's."""
    if kernels == "oracle":
        monkeypatch.setattr(Simulation, "problem_class", OracleProblem)
    assert mismatches(path, ORDERING[kernels]) == []
