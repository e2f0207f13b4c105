r"""Initial node list and state: a straight tether along the local vertical, in rigid rotation with
the orbit (paper Sec. III.A: alpha = d alpha/dt = 0), either unstretched or at the static
equilibrium of the frame rotating with the orbit.

Geometry at t = 0 (central gravity): the CM (or a fixed main satellite) on the inertial x axis at
the orbit radius R, the orbit normal along +z, the main satellite on top (largest radius, p = 0)
and the sub satellite below (p = L).  Under uniform gravity the tether hangs along -z from the
main satellite at the origin.

Static equilibrium: the radial node positions r_k and the orbital rate omega solve
``-dU/dr_k + omega^2 (M r + m r)_k = 0`` (tether strain, exact gravity of every element by
quadrature and of the lumped masses, centrifugal load with the consistent mass matrix) together
with ``r_CM = R``; with a fixed main satellite r_0 = R and omega = sqrt(mu/R^3) (Kepler) instead.
Climbers are already moving: a moving node's velocity is the rigid-rotation velocity plus w
along the tether.
"""
from __future__ import annotations

import numpy as np

from .layout import CLIMBER, MAIN, NORMAL, SUB, NodeList, DOFS_PER_NODE
from .physics import element as el
from .physics.gravity import field_for
from .physics.profiles import climber_path
from .scene import SceneError


class MeshError(SceneError):
    """The scene cannot be discretised as asked."""


def build_nodes(scene):
    """Node list for ``tether.elements`` elements with one moving node per climber.

    With ``[remesh]``: normal nodes on a uniform grid of ``tether.elements`` elements, each climber
    inserted as an extra moving node (replacing a grid node it coincides with).  Without it the mesh
    is fixed: each climber replaces the nearest interior grid node, and no normal node may lie on a
    climber's path.
    """
    L, n = scene.tether.length, scene.tether.elements
    q = len(scene.climbers)
    if scene.remesh is not None:
        p = list(np.linspace(0.0, L, n + 1))
        kind = [MAIN] + [NORMAL] * (n - 1) + [SUB]
        climber = [-1] * (n + 1)
        for j, c in enumerate(scene.climbers):
            hit = [i for i in range(1, n) if abs(p[i] - c.start) < 1e-9 * L and kind[i] == NORMAL]
            if hit:
                kind[hit[0]], climber[hit[0]] = CLIMBER, j
            else:
                p.append(c.start)
                kind.append(CLIMBER)
                climber.append(j)
        order = np.argsort(p, kind="stable")
        return NodeList(material=np.asarray(p)[order], kind=np.asarray(kind)[order],
                        climber=np.asarray(climber)[order])
    if n < q + 1:
        raise MeshError(f"tether.elements = {n}: {q} climber(s) need at least {q + 1} elements",
                        key="tether.elements")
    p = np.linspace(0.0, L, n + 1)
    kind = np.full(n + 1, NORMAL)
    kind[0], kind[-1] = MAIN, SUB
    climber = np.full(n + 1, -1)
    free = list(range(1, n))
    for j, c in enumerate(scene.climbers):
        k = min(free, key=lambda i: abs(p[i] - c.start))
        free.remove(k)
        p[k], kind[k], climber[k] = c.start, CLIMBER, j
    order = np.argsort(p, kind="stable")
    p, kind, climber = p[order], kind[order], climber[order]
    for j, c in enumerate(scene.climbers):
        lo, hi = sorted((c.start, c.end))
        blocking = [pk for pk, kk in zip(p, kind) if kk == NORMAL and lo <= pk <= hi]
        if blocking:
            raise MeshError(
                f"climbers[{j}] path [{lo:g}, {hi:g}] m crosses a normal node at p = {blocking[0]:g} m: "
                f"this fixed mesh cannot divide or merge elements; use tether.elements = {q + 1}",
                key=f"climbers[{j}]")
        if c.end <= 0.0 or c.end >= L:
            raise MeshError(f"climbers[{j}].distance = {c.distance:g}: the path ends on a satellite "
                            f"node (p = {c.end:g}); stop short of it", key=f"climbers[{j}].distance")
    return NodeList(material=p, kind=kind, climber=climber)


def node_masses(scene, nodes):
    """Lumped mass at each node (satellites, climbers), kg."""
    m = np.zeros(nodes.count)
    m[nodes.kind == MAIN] = scene.main.mass or 0.0       # None: a prescribed body's mass is moot
    m[nodes.kind == SUB] = scene.sub.mass or 0.0
    for i in np.flatnonzero(nodes.kind == CLIMBER):
        m[i] = scene.climbers[nodes.climber[i]].mass
    return m


def _line_state(scene, nodes, s):
    """Element arrays q for nodes at distances s below the top along the local vertical."""
    X = _positions(scene, s)
    q = np.concatenate([X[:-1], X[1:], nodes.material[:-1, None], nodes.material[1:, None]], axis=1)
    return X, q


def _positions(scene, r):
    """Positions of nodes at radii r on the x axis (central) or depths r below the origin (uniform)."""
    X = np.zeros((len(r), 3))
    if scene.gravity.model == "uniform":
        X[:, 2] = -r
    else:
        X[:, 0] = r
    return X


def _radial_forces(scene, nodes, field, mass, r, omega):
    """Net outward radial force on every node (central), or upward force (uniform), N."""
    X, q = _line_state(scene, nodes, r)
    mu_l, EA = scene.tether.linear_density, scene.tether.axial_stiffness
    g_el, H_el = el.elastic(EA, q)
    _, g_g, H_g = el.gravity(mu_l, field, q, scene.gravity.quadrature)
    axis = 2 if scene.gravity.model == "uniform" else 0
    sign = -1.0 if scene.gravity.model == "uniform" else 1.0     # r grows downward under uniform g
    n = nodes.count
    f = np.zeros(n)
    K = np.zeros((n, n))
    grad = g_el + g_g
    hess = H_el + H_g
    ia, ib = np.arange(n - 1), np.arange(1, n)
    np.add.at(f, ia, -grad[:, axis] * sign)
    np.add.at(f, ib, -grad[:, 3 + axis] * sign)
    for (ri, ci), (a_, b_) in {(0, 0): (axis, axis), (0, 1): (axis, 3 + axis),
                               (1, 0): (3 + axis, axis), (1, 1): (3 + axis, 3 + axis)}.items():
        rows = ia if ri == 0 else ib
        cols = ia if ci == 0 else ib
        np.add.at(K, (rows, cols), hess[:, a_, b_])
    f -= mass * field.gradient(X)[:, axis] * sign
    K += np.diag(mass * field.hessian(X)[:, axis, axis])
    if scene.gravity.model != "uniform":
        l = np.diff(nodes.material)
        Mt = np.zeros((n, n))
        np.add.at(Mt, (ia, ia), mu_l * l / 3)
        np.add.at(Mt, (ib, ib), mu_l * l / 3)
        np.add.at(Mt, (ia, ib), mu_l * l / 6)
        np.add.at(Mt, (ib, ia), mu_l * l / 6)
        Mtot = Mt + np.diag(mass)
        f += omega ** 2 * (Mtot @ r)
        K -= omega ** 2 * Mtot          # K is d(-f)/dr
    return f, K


def centre_of_mass_radius(scene, nodes, mass, r):
    mu_l = scene.tether.linear_density
    l = np.diff(nodes.material)
    m_el = mu_l * l
    return (mass @ r + m_el @ (0.5 * (r[:-1] + r[1:]))) / (mass.sum() + m_el.sum())


def equilibrium_radii(scene, nodes, field, mass, tol=1e-10, max_iter=50):
    """Radii (or depths) of the nodes and the orbital rate at static equilibrium (module doc)."""
    L = scene.tether.length
    R, mu = scene.orbit.radius, scene.orbit.mu
    uniform = scene.gravity.model == "uniform"
    fixed_top = scene.main.fixed or uniform
    p = nodes.material
    if uniform:
        omega, top = 0.0, 0.0
    else:
        omega = np.sqrt(mu / R ** 3)
        M = mass.sum() + scene.tether.linear_density * L
        top = R if fixed_top else R + (mass @ p + scene.tether.linear_density * L * L / 2) / M
    r = _stretched_guess(scene, nodes, mass, top, omega)
    n = nodes.count
    # Round-off floor of the node forces: positions ~R carry an ulp of R * 2.2e-16, which strains
    # the shortest element by ulp / l_min.
    floor = 10.0 * scene.tether.axial_stiffness * 2.2e-16 * max(R, L) / np.diff(p).min()
    force_tol = max(tol * 10 * mass.max(), floor)
    for _ in range(max_iter):
        f, K = _radial_forces(scene, nodes, field, mass, r, omega)
        if not np.all(np.diff(r) * (1 if uniform else -1) > 0):
            raise RuntimeError("static equilibrium of the initial tether: nodes out of order")
        if fixed_top:
            fr = f[1:]
            if np.abs(fr).max() <= force_tol:
                break
            dr = np.linalg.solve(K[1:, 1:], fr)
            r[1:] += dr
        else:
            res = np.concatenate([f, [centre_of_mass_radius(scene, nodes, mass, r) - R]])
            if np.abs(res[:-1]).max() <= force_tol and abs(res[-1]) < 1e-9:
                break
            A = np.zeros((n + 1, n + 1))
            A[:n, :n] = -K
            Mt_r = (f - _radial_forces(scene, nodes, field, mass, r, 0.0)[0]) / omega ** 2
            A[:n, n] = 2 * omega * Mt_r
            l = np.diff(p)
            m_el = scene.tether.linear_density * l
            w_cm = mass.copy()
            w_cm[:-1] += 0.5 * m_el
            w_cm[1:] += 0.5 * m_el
            A[n, :n] = w_cm / w_cm.sum()
            delta = np.linalg.solve(A, -res)
            r += delta[:n]
            omega += delta[n]
    else:
        raise RuntimeError("static equilibrium of the initial tether did not converge")
    return r, omega


def _stretched_guess(scene, nodes, mass, top, omega):
    """Radii (depths) of a tether stretched by the tension of the linearised load: the
    gravity-gradient 3 omega^2 z load about the CM (orbit) or the weight below (uniform g)."""
    p = nodes.material
    l = np.diff(p)
    m_el = scene.tether.linear_density * l
    EA = scene.tether.axial_stiffness
    # Lumped masses at nodes and element midpoints, at unstretched positions.
    s_pts = np.concatenate([p, 0.5 * (p[:-1] + p[1:])])
    m_pts = np.concatenate([mass, m_el])
    if scene.gravity.model == "uniform":
        load = scene.gravity.g * m_pts
    else:
        s_cm = (m_pts @ s_pts) / m_pts.sum() if not scene.main.fixed else 0.0
        load = 3.0 * omega ** 2 * m_pts * (s_pts - s_cm)
    mid = 0.5 * (p[:-1] + p[1:])
    tension = np.array([load[s_pts > s].sum() for s in mid])
    eps = np.clip(tension / EA, 1e-9, 0.5)
    depth = np.concatenate([[0.0], np.cumsum(l * np.sqrt(1.0 + 2.0 * eps))])
    return depth if scene.gravity.model == "uniform" else top - depth


def _rotation(axis, angle):
    axis = np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


class CircularMotion:
    """Prescribed body on a circular orbit about +z: X(t) = Rz(omega t) X0."""

    def __init__(self, X0, omega):
        self.X0, self.omega = np.asarray(X0, float), float(omega)

    def __call__(self, t):
        X = _rotation([0, 0, 1], self.omega * t) @ self.X0
        return X, self.omega * np.cross([0.0, 0.0, 1.0], X)


def initial_state(scene, nodes):
    """Node-ordered (n_nodes, 9) initial state, node masses, prescribed motions and omega."""
    field = field_for(scene.gravity, scene.orbit)
    mass = node_masses(scene, nodes)
    uniform = scene.gravity.model == "uniform"
    if scene.initial.state == "equilibrium":
        r, omega = equilibrium_radii(scene, nodes, field, mass)
    else:
        p = nodes.material
        if uniform:
            r, omega = p.copy(), 0.0
        else:
            R = scene.orbit.radius
            M = mass.sum() + scene.tether.mass
            top = R if scene.main.fixed else R + (mass @ p + scene.tether.linear_density * scene.tether.length ** 2 / 2) / M
            r, omega = top - p, np.sqrt(scene.orbit.mu / R ** 3)
    X = _positions(scene, r)
    # Rigid tilt about the pivot (fixed main satellite, or the CM) for libration tests.
    if scene.initial.pitch_deg or scene.initial.roll_deg:
        if scene.main.fixed or uniform:
            pivot = X[0].copy()
        else:
            pivot = _positions(scene, np.array([centre_of_mass_radius(scene, nodes, mass, r)]))[0]
        Rot = _rotation([0, 1, 0], np.radians(scene.initial.roll_deg)) @ \
            _rotation([0, 0, 1], -np.radians(scene.initial.pitch_deg))
        X = pivot + (X - pivot) @ Rot.T
    state = np.zeros((nodes.count, DOFS_PER_NODE))
    state[:, 0:3] = X
    state[:, 3:6] = omega * np.cross([0.0, 0.0, 1.0], X)
    state[:, 6] = nodes.material
    for i in np.flatnonzero(nodes.kind == CLIMBER):
        _, w, _ = climber_path(scene.climbers[nodes.climber[i]], 0.0)
        tangent = (X[i + 1] - X[i - 1]) / (nodes.material[i + 1] - nodes.material[i - 1])
        state[i, 7] = w
        state[i, 3:6] += w * tangent
    prescribed = {}
    for body, node in ((scene.main, 0), (scene.sub, nodes.count - 1)):
        if body.fixed:
            prescribed[node] = CircularMotion(X[node], omega)
    return state, mass, prescribed, omega, field
