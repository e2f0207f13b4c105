"""The compiled lumped force pass (tts_petsc/explicit/kernels.py) against the numpy oracle
(tests/oracle/lumped.py) at round-off level, on random states with taut and slack elements."""
import numpy as np
import pytest

from tests.oracle import lumped as oracle
from tts_petsc.explicit.kernels import force_pass, lumped_masses
from tts_petsc.physics.gravity import CentralGravity, UniformGravity, packed
from tts_petsc.physics.kernels.element import element_params

MU = 3.986004418e14


@pytest.mark.parametrize("law", ["green", "engineering"])
@pytest.mark.parametrize("gravity", ["uniform", "central"])
@pytest.mark.parametrize("eta", [0.0, 0.05])
def test_force_pass_matches_oracle(law, gravity, eta):
    rng = np.random.default_rng(7)
    n, mu_l, EA = 12, 2.88e-3, 1.44e5
    l0 = rng.uniform(20.0, 80.0, n - 1)
    dirs = rng.normal(size=(n - 1, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    stretch = rng.uniform(0.97, 1.02, n - 1)              # some slack, some taut
    x = np.vstack([np.zeros(3), np.cumsum((l0 * stretch)[:, None] * dirs, axis=0)])
    u = rng.normal(size=(n, 3))
    cells = np.c_[np.arange(n - 1), np.arange(1, n)].astype(np.int64)
    pm = np.zeros(n)
    pm[[0, -1]] = (500.0, 10.0)
    fixed = np.zeros(n, np.int8)
    fixed[0] = 1
    if gravity == "uniform":
        origin, field, kw = np.zeros(3), packed(UniformGravity(), (9.81,)), {}
    else:
        origin, field, kw = np.array([6.9e6, 0.0, 0.0]), packed(CentralGravity(), (MU, 6.9e6)), {"mu": MU}
    p = element_params(mu_l, EA, eta, 2, field, frame_origin=origin, strain=law)
    mass = np.empty(n)
    lumped_masses(n, cells, l0, mu_l, pm, mass)
    np.testing.assert_allclose(mass, oracle.lumped_masses(n, cells, l0, mu_l, pm), rtol=1e-14)
    acc = np.empty((n, 3))
    force_pass(x, u, cells, l0, mass, fixed, p, acc)
    want = oracle.accelerations(x, u, cells, l0, mass, fixed, EA, eta, law, origin, gravity, **kw)
    scale = np.abs(want).max()
    assert np.abs(acc - want).max() <= 1e-12 * scale
    assert (stretch < 1).any() and (stretch > 1).any()
