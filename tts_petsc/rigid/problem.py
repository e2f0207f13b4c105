r"""The rigid level's DAE F(t, U, dU/dt) = 0 and its exact Jacobian (``tether.model = "rigid"``).

Nodes only at the bodies, in tether order: main satellite, the climbers by material coordinate,
sub satellite (N nodes, N - 1 straight inextensible pieces).  Piece i joins nodes a = i and
b = i + 1; its length is prescribed by the bodies' material coordinates, l_i(t) = p_b(t) - p_a(t)
(constant for a satellite, the climber's path for a climber).  The state, in the rotating frame of
:class:`~tts_petsc.physics.frame.RotatingFrame` (Omega = omega z; R = origin + reference + x, the
position from the Earth's centre in rotating axes)::

    U = (x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, T_0, ..., T_{N-2})

x the displacement from the node's reference (m), u the velocity relative to the frame (m/s),
T_i the tension of piece i (N, the multiplier of its length constraint).  Rows::

    x rows:  dx/dt - u = 0                                  (prescribed body: x - x_p(t) = 0)
    u rows:  m_k (du/dt + 2 Omega x u + Omega x (Omega x R) + grad phi(R))
             + sum_pieces Q_k + B_k + sum_i T_i d|D_i|/dx_k = 0   (prescribed: u - u_p(t) = 0)
    T rows:  |D_i| - l_i(t) = 0                              (D_i = R_b - R_a)

A massive piece (rho A = mu > 0) is the straight rod r(s) = (1 - xi) R_a + xi R_b,
xi = (s - p_a) / l, over its material s in [p_a, p_b]: its material slides through the piece at
d xi/dt = c0 + c1 xi, c0 = -dp_a/dt / l, c1 = -(dl/dt) / l, and the inertial acceleration of a
material point is linear in xi, A = A0 + xi A1, with::

    A0 = du_a/dt + 2 c0 du + d0 D + 2 Omega x (u_a + c0 D) + Omega x (Omega x R_a)
    A1 = (du_b - du_a)/dt + 2 c1 du + d1 D + 2 Omega x (du + c1 D) + Omega x (Omega x D)
    du = u_b - u_a,  d0 = -p_a''/l - 2 c0 l'/l,  d1 = -l''/l - 2 c1 l'/l.

Lagrange's equations of its kinetic energy on the fixed material domain give the generalised
forces Q_a = mu l int_0^1 (1 - xi)(A + grad phi) d xi, Q_b = mu l int_0^1 xi (A + grad phi) d xi
(the consistent mass mu l [[1/3, 1/6], [1/6, 1/3]]; gravity by ``gravity.quadrature`` Gauss
points), and the moving limits of the domain at a climber add the mass-flow term
B_k = -mu (dp_k/dt)^2 (D_{k-1}/l_{k-1} - D_k/l_k) (the velocity of the material jumps there by
dp_k/dt (e_{k-1} - e_k)).  The same energy is the elastic elements' (README "Model notes"), so the
energies of :class:`~tts_petsc.diagnostics.Diagnostics` apply unchanged.

The drive force of a climber node k between pieces k-1 and k (generalised force along +p, as the
elastic level's lambda) follows from its p-equation: lambda_k = T_k - T_{k-1}
- e_{k-1} . Q_k^{(k-1)} - e_k . Q_k^{(k)}, Q_k^{(i)} the piece's part of Q at node k (no
mass-flow term: its boundary terms cancel in the p-equation).

The position-level constraint makes the DAE index 3; BDF steps it with fixed steps (positions
and velocities at the method's order).  Tensions and drive forces are reported from the
acceleration-level solve at the state (:meth:`RigidProblem.accelerations`), which is exact for
the state and smooth from the first step.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..physics.profiles import climber_path, jump_in_step, velocity_jumps
from ..physics.vectors import cross

#: dofs of a node block (x, u) and their places
NODE_DOFS = 6
XS, US = slice(0, 3), slice(3, 6)
EYE = np.eye(3)


def _bmv(M, v):
    """(..., 3, 3) @ (..., 3) -> (..., 3)."""
    return np.einsum("...ij,...j->...i", M, v)


class RigidProblem:
    """Residual and Jacobian callbacks for PETSc TS of the rigid level (module docstring).

    Parameters
    ----------
    scene : Scene
    nodes : NodeList
        The bodies in tether order.
    field : the scene's gravity :class:`~tts_petsc.physics.gravity.Field`
    node_mass : (N,) kg
    prescribed : dict node -> callable t -> inertial (X, V) (``fixed`` bodies)
    frame : RotatingFrame
    reference : (N, 3) rotating-frame reference positions relative to the frame's origin, m
    linear_density : float
        mu = rho A of the pieces, kg/m (0: massless pieces).
    """

    def __init__(self, scene, nodes, field, node_mass, prescribed, frame, reference, linear_density):
        self.scene, self.nodes, self.field = scene, nodes, field
        self.node_mass = np.asarray(node_mass, float)
        self.prescribed = dict(prescribed)
        self.frame = frame
        self.reference = np.asarray(reference, float)
        self.mu = float(linear_density)
        self.N = nodes.count
        self.P = self.N - 1
        self.size = NODE_DOFS * self.N + self.P
        self._Wx = frame.cross_matrix()
        self._WW = self._Wx @ self._Wx
        self._base = frame.origin + self.reference                 # R = base + x
        self._dref = self.reference[1:] - self.reference[:-1]
        self._fixed = np.zeros(self.N, dtype=bool)
        self._fixed[list(self.prescribed)] = True
        self._climber_nodes = np.flatnonzero(nodes.climber >= 0)
        self._climbers = [scene.climbers[j] for j in nodes.climber[self._climber_nodes]]
        self._jumps = [velocity_jumps(c) for c in self._climbers]
        self._material = np.asarray(nodes.material, float).copy()
        xi, w = np.polynomial.legendre.leggauss(scene.gravity.quadrature)
        self._xi, self._w = 0.5 * (1.0 + xi), 0.5 * w
        self._prescribed_cache = (None, None)

    # -- prescribed data ----------------------------------------------------------------------------
    def paths(self, t, t0=0.0, h=0.0):
        """Material coordinate p (m), rate (m/s) and acceleration (m/s^2) of every node at t; with
        the step (t0, h), a climber's speed jump inside it is an impulse spread over the step."""
        p, pd, pdd = self._material.copy(), np.zeros(self.N), np.zeros(self.N)
        for k, c, jumps in zip(self._climber_nodes, self._climbers, self._jumps):
            p[k], pd[k], pdd[k] = climber_path(c, t)
            if h > 0.0:
                pdd[k] += sum(dv for tj, dv, side in jumps if jump_in_step(tj, side, t0, t0 + h)) / h
        return p, pd, pdd

    def prescribed_rotating(self, t):
        """(N, 3) x_p and u_p of the prescribed bodies at t (rows of free nodes unused)."""
        if self._prescribed_cache[0] == t:
            return self._prescribed_cache[1]
        xp, up = np.zeros((self.N, 3)), np.zeros((self.N, 3))
        Rt = self.frame.rotation(t)
        for k, motion in self.prescribed.items():
            X, V = motion(t)
            Xr = X @ Rt
            xp[k] = Xr - self._base[k]
            up[k] = V @ Rt - Xr @ self._Wx.T
        self._prescribed_cache = (t, (xp, up))
        return xp, up

    # -- the rows -----------------------------------------------------------------------------------
    def split(self, U):
        """(x, u, T) views of a flat state array: (N, 3), (N, 3), (P,)."""
        Y = U[:NODE_DOFS * self.N].reshape(self.N, NODE_DOFS)
        return Y[:, XS], Y[:, US], U[NODE_DOFS * self.N:]

    def _geometry(self, x, p, pd, pdd):
        D = self._dref + (x[1:] - x[:-1])
        l = p[1:] - p[:-1]
        ld, ldd = pd[1:] - pd[:-1], pdd[1:] - pdd[:-1]
        c0, c1 = -pd[:-1] / l, -ld / l
        d0 = -pdd[:-1] / l - 2.0 * c0 * ld / l
        d1 = -ldd / l - 2.0 * c1 * ld / l
        return D, l, c0, c1, d0, d1

    def piece_forces(self, x, u, ud, paths):
        """(Q_a, Q_b): (P, 3) each, the pieces' inertia and gravity forces on their end nodes, N."""
        if self.mu == 0.0:
            z = np.zeros((self.P, 3))
            return z, z
        p, pd, pdd = paths
        D, l, c0, c1, d0, d1 = self._geometry(x, p, pd, pdd)
        R = self._base + x
        du = u[1:] - u[:-1]
        Om = self.frame.omega_vec
        A0 = ud[:-1] + 2 * c0[:, None] * du + d0[:, None] * D + 2 * cross(Om, u[:-1] + c0[:, None] * D) \
            + R[:-1] @ self._WW.T
        A1 = ud[1:] - ud[:-1] + 2 * c1[:, None] * du + d1[:, None] * D + 2 * cross(Om, du + c1[:, None] * D) \
            + D @ self._WW.T
        pts = R[:-1, None, :] + self._xi[None, :, None] * D[:, None, :]
        grad = self.field.gradient(pts)                               # (P, nq, 3)
        Ga = np.einsum("q,pqi->pi", self._w * (1 - self._xi), grad)
        Gb = np.einsum("q,pqi->pi", self._w * self._xi, grad)
        ml = (self.mu * l)[:, None]
        return ml * (A0 / 2 + A1 / 6 + Ga), ml * (A0 / 2 + A1 / 3 + Gb)

    def _mass_flow(self, D, l, pd):
        """B_k (N, 3), the mass-flow term at each node (zero at the satellites), N."""
        B = np.zeros((self.N, 3))
        if self.mu:
            e = D / l[:, None]
            B[1:-1] = -self.mu * (pd[1:-1] ** 2)[:, None] * (e[:-1] - e[1:])
        return B

    def residual(self, t, U, Ud, t0=0.0, h=0.0):
        """F(t, U, dU/dt) as a flat array (module docstring)."""
        x, u, T = self.split(U)
        xd, ud, _ = self.split(Ud)
        paths = self.paths(t, t0, h)
        p, pd, _ = paths
        D = self._dref + (x[1:] - x[:-1])
        dist = np.sqrt((D * D).sum(1))
        e = D / dist[:, None]
        R = self._base + x
        m = self.node_mass[:, None]
        fv = m * (ud + 2 * cross(self.frame.omega_vec, u) + R @ self._WW.T + self.field.gradient(R))
        Qa, Qb = self.piece_forces(x, u, ud, paths)
        fv[:-1] += Qa - T[:, None] * e
        fv[1:] += Qb + T[:, None] * e
        fv += self._mass_flow(D, p[1:] - p[:-1], pd)
        fx = xd - u
        if self.prescribed:
            xp, up = self.prescribed_rotating(t)
            fx[self._fixed] = x[self._fixed] - xp[self._fixed]
            fv[self._fixed] = u[self._fixed] - up[self._fixed]
        F = np.empty(self.size)
        Fn = F[:NODE_DOFS * self.N].reshape(self.N, NODE_DOFS)
        Fn[:, XS], Fn[:, US] = fx, fv
        F[NODE_DOFS * self.N:] = dist - (p[1:] - p[:-1])
        return F

    # -- the Jacobian -------------------------------------------------------------------------------
    def jacobian(self, t, U, Ud, shift, t0=0.0, h=0.0):
        """dF/dU + shift dF/d(dU/dt), dense (size, size)."""
        N, P = self.N, self.P
        x, u, T = self.split(U)
        p, pd, pdd = self.paths(t, t0, h)
        Jn = np.zeros((N, NODE_DOFS, N, NODE_DOFS))
        JnT = np.zeros((N, NODE_DOFS, P))
        JTn = np.zeros((P, N, NODE_DOFS))
        k = np.arange(N)
        a, b = np.arange(P), np.arange(1, N)
        Jn[k, XS, k, XS] = shift * EYE
        Jn[k, XS, k, US] = -EYE
        R = self._base + x
        m = self.node_mass[:, None, None]
        Jn[k, US, k, US] = m * (shift * EYE + 2 * self._Wx)
        Jn[k, US, k, XS] = m * (self._WW + self.field.hessian(R))
        D = self._dref + (x[1:] - x[:-1])
        dist = np.sqrt((D * D).sum(1))
        e = D / dist[:, None]
        K = T[:, None, None] * (EYE - e[:, :, None] * e[:, None, :]) / dist[:, None, None]
        Jn[a, US, a, XS] += K
        Jn[a, US, b, XS] -= K
        Jn[b, US, b, XS] += K
        Jn[b, US, a, XS] -= K
        JnT[a, US, a] = -e
        JnT[b, US, a] = e
        JTn[a, a, XS] = -e
        JTn[a, b, XS] = e
        if self.mu:
            self._piece_jacobian(Jn, x, shift, (p, pd, pdd))
        if self.prescribed:
            fixed = np.flatnonzero(self._fixed)
            Jn[fixed] = 0.0
            JnT[fixed] = 0.0
            Jn[fixed, XS, fixed, XS] = EYE
            Jn[fixed, US, fixed, US] = EYE
        n6 = NODE_DOFS * N
        return np.block([[Jn.reshape(n6, n6), JnT.reshape(n6, P)], [JTn.reshape(P, n6), np.zeros((P, P))]])

    def _piece_jacobian(self, Jn, x, shift, paths):
        """Add the massive pieces' blocks (inertia, gravity, mass flow) to Jn."""
        p, pd, pdd = paths
        D, l, c0, c1, d0, d1 = self._geometry(x, p, pd, pdd)
        P = self.P
        a, b = np.arange(P), np.arange(1, self.N)
        Wx, WW = self._Wx, self._WW
        ml = (self.mu * l)[:, None, None]
        C0, C1 = c0[:, None, None] * EYE, c1[:, None, None] * EYE
        # velocity columns: dA0/du_a, dA0/du_b, dA1/du_a, dA1/du_b (+ shift x mass)
        A0ua, A0ub = -2 * C0 + 2 * Wx, 2 * C0
        A1ua, A1ub = -2 * C1 - 2 * Wx, 2 * C1 + 2 * Wx
        Jn[a, US, a, US] += ml * (A0ua / 2 + A1ua / 6 + shift * EYE / 3)
        Jn[a, US, b, US] += ml * (A0ub / 2 + A1ub / 6 + shift * EYE / 6)
        Jn[b, US, a, US] += ml * (A0ua / 2 + A1ua / 3 + shift * EYE / 6)
        Jn[b, US, b, US] += ml * (A0ub / 2 + A1ub / 3 + shift * EYE / 3)
        # position columns
        K0 = 2 * c0[:, None, None] * Wx + d0[:, None, None] * EYE
        K1 = 2 * c1[:, None, None] * Wx + d1[:, None, None] * EYE + WW
        pts = (self._base + x)[:-1, None, :] + self._xi[None, :, None] * D[:, None, :]
        H = self.field.hessian(pts)                                   # (P, nq, 3, 3)
        xi, w = self._xi, self._w
        Haa = np.einsum("q,pqij->pij", w * (1 - xi) ** 2, H)
        Hab = np.einsum("q,pqij->pij", w * (1 - xi) * xi, H)
        Hbb = np.einsum("q,pqij->pij", w * xi ** 2, H)
        Jn[a, US, a, XS] += ml * ((-K0 + WW) / 2 - K1 / 6 + Haa)
        Jn[a, US, b, XS] += ml * (K0 / 2 + K1 / 6 + Hab)
        Jn[b, US, a, XS] += ml * ((-K0 + WW) / 2 - K1 / 3 + Hab)
        Jn[b, US, b, XS] += ml * (K0 / 2 + K1 / 3 + Hbb)
        # mass flow B_k = -mu pd_k^2 (D_{k-1}/l_{k-1} - D_k/l_k), interior k
        if self.N > 2:
            k = np.arange(1, self.N - 1)
            s = (self.mu * pd[k] ** 2)[:, None, None] * EYE
            Jn[k, US, k - 1, XS] += s / l[k - 1, None, None]
            Jn[k, US, k, XS] -= s * (1 / l[k - 1] + 1 / l[k])[:, None, None]
            Jn[k, US, k + 1, XS] += s / l[k, None, None]

    # -- consistent accelerations, tensions and drive forces -------------------------------------------
    def accelerations(self, t, U, t0=0.0, h=0.0):
        """(du/dt (N, 3), T (P,)) consistent with the state's positions and velocities at t: the
        u rows with the constraints at acceleration level, d^2|D_i|/dt^2 = l_i'', one linear
        solve (prescribed bodies: du/dt = 0, they move with the frame)."""
        N, P = self.N, self.P
        x, u, _ = self.split(U)
        zero = np.zeros(self.size)
        Ud = np.zeros(self.size)
        Ud[:NODE_DOFS * N].reshape(N, NODE_DOFS)[:, XS] = u
        Uz = U.copy()
        Uz[NODE_DOFS * N:] = 0.0
        F = self.residual(t, Uz, Ud, t0, h)
        Jm = self.jacobian(t, Uz, zero, 1.0, t0, h) - self.jacobian(t, Uz, zero, 0.0, t0, h)
        JT = self.jacobian(t, U, zero, 0.0, t0, h)
        rows = (np.arange(N)[:, None] * NODE_DOFS + np.arange(3, 6)).ravel()
        free = np.repeat(~self._fixed, 3)
        n6 = NODE_DOFS * N
        A = np.zeros((3 * N + P, 3 * N + P))
        A[:3 * N, :3 * N] = Jm[np.ix_(rows, rows)]
        A[:3 * N, 3 * N:] = JT[rows, n6:]
        rhs = np.zeros(3 * N + P)
        rhs[:3 * N] = -F[rows]
        # acceleration-level constraints: e . (a_b - a_a) + (|Ddot|^2 - (e . Ddot)^2) / |D| = l''
        D = self._dref + (x[1:] - x[:-1])
        dist = np.sqrt((D * D).sum(1))
        e = D / dist[:, None]
        Dd = u[1:] - u[:-1]                                            # rate of D in rotating axes
        pdd = self.paths(t, t0, h)[2]
        i = np.arange(P)
        A[(3 * N + i)[:, None], 3 * i[:, None] + np.arange(3)] = -e
        A[(3 * N + i)[:, None], 3 * (i + 1)[:, None] + np.arange(3)] = e
        rhs[3 * N:] = (pdd[1:] - pdd[:-1]) - ((Dd * Dd).sum(1) - (e * Dd).sum(1) ** 2) / dist
        fixed = np.flatnonzero(free == 0)
        A[fixed] = 0.0
        A[:, fixed] = 0.0
        A[fixed, fixed] = 1.0
        rhs[fixed] = 0.0
        z = np.linalg.solve(A, rhs)
        return z[:3 * N].reshape(N, 3), z[3 * N:]

    def drive_forces(self, t, U, t0=0.0, h=0.0):
        """(N,) drive force lambda of each node (N; zero at the satellites) and (P,) tensions T (N),
        from :meth:`accelerations` (module docstring)."""
        ud, T = self.accelerations(t, U, t0, h)
        x, u, _ = self.split(U)
        D = self._dref + (x[1:] - x[:-1])
        e = D / np.sqrt((D * D).sum(1))[:, None]
        Qa, Qb = self.piece_forces(x, u, ud, self.paths(t, t0, h))
        lam = np.zeros(self.N)
        k = self._climber_nodes
        lam[k] = T[k] - T[k - 1] - (e[k - 1] * Qb[k - 1]).sum(1) - (e[k] * Qa[k]).sum(1)
        return lam, T

    # -- PETSc ----------------------------------------------------------------------------------------
    @staticmethod
    def step_of(ts):
        """(start, length) of the step the TS is taking (s), as :meth:`TetherProblem.step_of`."""
        return (0.0, 0.0) if ts is None else (ts.getTime(), ts.getTimeStep())

    def ifunction(self, ts, t, U, Udot, F):
        t0, h = self.step_of(ts)
        F.setArray(self.residual(t, U.getArray(readonly=True), Udot.getArray(readonly=True), t0, h))

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        t0, h = self.step_of(ts)
        M = self.jacobian(t, U.getArray(readonly=True), Udot.getArray(readonly=True), shift, t0, h)
        P.getDenseArray()[:, :] = M
        P.assemble()
        if J != P:
            J.assemble()
        return True

    def create_jacobian(self):
        """A dense sequential matrix (LU with partial pivoting: the T rows have zero diagonals)."""
        M = PETSc.Mat().createDense((self.size, self.size), comm=PETSc.COMM_SELF)
        M.setUp()
        M.assemble()
        return M
