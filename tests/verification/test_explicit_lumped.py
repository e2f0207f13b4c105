r"""The lumped-mass model and its explicit symplectic steps (tts_petsc/explicit) against closed forms
and conservation laws.

* Mode frequencies of a taut string (fixed at both ends: transverse and axial; fixed-free with a
  tip mass: axial, beta L tan(beta L) = mu L / M), from the chain's stiffness (finite differences
  of the compiled force pass) with the lumped masses and, for comparison, with the consistent
  element mass of the implicit model (tts_petsc.physics.kernels.inertia.mass_matrix): both
  converge to the closed form at second order in the element count, lumped from below and
  consistent from above (their mean is fourth order).
* Energy: the Jacobi integral of a free tether librating in central gravity stays within a bound
  over 1e6 steps (no drift: the error of the last tenth is no larger than the largest before);
  the swinging tether's too, over its slack and snaps.
* ``time.dt`` above the stable step: sub-stepped to the limit, the output exactly at its time;
  a run needing more steps than the cap is refused naming the stable step.
* A slack-snap: a tether released slack falls, snaps taut and keeps its energy to a bounded error
  (with damping the energy only decreases).
"""
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq

from tts_petsc.explicit import LumpedChain, StableStepError, stable_step
from tts_petsc.explicit.chain import SAFETY
from tts_petsc.explicit.kernels import force_pass
from tts_petsc.physics.gravity import CentralGravity, UniformGravity, packed
from tts_petsc.physics.kernels.element import element_params
from tts_petsc.physics.kernels.inertia import mass_matrix

MU_L, EA, L, G, MU_EARTH = 2.88e-3, 1.44e5, 1000.0, 9.81, 3.986004418e14


def uniform_params(strain="engineering", g=G, eta=0.0):
    return element_params(MU_L, EA, eta, 2, packed(UniformGravity(), (g,)), strain=strain)


def chain_line(N, stretch, axis, params, point_mass=None, fixed=(0,)):
    """N elements of material length L / N along ``axis`` from the origin, stretched uniformly."""
    x = np.zeros((N + 1, 3))
    x[:, axis] = np.linspace(0.0, L * stretch, N + 1) * (1 if axis != 2 else -1)
    pm = np.zeros(N + 1) if point_mass is None else point_mass
    fix = np.zeros(N + 1, bool)
    fix[list(fixed)] = True
    cells = np.c_[np.arange(N), np.arange(1, N + 1)]
    return LumpedChain(x, np.zeros_like(x), cells, np.full(N, L / N), pm, fix, params)


def stiffness(chain, component, h=1e-4):
    """K = -dF/dx of one displacement component over the free nodes (central differences)."""
    free = np.flatnonzero(chain.fixed == 0)
    acc = np.empty_like(chain.x)
    K = np.empty((len(free), len(free)))
    for j, node in enumerate(free):
        cols = []
        for s in (1.0, -1.0):
            x = chain.x.copy()
            x[node, component] += s * h
            force_pass(x, chain.u, chain.cells, chain.l0, chain.mass, chain.fixed, chain.params, acc)
            cols.append(acc[free, component] * chain.mass[free])
        K[:, j] = -(cols[0] - cols[1]) / (2 * h)
    return 0.5 * (K + K.T), free


def consistent_mass(chain, free):
    """The implicit model's element mass (its x-x blocks, one component) assembled on the chain."""
    n = len(chain.x)
    M = np.zeros((n, n))
    Me = np.zeros((1, 8, 8))
    for k, (a, b) in enumerate(chain.cells):
        qk = tuple(chain.x[a]) + tuple(chain.x[b]) + (0.0, float(chain.l0[k]))
        mass_matrix(MU_L, qk, Me, 0)
        M[np.ix_([a, b], [a, b])] += Me[0][np.ix_([0, 3], [0, 3])]
    shares = 0.5 * MU_L * np.bincount(chain.cells.ravel(), weights=np.repeat(chain.l0, 2), minlength=n)
    M[np.diag_indices(n)] += chain.mass - shares                           # the point masses
    return M[np.ix_(free, free)]


def first_frequency(chain, component, consistent=False):
    K, free = stiffness(chain, component)
    M = consistent_mass(chain, free) if consistent else np.diag(chain.mass[free])
    return math.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)[0])


@pytest.mark.parametrize("law", ["engineering", "green"])
@pytest.mark.parametrize("kind", ["transverse", "axial"])
def test_taut_string_modes_converge_second_order(law, kind):
    eps = 0.01                                                   # engineering pre-strain
    if law == "engineering":
        S = EA * eps / (1 + eps) if kind == "transverse" else EA
    else:
        eg = ((1 + eps) ** 2 - 1) / 2
        S = EA * eg if kind == "transverse" else EA * (1 + 3 * eg)
    exact = math.pi / L * math.sqrt(S / MU_L)
    component = 1 if kind == "transverse" else 0
    errors = {}
    for consistent in (False, True):
        errors[consistent] = []
        for N in (8, 16, 32):
            chain = chain_line(N, 1 + eps, 0, uniform_params(law, g=0.0), fixed=(0, N))
            errors[consistent].append(first_frequency(chain, component, consistent) / exact - 1)
    lumped, cons = np.array(errors[False]), np.array(errors[True])
    assert (lumped < 0).all() and (cons > 0).all()
    for e in (lumped, cons):
        ratios = e[:-1] / e[1:]
        assert np.all((ratios > 3.8) & (ratios < 4.2)), ratios
    assert abs(lumped[-1]) < 2e-3


def test_axial_modes_with_tip_mass_converge_second_order():
    M = 10.0
    c = math.sqrt(EA / MU_L)
    bl = brentq(lambda z: z * math.tan(z) - MU_L * L / M, 1e-9, math.pi / 2 - 1e-9)
    exact = bl / L * c
    errors = []
    for N in (8, 16, 32):
        pm = np.zeros(N + 1)
        pm[-1] = M
        chain = chain_line(N, 1.001, 2, uniform_params(), point_mass=pm)
        errors.append(first_frequency(chain, 2) / exact - 1)
    e = np.array(errors)
    ratios = e[:-1] / e[1:]
    assert np.all((ratios > 3.7) & (ratios < 4.3)), (e, ratios)
    assert abs(e[-1]) < 1e-4


def librating(N=20):
    """A free 1 km tether (100 kg and 10 kg end masses) in central gravity at 7000 km, at rest in
    the orbital frame, tilted 0.3 rad from the local vertical, stretched to about its tension."""
    R = 7.0e6
    omega = math.sqrt(MU_EARTH / R ** 3)
    p = element_params(MU_L, EA, 0.0, 2, packed(CentralGravity(), (MU_EARTH, R)), frame_origin=(R, 0, 0),
                       omega=(0, 0, omega))
    stretch = 1 + 3 * omega ** 2 * L * 10.0 / EA
    s = np.linspace(0, L * stretch, N + 1)
    x = np.c_[-s * math.cos(0.3), s * math.sin(0.3), np.zeros(N + 1)]
    pm = np.zeros(N + 1)
    pm[[0, -1]] = (100.0, 10.0)
    cells = np.c_[np.arange(N), np.arange(1, N + 1)]
    return LumpedChain(x, np.zeros_like(x), cells, np.full(N, L / N), pm, np.zeros(N + 1, bool), p), omega


def energy_history(chain, steps, outputs):
    """|E - E0| (J) and the kinetic energy (J) at each of ``outputs`` outputs over ``steps`` steps."""
    e0 = chain.energy()
    dt = chain.stable_step() * steps / outputs
    errors, kinetic = [], []
    for _ in range(outputs):
        chain.advance(dt)
        errors.append(chain.energy() - e0)
        kinetic.append(chain.energies()[0])
    return np.abs(np.array(errors)), np.array(kinetic), chain


@pytest.mark.parametrize("steps, t_min", [(10 ** 5, 0.0), pytest.param(10 ** 6, 1500.0, marks=pytest.mark.slow)])
def test_libration_energy_bounded(steps, t_min):
    """The Jacobi integral's error stays at round-off's random walk (~1e-6 J, of gravity and
    centrifugal terms of 5.6e5 J): below 1e-4 of the kinetic energy the libration reaches, and the
    last tenth of the run no worse than three times the first tenth."""
    chain, omega = librating()
    errors, kinetic, chain = energy_history(chain, steps, 200)
    assert steps <= chain.steps < 1.01 * steps                              # Green: the limit follows the strain
    assert kinetic.max() > 0.1                                               # it librates
    assert errors.max() < 1e-4 * kinetic.max()
    assert errors[-20:].max() <= 3 * max(errors[:20].max(), 1e-12 * kinetic.max())
    assert chain.t > t_min


def swinging(N=20, strain="engineering", eta=0.0):
    """The swinging tether: 1 km, fixed top, 10 kg end mass, released straight and horizontal."""
    pm = np.zeros(N + 1)
    pm[-1] = 10.0
    return chain_line(N, 1.0, 0, uniform_params(strain, eta=eta), point_mass=pm)


@pytest.mark.parametrize("strain", ["engineering", "green"])
def test_swinging_tether_energy_bounded(strain):
    chain = swinging(strain=strain)
    e0 = chain.energy()
    errors, drop, depth = [], [], []
    for _ in range(300):
        chain.advance(0.1)
        errors.append(abs(chain.energy() - e0))
        drop.append(-chain.energies()[2])
        depth.append(-chain.x[-1, 2])
    assert max(depth) > 900.0                                     # it swung down
    assert max(errors) < 1e-3 * max(drop)


def test_dt_above_stable_step_is_substepped_on_the_grid():
    chain = swinging()
    h = chain.stable_step()
    assert h == pytest.approx(SAFETY * (L / 20) / math.sqrt(EA / MU_L), rel=1e-12)
    n = chain.advance(0.1)
    assert n == math.ceil(0.1 / h) and 0.1 / n <= h
    assert chain.t == 0.1
    fine = swinging()
    for _ in range(10):
        fine.advance(0.01)
    assert np.abs(fine.x - chain.x).max() < 1e-3


def test_stable_step_without_climbers_is_the_chains_own_lengths_and_masses():
    """Computed once for a chain whose lengths and masses do not change (engineering law, no
    climbers), and again for new ones."""
    chain = swinging()
    h = chain.stable_step()
    for _ in range(3):
        chain.advance(0.1)
    assert chain.stable_step() == h and chain.substeps(0.1)[1] == 0.1 / math.ceil(0.1 / h * (1 - 1e-9))
    chain.l0 = chain.l0 / 2                          # twice the stiffness, the same masses
    assert chain.stable_step() == pytest.approx(h / math.sqrt(2), rel=1e-12)


def test_run_needing_too_many_steps_is_refused():
    chain, _ = librating()
    chain.max_steps = 10 ** 5
    with pytest.raises(StableStepError, match=r"stable step is .* s .*tether.mass = \"consistent\""):
        chain.check_budget(60000.0, 1.0)
    chain.check_budget(100.0, 1.0)


def test_end_mass_raises_the_stable_step():
    """The Gershgorin bound sees the end mass: a node of mass M >> rho A l0 bounds nothing."""
    chain = swinging()
    free = chain.fixed == 0
    bound = stable_step(chain.cells, chain.l0, chain.mass, chain.fixed, chain.params)
    assert bound == pytest.approx((L / 20) / math.sqrt(EA / MU_L), rel=1e-12)
    short = chain.l0.copy()
    cells = chain.cells
    heavy = chain.mass.copy()
    heavy[1:] = 1e3
    assert stable_step(cells, short, heavy, chain.fixed, chain.params) > 10 * bound
    assert free.sum() == 20


def slack_snap(eta, safety, seconds=60.0):
    """A 1 km tether with a 10 kg end mass hanging slack from its fixed top (its nodes at 80 % of
    their material spacing), at rest: it falls 200 m, snaps taut, rebounds, and snaps again.
    Returns |E - E0| (J) at every output, the largest strain energy (J), the chain."""
    pm = np.zeros(21)
    pm[-1] = 10.0
    chain = chain_line(20, 0.8, 2, uniform_params(eta=eta), point_mass=pm)
    chain.safety = safety
    e0 = chain.energy()
    energies, strain = [], []
    for _ in range(int(round(seconds / 0.1))):
        chain.advance(0.1)
        energies.append(chain.energy() - e0)
        strain.append(chain.energies()[1])
    return np.array(energies), max(strain), chain


RELEASED = MU_L * L * G * 0.2 * L / 2 + 10.0 * G * 0.2 * L                  # J, the fall to taut


def test_slack_snap_energy_error_bounded_and_convergent():
    """Six snaps in 60 s: every state finite, the energy error below 15 % of the energy one fall
    releases at the default step and below 1 % at half of it (the error of a snap falls ~h^3)."""
    errors = {}
    for safety in (SAFETY, SAFETY / 2):
        energies, strain, chain = slack_snap(0.0, safety)
        assert np.isfinite(chain.x).all() and strain > 0.1 * RELEASED      # it snapped
        errors[safety] = np.abs(energies).max()
    assert errors[SAFETY] < 0.15 * RELEASED
    assert errors[SAFETY / 2] < 0.01 * RELEASED
    assert errors[SAFETY / 2] < errors[SAFETY] / 4


def test_slack_snap_with_damping_only_loses_energy():
    energies, strain, chain = slack_snap(0.01, SAFETY, seconds=20.0)
    assert np.isfinite(chain.x).all() and strain > 0.1 * RELEASED
    assert np.all(np.diff(energies) < 1e-6 * RELEASED) and energies[-1] < -0.1 * RELEASED
