r"""The rigid level's rows in vectorised numpy (:class:`RigidRowsOracle`): the formulas of
:mod:`tts_petsc.rigid.problem` written a second way (block arrays instead of the compiled loops
of :mod:`tts_petsc.rigid.kernels`), for ``tests/verification/test_rigid_level.py``."""
from __future__ import annotations

import numpy as np

from tts_petsc.physics.vectors import cross
from tts_petsc.rigid.problem import NODE_DOFS, US, XS

EYE = np.eye(3)


class RigidRowsOracle:
    """F and dF/dU + shift dF/d(dU/dt) of a :class:`~tts_petsc.rigid.problem.RigidProblem` in numpy."""

    def __init__(self, problem):
        pr = problem
        self.pr = pr
        self.N, self.P, self.size = pr.N, pr.P, pr.size
        self.mu, self.node_mass, self.field, self.frame = pr.mu, pr.node_mass, pr.field, pr.frame
        self._base, self._dref, self._fixed = pr._base, pr._dref, pr._fixed
        self._xi, self._w = pr._xi, pr._w
        self._Wx = pr.frame.cross_matrix()
        self._WW = self._Wx @ self._Wx
        self.prescribed = pr.prescribed
        self.split, self.paths, self.prescribed_rotating = pr.split, pr.paths, pr.prescribed_rotating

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
