r"""The rigid level's rows and exact Jacobian in one compiled pass (:func:`rigid_rows`), the
formulas of :mod:`tts_petsc.rigid.problem` (its docstring).  Loops over the N bodies and N - 1
pieces (a handful); the tests hold it to a numpy version and to finite differences.

Frame: Omega = (0, 0, omega), so Omega x v = omega (-v_y, v_x, 0) and
Omega x (Omega x v) = -omega^2 (v_x, v_y, 0).
"""
from __future__ import annotations

import numpy as np

from ..physics.kernels.gravity import gravity_at
from ..physics.kernels.jit import jit


@jit
def _hess(params, X0, X1, X2, H):
    """Gradient (3-tuple) of phi at X; its Hessian into H (3, 3)."""
    _, g0, g1, g2, K, S = gravity_at(params, 0, X0, X1, X2, True)
    H[0, 0], H[0, 1], H[0, 2] = K - S[0], -S[1], -S[2]
    H[1, 0], H[1, 1], H[1, 2] = -S[1], K - S[3], -S[4]
    H[2, 0], H[2, 1], H[2, 2] = -S[2], -S[4], K - S[5]
    return g0, g1, g2


@jit
def _wx(omega, v0, v1, v2):
    return -omega * v1, omega * v0, 0.0


@jit
def _add_wmat(J, r, c, s, omega, wcoef, scal, wwcoef):
    """J[r:r+3, c:c+3] += s (wcoef Wx + scal I + wwcoef Wx Wx)."""
    om2 = omega * omega
    J[r, c] += s * (scal - wwcoef * om2)
    J[r + 1, c + 1] += s * (scal - wwcoef * om2)
    J[r + 2, c + 2] += s * scal
    J[r, c + 1] += -s * wcoef * omega
    J[r + 1, c] += s * wcoef * omega


@jit
def rigid_rows(base, dref, mass, fixed, xp, up, omega, mu, params, xi, w,
               x, u, ud, T, p, pd, pdd, shift, F, J, Q, jacobian):
    """Residual F (size,) and, with ``jacobian``, dF/dU + shift dF/d(dU/dt) into J (size, size)
    (both overwritten) of the rigid DAE at the state (x, u, T), rates ud (du/dt) and the paths
    (p, pd, pdd) of every node; the pieces' own inertia and gravity forces on their ends
    (Q_a, Q_b) into Q (P, 2, 3).  The x rows' dx/dt is not an argument: F's x rows hold -u there
    and the caller adds dx/dt."""
    N = x.shape[0]
    P = N - 1
    n6 = 6 * N
    F[:] = 0.0
    Q[:, :, :] = 0.0
    if jacobian:
        J[:, :] = 0.0
    H = np.zeros((3, 3))
    om2 = omega * omega
    # point masses and x rows
    for k in range(N):
        r = 6 * k
        R0, R1, R2 = base[k, 0] + x[k, 0], base[k, 1] + x[k, 1], base[k, 2] + x[k, 2]
        g0, g1, g2 = _hess(params, R0, R1, R2, H)
        c0, c1, c2 = _wx(omega, u[k, 0], u[k, 1], u[k, 2])
        m = mass[k]
        F[r + 3] = m * (ud[k, 0] + 2 * c0 - om2 * R0 + g0)
        F[r + 4] = m * (ud[k, 1] + 2 * c1 - om2 * R1 + g1)
        F[r + 5] = m * (ud[k, 2] + 2 * c2 + g2)
        for i in range(3):
            F[r + i] = -u[k, i]
        if jacobian:
            for i in range(3):
                J[r + i, r + i] = shift
                J[r + i, r + 3 + i] = -1.0
                for j in range(3):
                    J[r + 3 + i, r + j] = m * H[i, j]
            _add_wmat(J, r + 3, r + 3, m, omega, 2.0, shift, 0.0)
            _add_wmat(J, r + 3, r, m, omega, 0.0, 0.0, 1.0)
    # pieces: constraint, tension, inertia and gravity of the rod
    for i in range(P):
        ra, rb, rt = 6 * i, 6 * (i + 1), n6 + i
        D0 = dref[i, 0] + x[i + 1, 0] - x[i, 0]
        D1 = dref[i, 1] + x[i + 1, 1] - x[i, 1]
        D2 = dref[i, 2] + x[i + 1, 2] - x[i, 2]
        dist = np.sqrt(D0 * D0 + D1 * D1 + D2 * D2)
        e = (D0 / dist, D1 / dist, D2 / dist)
        l = p[i + 1] - p[i]
        F[rt] = dist - l
        for c in range(3):
            F[ra + 3 + c] -= T[i] * e[c]
            F[rb + 3 + c] += T[i] * e[c]
        if jacobian:
            for a in range(3):
                J[rt, ra + a] = -e[a]
                J[rt, rb + a] = e[a]
                J[ra + 3 + a, rt] = -e[a]
                J[rb + 3 + a, rt] = e[a]
                for b in range(3):
                    K = T[i] * ((1.0 if a == b else 0.0) - e[a] * e[b]) / dist
                    J[ra + 3 + a, ra + b] += K
                    J[ra + 3 + a, rb + b] -= K
                    J[rb + 3 + a, rb + b] += K
                    J[rb + 3 + a, ra + b] -= K
        if mu == 0.0:
            continue
        ld, ldd = pd[i + 1] - pd[i], pdd[i + 1] - pdd[i]
        k0, k1 = -pd[i] / l, -ld / l
        d0 = -pdd[i] / l - 2 * k0 * ld / l
        d1 = -ldd / l - 2 * k1 * ld / l
        D = (D0, D1, D2)
        A0 = np.zeros(3)
        A1 = np.zeros(3)
        v0 = (u[i, 0] + k0 * D0, u[i, 1] + k0 * D1, u[i, 2] + k0 * D2)
        du = (u[i + 1, 0] - u[i, 0], u[i + 1, 1] - u[i, 1], u[i + 1, 2] - u[i, 2])
        v1 = (du[0] + k1 * D0, du[1] + k1 * D1, du[2] + k1 * D2)
        w0 = _wx(omega, v0[0], v0[1], v0[2])
        w1 = _wx(omega, v1[0], v1[1], v1[2])
        Ra = (base[i, 0] + x[i, 0], base[i, 1] + x[i, 1], base[i, 2] + x[i, 2])
        for c in range(3):
            A0[c] = ud[i, c] + 2 * k0 * du[c] + d0 * D[c] + 2 * w0[c]
            A1[c] = ud[i + 1, c] - ud[i, c] + 2 * k1 * du[c] + d1 * D[c] + 2 * w1[c]
        A0[0] -= om2 * Ra[0]
        A0[1] -= om2 * Ra[1]
        A1[0] -= om2 * D0
        A1[1] -= om2 * D1
        ml = mu * l
        Ga = np.zeros(3)
        Gb = np.zeros(3)
        Haa = np.zeros((3, 3))
        Hab = np.zeros((3, 3))
        Hbb = np.zeros((3, 3))
        for q in range(xi.shape[0]):
            s = xi[q]
            g0, g1, g2 = _hess(params, Ra[0] + s * D0, Ra[1] + s * D1, Ra[2] + s * D2, H)
            wa, wb = w[q] * (1 - s), w[q] * s
            Ga[0] += wa * g0
            Ga[1] += wa * g1
            Ga[2] += wa * g2
            Gb[0] += wb * g0
            Gb[1] += wb * g1
            Gb[2] += wb * g2
            if jacobian:
                for a in range(3):
                    for b in range(3):
                        Haa[a, b] += wa * (1 - s) * H[a, b]
                        Hab[a, b] += wa * s * H[a, b]
                        Hbb[a, b] += wb * s * H[a, b]
        for c in range(3):
            Q[i, 0, c] = ml * (A0[c] / 2 + A1[c] / 6 + Ga[c])
            Q[i, 1, c] = ml * (A0[c] / 2 + A1[c] / 3 + Gb[c])
            F[ra + 3 + c] += Q[i, 0, c]
            F[rb + 3 + c] += Q[i, 1, c]
        if not jacobian:
            continue
        for a in range(3):
            for b in range(3):
                J[ra + 3 + a, ra + b] += ml * Haa[a, b]
                J[ra + 3 + a, rb + b] += ml * Hab[a, b]
                J[rb + 3 + a, ra + b] += ml * Hab[a, b]
                J[rb + 3 + a, rb + b] += ml * Hbb[a, b]
        # velocity columns: dA0/du_a = -2 k0 I + 2 Wx, dA0/du_b = 2 k0 I,
        # dA1/du_a = -2 k1 I - 2 Wx, dA1/du_b = 2 k1 I + 2 Wx; du/dt columns the consistent mass
        _add_wmat(J, ra + 3, ra + 3, ml, omega, 1.0 - 1.0 / 3.0, -k0 - k1 / 3 + shift / 3, 0.0)
        _add_wmat(J, ra + 3, rb + 3, ml, omega, 1.0 / 3.0, k0 + k1 / 3 + shift / 6, 0.0)
        _add_wmat(J, rb + 3, ra + 3, ml, omega, 1.0 - 2.0 / 3.0, -k0 - 2 * k1 / 3 + shift / 6, 0.0)
        _add_wmat(J, rb + 3, rb + 3, ml, omega, 2.0 / 3.0, k0 + 2 * k1 / 3 + shift / 3, 0.0)
        # position columns: K0 = 2 k0 Wx + d0 I, K1 = 2 k1 Wx + d1 I + Wx Wx;
        # dA0/dx_a = -K0 + WxWx, dA0/dx_b = K0, dA1/dx_a = -K1, dA1/dx_b = K1
        _add_wmat(J, ra + 3, ra, ml, omega, -k0 - k1 / 3, -d0 / 2 - d1 / 6, 0.5 - 1.0 / 6.0)
        _add_wmat(J, ra + 3, rb, ml, omega, k0 + k1 / 3, d0 / 2 + d1 / 6, 1.0 / 6.0)
        _add_wmat(J, rb + 3, ra, ml, omega, -k0 - 2 * k1 / 3, -d0 / 2 - d1 / 3, 0.5 - 1.0 / 3.0)
        _add_wmat(J, rb + 3, rb, ml, omega, k0 + 2 * k1 / 3, d0 / 2 + d1 / 3, 1.0 / 3.0)
    # mass flow at the climbers: B_k = -mu pd_k^2 (D_{k-1}/l_{k-1} - D_k/l_k)
    if mu != 0.0:
        for k in range(1, N - 1):
            la, lb = p[k] - p[k - 1], p[k + 1] - p[k]
            s = mu * pd[k] * pd[k]
            r = 6 * k + 3
            for c in range(3):
                Da = dref[k - 1, c] + x[k, c] - x[k - 1, c]
                Db = dref[k, c] + x[k + 1, c] - x[k, c]
                F[r + c] -= s * (Da / la - Db / lb)
                if jacobian:
                    J[r + c, 6 * (k - 1) + c] += s / la
                    J[r + c, 6 * k + c] -= s * (1 / la + 1 / lb)
                    J[r + c, 6 * (k + 1) + c] += s / lb
    # prescribed bodies
    for k in range(N):
        if not fixed[k]:
            continue
        r = 6 * k
        for c in range(3):
            F[r + c] = x[k, c] - xp[k, c]
            F[r + 3 + c] = u[k, c] - up[k, c]
        if jacobian:
            J[r:r + 6, :] = 0.0
            for c in range(6):
                J[r + c, r + c] = 1.0
