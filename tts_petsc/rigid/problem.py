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

from ..physics.kernels.climbers import path_at
from ..physics.profiles import climber_row, jump_in_step, velocity_jumps
from . import kernels as K

#: dofs of a node block (x, u) and their places
NODE_DOFS = 6
XS, US = slice(0, 3), slice(3, 6)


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
        self._rows_of = [np.asarray(climber_row(c), float) for c in self._climbers]
        self._jumps = [velocity_jumps(c) for c in self._climbers]
        self._material = np.asarray(nodes.material, float).copy()
        xi, w = np.polynomial.legendre.leggauss(scene.gravity.quadrature)
        self._xi, self._w = 0.5 * (1.0 + xi), 0.5 * w
        self._prescribed_cache = (None, None)
        self._paths_cache = (None, None)
        self._steady = self._steady_prescribed()
        self._F = np.zeros(self.size)
        self._J = np.zeros((self.size, self.size))
        self._M = np.zeros((3 * self.N, 3 * self.N))
        self._Q = np.zeros((self.P, 2, 3))         #: the pieces' (Q_a, Q_b) of the last pass
        self._S = np.zeros((self.N, K.S_COLUMNS))  #: the bodies' table of the compiled passes
        S = self._S
        S[:, K.S_BASE:K.S_BASE + 3] = self._base
        S[:-1, K.S_DREF:K.S_DREF + 3] = self._dref
        S[:, K.S_MASS] = self.node_mass
        S[:, K.S_FIXED] = self._fixed
        S[self._climber_nodes, K.S_CLIMBER] = 1.0
        self._c = np.concatenate([[frame.omega, self.mu, 0.0, len(self._xi)], self._xi, self._w, field.params])
        self._paths_array = np.zeros((3, self.N))
        self._ud, self._T, self._lam = np.zeros((self.N, 3)), np.zeros(self.P), np.zeros(self.N)

    # -- prescribed data ----------------------------------------------------------------------------
    def paths(self, t, t0=0.0, h=0.0):
        """Material coordinate p (m), rate (m/s) and acceleration (m/s^2) of every node at t; with
        the step (t0, h), a climber's speed jump inside it is an impulse spread over the step."""
        key = (t, t0, h)
        if self._paths_cache[0] == key:
            return self._paths_cache[1]
        p, pd, pdd = self._material.copy(), np.zeros(self.N), np.zeros(self.N)
        for k, row, jumps in zip(self._climber_nodes, self._rows_of, self._jumps):
            p[k], pd[k], pdd[k] = path_at(row, t)
            if h > 0.0:
                pdd[k] += sum(dv for tj, dv, side in jumps
                              if t0 - h <= tj <= t0 + 2 * h and jump_in_step(tj, side, t0, t0 + h)) / h
        self._paths_cache = (key, (p, pd, pdd))
        return p, pd, pdd

    def _steady_prescribed(self):
        """x_p, u_p of prescribed bodies that turn with the frame (a circular orbit at the frame's
        rate, or a fixed point without rotation): constant in the rotating frame; else None."""
        if not all(getattr(m, "omega", None) == self.frame.omega for m in self.prescribed.values()):
            return None
        self._steady = None
        return self.prescribed_rotating(0.0)

    def prescribed_rotating(self, t):
        """(N, 3) x_p and u_p of the prescribed bodies at t (rows of free nodes unused)."""
        if self._steady is not None:
            return self._steady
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

    def _tables(self, t, t0, h):
        """The bodies' table S (prescribed motions at t) and the paths (3, N) for the passes."""
        if self.prescribed:
            xp, up = self.prescribed_rotating(t)
            self._S[:, K.S_XP:K.S_XP + 3] = xp
            self._S[:, K.S_UP:K.S_UP + 3] = up
        self._paths_array[:] = self.paths(t, t0, h)
        return self._S, self._paths_array

    def _rows(self, t, U, Ud, shift, t0, h, jacobian):
        """The compiled pass (:func:`tts_petsc.rigid.kernels.rigid_rows`) at (t, U, dU/dt):
        F, and J (dF/dU + shift dF/d(dU/dt)) if ``jacobian``, in this problem's work arrays."""
        S, paths = self._tables(t, t0, h)
        self._c[K.C_SHIFT] = shift
        K.rigid_rows(S, self._c, np.asarray(U, float), np.asarray(Ud, float), paths, self._F, self._J, self._Q,
                     self._M, jacobian)
        return self._F, self._J

    def residual(self, t, U, Ud, t0=0.0, h=0.0):
        """F(t, U, dU/dt) (module docstring), flat (a work array: copy to keep it)."""
        return self._rows(t, U, Ud, 0.0, t0, h, False)[0]

    def jacobian(self, t, U, Ud, shift, t0=0.0, h=0.0):
        """dF/dU + shift dF/d(dU/dt), dense (size, size) (a work array: copy to keep it)."""
        return self._rows(t, U, Ud, shift, t0, h, True)[1]

    # -- consistent accelerations, tensions and drive forces -------------------------------------------
    def accelerations(self, t, U, t0=0.0, h=0.0):
        """(du/dt (N, 3), T (P,)) consistent with the state's positions and velocities at t: the
        u rows with the constraints at acceleration level, d^2|D_i|/dt^2 = l_i'', one linear
        solve (prescribed bodies: du/dt = 0, they move with the frame); work arrays."""
        self.drive_forces(t, U, t0, h)
        return self._ud, self._T

    def drive_forces(self, t, U, t0=0.0, h=0.0):
        """(N,) drive force lambda of each node (N; zero at the satellites) and (P,) tensions T (N),
        from the acceleration-level solve (:func:`tts_petsc.rigid.kernels.rigid_consistent`,
        module docstring); work arrays."""
        S, paths = self._tables(t, t0, h)
        K.rigid_consistent(S, self._c, np.asarray(U, float), paths, self._F, self._J, self._Q, self._M,
                           self._ud, self._T, self._lam)
        return self._lam, self._T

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
