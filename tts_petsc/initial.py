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
with ``r_CM = R``; with a fixed main satellite r_0 = R and omega the circular rate of the model
(:meth:`~tts_petsc.physics.gravity.GravityModel.circular_rate`: Kepler's sqrt(mu/R^3), or under
J2 sqrt(mu/R^3 (1 + 3/2 J2 (R_E/R)^2))) instead.  The tether starts on the inertial x axis, which
under J2 is the ascending node, on the equator: the field's force is radial there, so the same
radial equilibrium holds at any inclination (exact at t = 0; :class:`~tts_petsc.physics.gravity.J2Gravity`).
Newton's method on it costs O(n) time and memory: each element couples only its two nodes, so
the stiffness K = -df/dr and the mass matrix are tridiagonal (three diagonals), the fixed-top step
is one tridiagonal solve, and the step with omega unknown (K bordered by the column df/domega and
the CM row) is two tridiagonal solves and a scalar Schur complement.
Climbers are already moving: a moving node's velocity is the rigid-rotation velocity plus w
along the tether.
"""
from __future__ import annotations

import numpy as np

from .layout import CLIMBER, DOFS_PER_NODE, MAIN, NORMAL, P_DOF, SUB, V_DOFS, W_DOF, X_DOFS, NodeList
from .physics.gravity import field_for, model_for
from .physics.kernels.element import element_params, static_terms_into
from .physics.kernels.inertia import mass_unit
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
    p = np.linspace(0.0, L, n + 1)
    kind = np.full(n + 1, NORMAL)
    kind[0], kind[-1] = MAIN, SUB
    climber = np.full(n + 1, -1)
    if scene.remesh is not None:
        inserted = []                   # climbers on no grid node: (start, climber index)
        for j, c in enumerate(scene.climbers):
            hit = 1 + np.flatnonzero((np.abs(p[1:n] - c.start) < 1e-9 * L) & (kind[1:n] == NORMAL))
            if len(hit):
                kind[hit[0]], climber[hit[0]] = CLIMBER, j
            else:
                inserted.append((c.start, j))
        p = np.concatenate([p, [start for start, _ in inserted]])
        kind = np.concatenate([kind, np.full(len(inserted), CLIMBER)])
        climber = np.concatenate([climber, np.array([j for _, j in inserted], dtype=climber.dtype)])
        order = np.argsort(p, kind="stable")
        return NodeList(material=p[order], kind=kind[order], climber=climber[order])
    if n < q + 1:
        raise MeshError(f"tether.elements = {n}: {q} climber(s) need at least {q + 1} elements",
                        key="tether.elements")
    taken = np.zeros(n + 1, dtype=bool)
    taken[[0, n]] = True                # the satellites' nodes
    for j, c in enumerate(scene.climbers):
        k = int(np.argmin(np.where(taken, np.inf, np.abs(p - c.start))))     # first of the nearest
        taken[k] = True
        p[k], kind[k], climber[k] = c.start, CLIMBER, j
    order = np.argsort(p, kind="stable")
    p, kind, climber = p[order], kind[order], climber[order]
    for j, c in enumerate(scene.climbers):
        lo, hi = sorted((c.start, c.end))
        blocking = p[(kind == NORMAL) & (lo <= p) & (p <= hi)]
        if len(blocking):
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
    model = model_for(scene.gravity.model)
    X = np.zeros((len(r), 3))
    X[:, model.line_axis] = model.line_sign * r
    return X


#: Elements per call of the element kernels in :func:`_radial_forces`: their (elements, 8, 8)
#: Hessians then take a few MB whatever the element count.
_ELEMENT_BLOCK = 8192


def _radial_forces(scene, nodes, field, mass, r, omega):
    """Net outward radial force on every node (central), or upward force (uniform), N, and its
    derivative ``K = -df/dr`` (N/m) as the three diagonals ``(lower, diag, upper)`` of a
    tridiagonal matrix (each element couples its two nodes; see :func:`_tridiagonal_solve`)."""
    X, q = _line_state(scene, nodes, r)
    mu_l, EA = scene.tether.linear_density, scene.tether.axial_stiffness
    model = model_for(scene.gravity.model)
    a = model.line_axis                                            # radial dof of node a
    b = 3 + a                                                      # ... and of node b
    sign = model.line_sign                                         # r grows downward under uniform g
    n = nodes.count
    grad_a, grad_b, H_aa, H_bb, H_ab, H_ba = np.empty((6, n - 1))
    params = element_params(mu_l, EA, 0.0, scene.gravity.quadrature, field.params, strain=scene.tether.strain)
    block = min(n - 1, _ELEMENT_BLOCK)
    g, H, H4 = np.empty((block, 8)), np.empty((block, 8, 8)), np.empty((4, 4))
    for start in range(0, n - 1, _ELEMENT_BLOCK):
        blk = slice(start, start + _ELEMENT_BLOCK)
        m = len(q[blk])
        static_terms_into(np.ascontiguousarray(q[blk]), params, g[:m], H[:m], H4)   # elastic + gravity
        grad_a[blk], grad_b[blk] = g[:m, a], g[:m, b]
        H_aa[blk], H_bb[blk], H_ab[blk], H_ba[blk] = H[:m, a, a], H[:m, b, b], H[:m, a, b], H[:m, b, a]
    f = np.zeros(n)
    f[:-1] -= grad_a * sign
    f[1:] -= grad_b * sign
    diag = np.zeros(n)
    diag[:-1] += H_aa
    diag[1:] += H_bb
    lower, upper = H_ba, H_ab
    f -= mass * field.gradient(X)[:, a] * sign
    diag += mass * field.hessian(X)[:, a, a]
    if model.orbiting:
        M_lower, M_diag, M_upper = _consistent_mass(scene, nodes, mass)
        w2 = omega ** 2
        f += w2 * _tridiagonal_product(M_lower, M_diag, M_upper, r)
        lower, diag, upper = lower - w2 * M_lower, diag - w2 * M_diag, upper - w2 * M_upper
    return f, (lower, diag, upper)


def _consistent_mass(scene, nodes, mass):
    """The radial block of the consistent mass matrix of the tether (the element's translational
    blocks, :func:`~tts_petsc.physics.kernels.inertia.mass_unit`) plus the lumped node masses, as
    three diagonals (kg)."""
    c = mass_unit(scene.tether.linear_density, np.diff(nodes.material))
    diag = mass.copy()
    diag[:-1] += 2.0 * c
    diag[1:] += 2.0 * c
    return c, diag, c


def _tridiagonal_product(lower, diag, upper, x):
    """``T @ x`` for the tridiagonal T of :func:`_tridiagonal_solve`."""
    y = diag * x
    y[1:] += lower * x[:-1]
    y[:-1] += upper * x[1:]
    return y


def _tridiagonal_solve(lower, diag, upper, rhs):
    """Solve ``T x = rhs`` for the tridiagonal T with ``T[i, i] = diag[i]``,
    ``T[i + 1, i] = lower[i]``, ``T[i, i + 1] = upper[i]``; rhs (n,) or (n, k).

    Odd-even (cyclic) reduction, vectorised: each level eliminates the odd-numbered unknowns,
    which couple only to their even neighbours, and halves the system (log2 n levels, O(n) work
    and memory).  This is Gaussian elimination without pivoting on a symmetrically permuted T,
    as stable as Thomas' algorithm: fine for the symmetric stiffness matrices here.  The pivots
    before the last are stiffnesses of sub-chains held at their ends, positive for a taut tether;
    only the last can be negative (the free tether's radial translation, about -3 omega^2 M).
    """
    b = np.asarray(diag, dtype=float)
    n = len(b)
    a = np.zeros(n)                 # a[i] = T[i, i - 1]
    c = np.zeros(n)                 # c[i] = T[i, i + 1]
    a[1:], c[:-1] = lower, upper
    d = np.asarray(rhs, dtype=float)
    x = _cyclic_reduction(a, b, c, d.reshape(n, -1))
    return x.reshape(d.shape)


def _cyclic_reduction(a, b, c, d):
    n = len(b)
    if n == 1:
        return d / b[:, None]
    ae, be, ce, de = a[0::2], b[0::2], c[0::2], d[0::2]       # kept: even unknowns
    ao, bo, co, do = a[1::2], b[1::2], c[1::2], d[1::2]       # eliminated: odd unknowns
    ne, no = len(be), len(bo)
    # Even row i = 2k takes -alpha times row i - 1 = 2k - 1 (odd index k - 1) and -gamma times
    # row i + 1 = 2k + 1 (odd index k), which removes x[i - 1] and x[i + 1].
    alpha = np.zeros(ne)
    gamma = np.zeros(ne)
    alpha[1:] = -ae[1:] / bo[:ne - 1]
    gamma[:no] = -ce[:no] / bo
    b2 = be.copy()
    b2[1:] += alpha[1:] * co[:ne - 1]
    b2[:no] += gamma[:no] * ao
    a2 = np.zeros(ne)
    a2[1:] = alpha[1:] * ao[:ne - 1]
    c2 = np.zeros(ne)
    c2[:no] = gamma[:no] * co
    d2 = de.copy()
    d2[1:] += alpha[1:, None] * do[:ne - 1]
    d2[:no] += gamma[:no, None] * do
    xe = _cyclic_reduction(a2, b2, c2, d2)
    right = np.zeros((no, d.shape[1]))      # x[j + 1] of odd j; none after the last row
    right[:ne - 1] = xe[1:]
    x = np.empty_like(d)
    x[0::2] = xe
    x[1::2] = (do - ao[:, None] * xe[:no] - co[:, None] * right) / bo[:, None]
    return x


def centre_of_mass_radius(scene, nodes, mass, r):
    mu_l = scene.tether.linear_density
    l = np.diff(nodes.material)
    m_el = mu_l * l
    return (mass @ r + m_el @ (0.5 * (r[:-1] + r[1:]))) / (mass.sum() + m_el.sum())


def _centre_of_mass_weights(scene, nodes, mass):
    """w with ``centre_of_mass_radius(r) = w @ r``: node masses plus half of each element's."""
    m_el = scene.tether.linear_density * np.diff(nodes.material)
    w = mass.copy()
    w[:-1] += 0.5 * m_el
    w[1:] += 0.5 * m_el
    return w / w.sum()


def equilibrium_radii(scene, nodes, field, mass, tol=1e-10, max_iter=50):
    """Radii (or depths) of the nodes and the orbital rate at static equilibrium (module doc)."""
    L = scene.tether.length
    R = scene.orbit.radius
    uniform = not model_for(scene.gravity.model).orbiting
    fixed_top = scene.main.fixed or uniform
    p = nodes.material
    if uniform:
        omega, top = 0.0, 0.0
    else:
        omega = model_for(scene.gravity.model).circular_rate(scene.gravity, scene.orbit)   # Kepler; J2: its own
        M = mass.sum() + scene.tether.linear_density * L
        top = R if fixed_top else R + (mass @ p + scene.tether.linear_density * L * L / 2) / M
    r = _stretched_guess(scene, nodes, mass, top, omega)
    # Round-off floor of the node forces: positions ~R carry an ulp of R * 2.2e-16, which strains
    # the shortest element by ulp / l_min.
    floor = 10.0 * scene.tether.axial_stiffness * 2.2e-16 * max(R, L) / np.diff(p).min()
    force_tol = max(tol * 10 * mass.max(), floor)
    if not fixed_top:
        M_lower, M_diag, M_upper = _consistent_mass(scene, nodes, mass)
        w_cm = _centre_of_mass_weights(scene, nodes, mass)
    for _ in range(max_iter):
        f, (lower, diag, upper) = _radial_forces(scene, nodes, field, mass, r, omega)
        if not np.all(np.diff(r) * (1 if uniform else -1) > 0):
            raise RuntimeError("static equilibrium of the initial tether: nodes out of order")
        if fixed_top:
            fr = f[1:]
            if np.abs(fr).max() <= force_tol:
                break
            r[1:] += _tridiagonal_solve(lower[1:], diag[1:], upper[1:], fr)
        else:
            res_cm = centre_of_mass_radius(scene, nodes, mass, r) - R
            if np.abs(f).max() <= force_tol and abs(res_cm) < 1e-9:
                break
            # Newton step for (r, omega): the bordered system
            #   [-K            2 omega M r] [dr     ]   [-f     ]
            #   [w_cm / sum w  0          ] [domega ] = [-res_cm]
            # by block elimination: K u = f and K v = 2 omega M r give dr = u + v domega, and the
            # last row gives domega (a scalar Schur complement).
            dfdw = 2 * omega * _tridiagonal_product(M_lower, M_diag, M_upper, r)
            u, v = _tridiagonal_solve(lower, diag, upper, np.column_stack([f, dfdw])).T
            domega = -(res_cm + w_cm @ u) / (w_cm @ v)
            r += u + v * domega
            omega += domega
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
    mid = 0.5 * (p[:-1] + p[1:])
    orbiting = model_for(scene.gravity.model).orbiting
    if not orbiting:
        node_load, mid_load = scene.gravity.g * mass, scene.gravity.g * m_el
    else:
        s_cm = (mass @ p + m_el @ mid) / (mass.sum() + m_el.sum()) if not scene.main.fixed else 0.0
        node_load = 3.0 * omega ** 2 * mass * (p - s_cm)
        mid_load = 3.0 * omega ** 2 * m_el * (mid - s_cm)
    # Tension of element k: the load of everything below its midpoint (p increases strictly:
    # nodes k+1.. and midpoints k+1..), by reverse cumulative sums.
    tension = np.cumsum(node_load[::-1])[::-1][1:]
    tension[:-1] += np.cumsum(mid_load[::-1])[::-1][1:]
    eps = np.clip(tension / EA, 1e-9, 0.5)
    depth = np.concatenate([[0.0], np.cumsum(l * np.sqrt(1.0 + 2.0 * eps))])
    return top - depth if orbiting else depth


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
    uniform = not model_for(scene.gravity.model).orbiting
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
            r, omega = top - p, model_for(scene.gravity.model).circular_rate(scene.gravity, scene.orbit)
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
    state[:, X_DOFS] = X
    state[:, V_DOFS] = omega * np.cross([0.0, 0.0, 1.0], X)
    state[:, P_DOF] = nodes.material
    for i in np.flatnonzero(nodes.kind == CLIMBER):
        _, w, _ = climber_path(scene.climbers[nodes.climber[i]], 0.0)
        tangent = (X[i + 1] - X[i - 1]) / (nodes.material[i + 1] - nodes.material[i - 1])
        state[i, W_DOF] = w
        state[i, V_DOFS] += w * tangent
    prescribed = {}
    for body, node in ((scene.main, 0), (scene.sub, nodes.count - 1)):
        if body.fixed:
            prescribed[node] = CircularMotion(X[node], omega)
    return state, mass, prescribed, omega, field
