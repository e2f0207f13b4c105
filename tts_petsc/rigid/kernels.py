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
def _hess(params, base, X0, X1, X2, H):
    """Gradient (3-tuple) of phi at X; its Hessian into H (3, 3) (the model's parameters at
    params[base:])."""
    _, g0, g1, g2, K, S = gravity_at(params, base, X0, X1, X2, True)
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


#: Columns of the per-body table S of :func:`rigid_rows`: the reference position from the Earth's
#: centre (rotating axes), the piece to the next body's reference difference, mass, prescribed
#: flag, prescribed x_p and u_p, climber flag.
S_BASE, S_DREF, S_MASS, S_FIXED, S_XP, S_UP, S_CLIMBER = 0, 3, 6, 7, 8, 11, 14
S_COLUMNS = 15
#: Places of the constants c of :func:`rigid_rows`: omega (rad/s), mu (kg/m), shift (1/s), the
#: number nq of Gauss points, then xi (nq), w (nq) and the gravity model's packed parameters.
C_OMEGA, C_MU, C_SHIFT, C_NQ, C_XI = 0, 1, 2, 3, 4


@jit
def rigid_rows(S, c, U, Ud, paths, F, J, Q, M, jacobian):
    """Residual F (size,) and, with ``jacobian``, dF/dU + shift dF/d(dU/dt) into J (size, size)
    and the mass matrix dF_u/d(du/dt) into M (3N, 3N) (all overwritten) of the rigid DAE at the
    state U (x, u per body, then T per piece) and rates Ud, the bodies' table S and constants c
    (the ``S_*``, ``C_*`` places above) and their paths (3, N): p, dp/dt, d^2p/dt^2; the pieces'
    own inertia and gravity forces on their ends (Q_a, Q_b) into Q (P, 2, 3)."""
    N = S.shape[0]
    n6 = 6 * N
    x = U[:n6].reshape(N, 6)[:, 0:3]
    u = U[:n6].reshape(N, 6)[:, 3:6]
    ud = Ud[:n6].reshape(N, 6)[:, 3:6]
    F[:] = 0.0
    Q[:, :, :] = 0.0
    if jacobian:
        J[:, :] = 0.0
        M[:, :] = 0.0
    _bodies(S, c, x, u, Ud[:n6].reshape(N, 6)[:, 0:3], ud, F, J, M, jacobian)
    for i in range(N - 1):
        D = _constraint(i, S, x, U[n6 + i], paths[0], F, J, jacobian)
        if c[C_MU] != 0.0:
            _rod(i, S, c, x, u, ud, paths, D, F, J, Q, M, jacobian)
    if c[C_MU] != 0.0:
        _mass_flow(S, c[C_MU], x, paths, F, J, jacobian)
    _prescribed(S, x, u, F, J, jacobian)


@jit
def _bodies(S, c, x, u, xd, ud, F, J, M, jacobian):
    """The bodies' x rows (dx/dt - u) and point-mass terms of the u rows,
    m (du/dt + 2 Omega x u + Omega x (Omega x R) + grad phi(R))."""
    omega, shift = c[C_OMEGA], c[C_SHIFT]
    gbase = C_XI + 2 * int(c[C_NQ])
    om2 = omega * omega
    H = np.zeros((3, 3))
    for k in range(S.shape[0]):
        r = 6 * k
        R0, R1, R2 = S[k, S_BASE] + x[k, 0], S[k, S_BASE + 1] + x[k, 1], S[k, S_BASE + 2] + x[k, 2]
        g0, g1, g2 = _hess(c, gbase, R0, R1, R2, H)
        c0, c1, c2 = _wx(omega, u[k, 0], u[k, 1], u[k, 2])
        m = S[k, S_MASS]
        F[r + 3] = m * (ud[k, 0] + 2 * c0 - om2 * R0 + g0)
        F[r + 4] = m * (ud[k, 1] + 2 * c1 - om2 * R1 + g1)
        F[r + 5] = m * (ud[k, 2] + 2 * c2 + g2)
        for i in range(3):
            F[r + i] = xd[k, i] - u[k, i]
        if jacobian:
            for i in range(3):
                M[3 * k + i, 3 * k + i] = m
                J[r + i, r + i] = shift
                J[r + i, r + 3 + i] = -1.0
                for j in range(3):
                    J[r + 3 + i, r + j] = m * H[i, j]
            _add_wmat(J, r + 3, r + 3, m, omega, 2.0, shift, 0.0)
            _add_wmat(J, r + 3, r, m, omega, 0.0, 0.0, 1.0)


@jit
def _constraint(i, S, x, T, p, F, J, jacobian):
    """Piece i's length row |D| - l and its tension T e on its ends; returns D = R_b - R_a."""
    N = S.shape[0]
    ra, rb, rt = 6 * i, 6 * (i + 1), 6 * N + i
    D = np.zeros(3)
    for a in range(3):
        D[a] = S[i, S_DREF + a] + x[i + 1, a] - x[i, a]
    dist = np.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2])
    F[rt] = dist - (p[i + 1] - p[i])
    for a in range(3):
        e = D[a] / dist
        F[ra + 3 + a] -= T * e
        F[rb + 3 + a] += T * e
        if jacobian:
            J[rt, ra + a] = -e
            J[rt, rb + a] = e
            J[ra + 3 + a, rt] = -e
            J[rb + 3 + a, rt] = e
            for b in range(3):
                K = T * ((1.0 if a == b else 0.0) - e * D[b] / dist) / dist
                J[ra + 3 + a, ra + b] += K
                J[ra + 3 + a, rb + b] -= K
                J[rb + 3 + a, rb + b] += K
                J[rb + 3 + a, ra + b] -= K
    return D


@jit
def _rod(i, S, c, x, u, ud, paths, D, F, J, Q, M, jacobian):
    """Piece i as a massive rod: Q_a, Q_b of its inertia and gravity (module docstring of
    :mod:`tts_petsc.rigid.problem`) on the u rows of its ends, and their derivatives."""
    omega, mu, shift = c[C_OMEGA], c[C_MU], c[C_SHIFT]
    p, pd, pdd = paths[0], paths[1], paths[2]
    ra, rb = 6 * i, 6 * (i + 1)
    l = p[i + 1] - p[i]
    ld, ldd = pd[i + 1] - pd[i], pdd[i + 1] - pdd[i]
    k0, k1 = -pd[i] / l, -ld / l
    d0 = -pdd[i] / l - 2 * k0 * ld / l
    d1 = -ldd / l - 2 * k1 * ld / l
    ml = mu * l
    A0, A1 = np.zeros(3), np.zeros(3)
    du = np.zeros(3)
    Ra = np.zeros(3)
    for a in range(3):
        du[a] = u[i + 1, a] - u[i, a]
        Ra[a] = S[i, S_BASE + a] + x[i, a]
    w0 = _wx(omega, u[i, 0] + k0 * D[0], u[i, 1] + k0 * D[1], u[i, 2] + k0 * D[2])
    w1 = _wx(omega, du[0] + k1 * D[0], du[1] + k1 * D[1], du[2] + k1 * D[2])
    for a in range(3):
        A0[a] = ud[i, a] + 2 * k0 * du[a] + d0 * D[a] + 2 * w0[a]
        A1[a] = ud[i + 1, a] - ud[i, a] + 2 * k1 * du[a] + d1 * D[a] + 2 * w1[a]
    for a in range(2):                                   # Omega x (Omega x v) = -omega^2 (v_x, v_y, 0)
        A0[a] -= omega * omega * Ra[a]
        A1[a] -= omega * omega * D[a]
    Ga, Gb, Haa, Hab, Hbb = _rod_gravity(c, Ra, D, jacobian)
    for a in range(3):
        Q[i, 0, a] = ml * (A0[a] / 2 + A1[a] / 6 + Ga[a])
        Q[i, 1, a] = ml * (A0[a] / 2 + A1[a] / 3 + Gb[a])
        F[ra + 3 + a] += Q[i, 0, a]
        F[rb + 3 + a] += Q[i, 1, a]
    if not jacobian:
        return
    for a in range(3):
        M[3 * i + a, 3 * i + a] += ml / 3
        M[3 * i + a, 3 * i + 3 + a] += ml / 6
        M[3 * i + 3 + a, 3 * i + a] += ml / 6
        M[3 * i + 3 + a, 3 * i + 3 + a] += ml / 3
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


@jit
def _rod_gravity(c, Ra, D, jacobian):
    """int (1 - xi) grad phi, int xi grad phi over a rod from Ra along D (Gauss points of c),
    and the Hessian moments int (1 - xi)^2 H, int (1 - xi) xi H, int xi^2 H."""
    nq = int(c[C_NQ])
    gbase = C_XI + 2 * nq
    Ga, Gb = np.zeros(3), np.zeros(3)
    Haa, Hab, Hbb = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    H = np.zeros((3, 3))
    for q in range(nq):
        s, wq = c[C_XI + q], c[C_XI + nq + q]
        g = _hess(c, gbase, Ra[0] + s * D[0], Ra[1] + s * D[1], Ra[2] + s * D[2], H)
        wa, wb = wq * (1 - s), wq * s
        for a in range(3):
            Ga[a] += wa * g[a]
            Gb[a] += wb * g[a]
            if jacobian:
                for b in range(3):
                    Haa[a, b] += wa * (1 - s) * H[a, b]
                    Hab[a, b] += wa * s * H[a, b]
                    Hbb[a, b] += wb * s * H[a, b]
    return Ga, Gb, Haa, Hab, Hbb


@jit
def _mass_flow(S, mu, x, paths, F, J, jacobian):
    """The mass-flow term at the climbers, B_k = -mu (dp_k/dt)^2 (D_{k-1}/l_{k-1} - D_k/l_k)."""
    p, pd = paths[0], paths[1]
    for k in range(1, S.shape[0] - 1):
        la, lb = p[k] - p[k - 1], p[k + 1] - p[k]
        s = mu * pd[k] * pd[k]
        r = 6 * k + 3
        for a in range(3):
            Da = S[k - 1, S_DREF + a] + x[k, a] - x[k - 1, a]
            Db = S[k, S_DREF + a] + x[k + 1, a] - x[k, a]
            F[r + a] -= s * (Da / la - Db / lb)
            if jacobian:
                J[r + a, 6 * (k - 1) + a] += s / la
                J[r + a, 6 * k + a] -= s * (1 / la + 1 / lb)
                J[r + a, 6 * (k + 1) + a] += s / lb


@jit
def _prescribed(S, x, u, F, J, jacobian):
    """Rows x - x_p, u - u_p of the prescribed bodies (their other terms dropped)."""
    for k in range(S.shape[0]):
        if S[k, S_FIXED] == 0.0:
            continue
        r = 6 * k
        for a in range(3):
            F[r + a] = x[k, a] - S[k, S_XP + a]
            F[r + 3 + a] = u[k, a] - S[k, S_UP + a]
        if jacobian:
            J[r:r + 6, :] = 0.0
            for a in range(6):
                J[r + a, r + a] = 1.0


@jit
def _solve(A, b):
    """x with A x = b by Gaussian elimination with partial pivoting (A, b overwritten)."""
    n = b.shape[0]
    for k in range(n):
        piv = k
        for r in range(k + 1, n):
            if abs(A[r, k]) > abs(A[piv, k]):
                piv = r
        if piv != k:
            for j in range(n):
                A[k, j], A[piv, j] = A[piv, j], A[k, j]
            b[k], b[piv] = b[piv], b[k]
        for r in range(k + 1, n):
            f = A[r, k] / A[k, k]
            if f != 0.0:
                for j in range(k, n):
                    A[r, j] -= f * A[k, j]
                b[r] -= f * b[k]
    x = np.zeros(n)
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, n):
            acc -= A[k, j] * x[j]
        x[k] = acc / A[k, k]
    return x


@jit
def rigid_consistent(S, c, U, paths, F, J, Q, M, out_ud, out_T, out_lam):
    """Accelerations du/dt (N, 3), tensions T (P,) and drive forces lambda (N,) consistent with
    the positions and velocities of U at the paths: the u rows with the constraints at
    acceleration level, e . (a_b - a_a) + (|dD/dt|^2 - (e . dD/dt)^2) / |D| = l'' (one linear
    solve; prescribed bodies du/dt = 0), and lambda_k = T_k - T_{k-1} - e_{k-1} . Q_b(k-1)
    - e_k . Q_a(k) at the climbers (:mod:`tts_petsc.rigid.problem`)."""
    N = S.shape[0]
    P = N - 1
    n6 = 6 * N
    Uz = U.copy()
    Uz[n6:] = 0.0
    Udz = np.zeros(U.shape[0])
    for k in range(N):
        for a in range(3):
            Udz[6 * k + a] = U[6 * k + 3 + a]
    shift = c[C_SHIFT]
    c[C_SHIFT] = 0.0
    rigid_rows(S, c, Uz, Udz, paths, F, J, Q, M, True)
    c[C_SHIFT] = shift
    n = 3 * N + P
    A = np.zeros((n, n))
    b = np.zeros(n)
    A[:3 * N, :3 * N] = M
    for k in range(N):
        for a in range(3):
            b[3 * k + a] = -F[6 * k + 3 + a]
            for i in range(P):
                A[3 * k + a, 3 * N + i] = J[6 * k + 3 + a, n6 + i]
    pdd = paths[2]
    E = np.zeros((P, 3))
    for i in range(P):
        D = np.zeros(3)
        Dd = np.zeros(3)
        for a in range(3):
            D[a] = S[i, S_DREF + a] + U[6 * (i + 1) + a] - U[6 * i + a]
            Dd[a] = U[6 * (i + 1) + 3 + a] - U[6 * i + 3 + a]
        dist = np.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2])
        ed = 0.0
        dd = 0.0
        for a in range(3):
            E[i, a] = D[a] / dist
            ed += E[i, a] * Dd[a]
            dd += Dd[a] * Dd[a]
            A[3 * N + i, 3 * i + a] = -E[i, a]
            A[3 * N + i, 3 * (i + 1) + a] = E[i, a]
        b[3 * N + i] = (pdd[i + 1] - pdd[i]) - (dd - ed * ed) / dist
    for k in range(N):
        if S[k, S_FIXED] != 0.0:
            for a in range(3):
                r = 3 * k + a
                A[r, :] = 0.0
                A[:, r] = 0.0
                A[r, r] = 1.0
                b[r] = 0.0
    z = _solve(A, b)
    for k in range(N):
        for a in range(3):
            out_ud[k, a] = z[3 * k + a]
    for i in range(P):
        out_T[i] = z[3 * N + i]
    mu = c[C_MU]
    p = paths[0]
    out_lam[:] = 0.0
    for k in range(1, N - 1):
        if S[k, S_CLIMBER] == 0.0:
            continue
        la, lb = mu * (p[k] - p[k - 1]), mu * (p[k + 1] - p[k])
        lam = out_T[k] - out_T[k - 1]
        for a in range(3):
            qb = Q[k - 1, 1, a] + la * (out_ud[k - 1, a] / 6 + out_ud[k, a] / 3)      # Q is linear in du/dt
            qa = Q[k, 0, a] + lb * (out_ud[k, a] / 3 + out_ud[k + 1, a] / 6)
            lam -= E[k - 1, a] * qb + E[k, a] * qa
        out_lam[k] = lam
