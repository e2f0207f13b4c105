"""The O(n) static equilibrium of the initial tether (tridiagonal stiffness, bordered Newton step
by block elimination) against a dense reference written here, and its memory at 1e5 elements."""
import tracemalloc

import numpy as np
import pytest

from tts_petsc import initial
from oracle import element as el
from tts_petsc.physics.gravity import field_for
from scenes import make_scene

REMESH = {"standard_length": 1000.0, "max_length": 1650.0, "min_length": 490.0, "tolerance": 1e-3}
CLIMBER = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 9800.0}
#: Free CM with the orbital rate unknown (bordered system), a fixed main satellite, uniform gravity;
#: with and without a climber's lumped mass inside the tether.
CASES = {
    "orbit": dict(climbers=[]),
    "orbit_climber": dict(climbers=[CLIMBER], remesh=REMESH),
    "fixed_main": dict(climbers=[], main={"fixed": True}),
    "fixed_main_climber": dict(climbers=[CLIMBER], remesh=REMESH, main={"fixed": True}),
    "uniform": dict(climbers=[], gravity={"model": "uniform", "g": 9.81}),
    "uniform_climber": dict(climbers=[CLIMBER], remesh=REMESH, gravity={"model": "uniform", "g": 9.81}),
}


def dense_forces(scene, nodes, field, mass, r, omega):
    """Radial node forces and the dense n x n K = -df/dr, assembled from the element kernels."""
    uniform = scene.gravity.model == "uniform"
    axis, sign = (2, -1.0) if uniform else (0, 1.0)
    n = nodes.count
    X = np.zeros((n, 3))
    X[:, axis] = sign * r
    p = nodes.material
    q = np.concatenate([X[:-1], X[1:], p[:-1, None], p[1:, None]], axis=1)
    mu_l = scene.tether.linear_density
    g_el, H_el = el.elastic(scene.tether.axial_stiffness, q)
    _, g_g, H_g = el.gravity(mu_l, field, q, scene.gravity.quadrature)
    grad, hess = g_el + g_g, H_el + H_g
    dofs = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    f = -sign * mass * field.gradient(X)[:, axis]
    K = np.diag(mass * field.hessian(X)[:, axis, axis])
    for i in range(2):
        np.add.at(f, dofs[:, i], -sign * grad[:, 3 * i + axis])
        for j in range(2):
            np.add.at(K, (dofs[:, i], dofs[:, j]), hess[:, 3 * i + axis, 3 * j + axis])
    M = np.diag(mass)
    m_el = mu_l * np.diff(p)
    for i in range(2):
        for j in range(2):
            np.add.at(M, (dofs[:, i], dofs[:, j]), m_el * (2 if i == j else 1) / 6)
    if not uniform:
        f = f + omega ** 2 * (M @ r)
        K = K - omega ** 2 * M
    return f, K, M


def dense_equilibrium(scene, nodes, field, mass, iterations=12):
    """Newton with np.linalg.solve on the dense systems, from a uniformly stretched tether."""
    uniform = scene.gravity.model == "uniform"
    p = nodes.material
    R = scene.orbit.radius
    if uniform:
        omega = 0.0
    else:
        omega = np.sqrt(scene.orbit.mu / R ** 3)
    m_el = scene.tether.linear_density * np.diff(p)
    w = mass.copy()
    w[:-1] += m_el / 2
    w[1:] += m_el / 2
    w /= w.sum()
    stretched = p * (1.0 + 1e-4)
    if uniform:
        r = stretched
    else:
        r = R - stretched
        if not scene.main.fixed:
            r += R - w @ r            # CM on the orbit
    fixed_top = uniform or scene.main.fixed
    n = nodes.count
    for _ in range(iterations):
        f, K, M = dense_forces(scene, nodes, field, mass, r, omega)
        if fixed_top:
            r[1:] += np.linalg.solve(K[1:, 1:], f[1:])
        else:
            A = np.zeros((n + 1, n + 1))
            A[:n, :n] = -K
            A[:n, n] = 2 * omega * (M @ r)
            A[n, :n] = w
            delta = np.linalg.solve(A, -np.append(f, w @ r - R))
            r += delta[:n]
            omega += delta[n]
    return r, omega


def problem(case, n):
    scene = make_scene(tether={"elements": n}, **CASES[case])
    nodes = initial.build_nodes(scene)
    return scene, nodes, field_for(scene.gravity, scene.orbit), initial.node_masses(scene, nodes)


@pytest.mark.parametrize("n", [5, 12, 20])
@pytest.mark.parametrize("case", sorted(CASES))
def test_equilibrium_matches_dense_reference(case, n):
    scene, nodes, field, mass = problem(case, n)
    r, omega = initial.equilibrium_radii(scene, nodes, field, mass)
    r_ref, omega_ref = dense_equilibrium(scene, nodes, field, mass)
    np.testing.assert_allclose(r, r_ref, rtol=1e-12, atol=0)
    # omega to 1e-12: the equilibrium stops at force_tol (~1e-6 N against ~1e7 N of gravity and
    # centrifugal load), which fixes omega to ~4e-13 (seen here); the reference iterates on.
    np.testing.assert_allclose(omega, omega_ref, rtol=1e-12, atol=0)
    # The stretch (~1 m of 10 km) is the small quantity the solve determines.  The equilibrium
    # stops at the round-off floor of the node forces, where positions at the orbit radius are
    # known to a few ulps (up to 14 ulps of 6.6e6 m, 1.3e-8 m, seen here); the reference iterates on.
    top = r_ref[0]
    stretch, stretch_ref = np.abs(r - top) - nodes.material, np.abs(r_ref - top) - nodes.material
    assert np.abs(stretch - stretch_ref).max() <= 64 * np.spacing(np.abs(r_ref).max())
    assert np.abs(stretch_ref).max() > 0.1       # the tether is really stretched


def test_dense_reference_is_an_equilibrium():
    """The reference itself: forces at the round-off floor, CM on the orbit."""
    scene, nodes, field, mass = problem("orbit_climber", 12)
    r, omega = dense_equilibrium(scene, nodes, field, mass)
    f, _, _ = dense_forces(scene, nodes, field, mass, r, omega)
    assert np.abs(f).max() < 1e-6
    assert abs(initial.centre_of_mass_radius(scene, nodes, mass, r) - scene.orbit.radius) < 1e-8


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 8, 33, 100])
def test_tridiagonal_solve_matches_dense(n):
    rng = np.random.default_rng(n)
    lower, upper = rng.uniform(-1, 1, (2, n - 1))
    diag = 2.5 + rng.uniform(0, 1, n)
    T = np.diag(diag) + np.diag(lower, -1) + np.diag(upper, 1)
    b = rng.uniform(-1, 1, (n, 3))
    np.testing.assert_allclose(initial._tridiagonal_solve(lower, diag, upper, b), np.linalg.solve(T, b),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(initial._tridiagonal_solve(lower, diag, upper, b[:, 0]),
                               np.linalg.solve(T, b[:, 0]), rtol=1e-12, atol=1e-12)
    x = rng.uniform(-1, 1, n)
    np.testing.assert_allclose(initial._tridiagonal_product(lower, diag, upper, x), T @ x, rtol=1e-14, atol=1e-14)


def test_tridiagonal_solve_of_a_free_tether_stiffness():
    """The free tether's K is symmetric indefinite (radial translation has a small negative
    stiffness, about -3 omega^2 M) and ill-conditioned: the solve without pivoting is still
    backward stable, and as accurate as LU with pivoting (forward error ~ eps cond(K))."""
    scene, nodes, field, mass = problem("orbit", 64)
    r, omega = initial.equilibrium_radii(scene, nodes, field, mass)
    f, (lower, diag, upper) = initial._radial_forces(scene, nodes, field, mass, r, omega)
    K = np.diag(diag) + np.diag(lower, -1) + np.diag(upper, 1)
    eig = np.linalg.eigvalsh(K)
    assert eig[0] < 0 < eig[1]
    b = np.random.default_rng(1).uniform(-1, 1, nodes.count)
    x_ref = np.linalg.solve(K, b)
    x = initial._tridiagonal_solve(lower, diag, upper, b)
    norm = np.linalg.norm
    assert norm(K @ x - b) <= 1e-14 * norm(K, 2) * norm(x)
    assert norm(x - x_ref) <= 10 * np.finfo(float).eps * np.linalg.cond(K) * norm(x_ref)


@pytest.mark.parametrize("case", ["orbit_climber", "fixed_main_climber", "uniform_climber"])
def test_stretched_guess_is_the_load_below_each_midpoint(case):
    """The reverse cumulative sums against the definition: the load of every node and element
    midpoint below each element's midpoint."""
    scene, nodes, field, mass = problem(case, 9)
    omega = np.sqrt(scene.orbit.mu / scene.orbit.radius ** 3)
    p = nodes.material
    m_el = scene.tether.linear_density * np.diff(p)
    s_pts = np.concatenate([p, 0.5 * (p[:-1] + p[1:])])
    m_pts = np.concatenate([mass, m_el])
    if scene.gravity.model == "uniform":
        load = scene.gravity.g * m_pts
    else:
        s_cm = (m_pts @ s_pts) / m_pts.sum() if not scene.main.fixed else 0.0
        load = 3.0 * omega ** 2 * m_pts * (s_pts - s_cm)
    tension = np.array([load[s_pts > s].sum() for s in 0.5 * (p[:-1] + p[1:])])
    eps = np.clip(tension / scene.tether.axial_stiffness, 1e-9, 0.5)
    depth = np.concatenate([[0.0], np.cumsum(np.diff(p) * np.sqrt(1.0 + 2.0 * eps))])
    expected = depth if scene.gravity.model == "uniform" else 7e6 - depth
    np.testing.assert_allclose(initial._stretched_guess(scene, nodes, mass, 7e6, omega), expected,
                               rtol=1e-14, atol=1e-12 * scene.tether.length)


def test_tracemalloc_sees_numpy():
    """The memory bound below would pass vacuously if numpy's allocations were not traced."""
    tracemalloc.start()
    try:
        a = np.ones(10 ** 7)
        peak = tracemalloc.get_traced_memory()[1]
        del a
    finally:
        tracemalloc.stop()
    assert peak >= 8e7


@pytest.mark.parametrize("case", ["orbit", "uniform"])
def test_equilibrium_of_1e5_elements_stays_linear_in_memory(case):
    """1e5 elements: anything n x n would take 80 GB; the whole equilibrium (element kernels in
    blocks, tridiagonal solves) stays under 100 MB of numpy memory (an unblocked (n, 8, 8)
    Hessian alone takes 51 MB)."""
    n = 100_000
    scene, nodes, field, mass = problem(case, n)
    tracemalloc.start()
    try:
        r, omega = initial.equilibrium_radii(scene, nodes, field, mass)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100e6, f"{peak / 1e6:.0f} MB"
    assert len(r) == n + 1 and np.all(np.isfinite(r))
    if case == "orbit":
        assert abs(initial.centre_of_mass_radius(scene, nodes, mass, r) - scene.orbit.radius) < 1e-9
