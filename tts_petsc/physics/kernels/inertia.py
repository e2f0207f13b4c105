r"""The element's inertia d/dt dT/dv - dT/dq (Lagrange, Eqs. 12-14, 17, App. A-B) with its exact
gradient, the extended mass matrix (Eq. 14, App. A) and the rotating frame's chain rule.

Kinetic energy of element k (linear shape functions, paper Eqs. 2-6):
T = (rho A l / 6) (|U_a|^2 + U_a . U_b + |U_b|^2) with U_n = V_n - w_n e, e = d / l,
d = x_b - x_a, l = p_b - p_a; V_n, w_n the nodes' velocities and material rates.  Lagrange's
equations of the sum of the element energies include the transport of momentum through a moving
node (README "Model notes"), so the inertia is taken from T of the whole element, not from the
paper's per-element D'Alembert form.

The velocities the inertia sees are relative to the frame origin's motion
(:func:`shifted_motion`, the frame's Coriolis and centrifugal terms):

    V_n = u_n + W x_n,      A_n = du_n/dt + 2 W u_n + W^2 x_n,      (w and dw/dt unshifted)

Derivatives (all analytic, no complex step and no differences):

* Inertia.  I depends on q only through d = x_b - x_a and l = p_b - p_a, and on the shifted
  velocities; it is linear in the shifted accelerations with the extended mass matrix M (Eq. 14,
  App. A).  Each intermediate of the inertia (e, edot, U, U_dot, P, P_dot, W = sum_n w_n P_n,
  T, dT/dl) is carried together with its gradient in the 12 variables z = (d, l, V_a, V_b, w_a,
  w_b), the chain rule written out per intermediate (hand-written forward mode, see :func:`inertia`).
  The 3-vectors among them depend on d and V_n only through multiples of the identity (their
  coefficients are functions of l and w), so a vector's gradient is 3 scalars and 3 vectors, not a
  3 x 12 block.  Then the frame:

      dI/dq_{X,n} = dI/dd (-/+) + dI/dV_n W + M[:, X_n] W^2,     dI/dp_{a,b} = -/+ dI/dl,
      dI/du_n     = dI/dV_n + M[:, X_n] 2W,                      dI/dw_n = dI/dw_n,

  evaluated as B_n = M[:, X_n] W, Jq_X = -/+ dI/dd + (dI/dV_n + B_n) W, Jv_X = dI/dV_n + 2 B_n.
"""
from __future__ import annotations

from .jit import jit
from .tuples import dot, lincomb, scaled

#: Seeds of the inertia's forward-mode gradient: z = (d, l, V_a, V_b, w_a, w_b).
NZ = 12
_ZD, _ZL, _ZVA, _ZVB, _ZWA, _ZWB = 0, 3, 4, 7, 10, 11


# -- structured gradients in z = (d, l, V_a, V_b, w_a, w_b) ----------------------------------------
# A 3-vector Y of the inertia's chain depends on d and on V_a, V_b only through multiples of the
# identity (e, edot, U, U_dot are linear in them with scalar coefficients that depend on l and w
# only), so its gradient is stored as (Y_d, Y_l, Y_Va, Y_Vb, Y_wa, Y_wb) with dY/dd = Y_d I,
# dY/dV_n = Y_Vn I (scalars) and dY/dl, dY/dw_n (3-vectors).  A scalar S has the gradient
# (S_d, S_l, S_Va, S_Vb, S_wa, S_wb) with S_d, S_Va, S_Vb 3-vectors and S_l, S_wa, S_wb scalars.
_ZERO3 = (0.0, 0.0, 0.0)


@jit
def _tlc(s, A, t, B):
    """Gradient of s Y + t Z for constant s, t."""
    return (s * A[0] + t * B[0], lincomb(s, A[1], t, B[1]), s * A[2] + t * B[2], s * A[3] + t * B[3],
            lincomb(s, A[4], t, B[4]), lincomb(s, A[5], t, B[5]))


@jit
def _tsc(s, A):
    """Gradient of s Y for a constant s."""
    return (s * A[0], scaled(s, A[1]), s * A[2], s * A[3], scaled(s, A[4]), scaled(s, A[5]))


@jit
def _tplus(A, dl, dwa, dwb):
    """Gradient A plus extra 3-vector terms in its l, w_a and w_b components."""
    return (A[0], lincomb(1.0, A[1], 1.0, dl), A[2], A[3], lincomb(1.0, A[4], 1.0, dwa), lincomb(1.0, A[5], 1.0, dwb))


@jit
def _tdot(Y, GY, Z, GZ):
    """Gradient of the scalar Y . Z from the structured gradients of Y and Z."""
    return (lincomb(GY[0], Z, GZ[0], Y), dot(GY[1], Z) + dot(Y, GZ[1]), lincomb(GY[2], Z, GZ[2], Y),
            lincomb(GY[3], Z, GZ[3], Y), dot(GY[4], Z) + dot(Y, GZ[4]), dot(GY[5], Z) + dot(Y, GZ[5]))


@jit
def _slc(s, A, t, B):
    """Gradient of s S + t R for scalars S, R and constants s, t."""
    return (lincomb(s, A[0], t, B[0]), s * A[1] + t * B[1], lincomb(s, A[2], t, B[2]), lincomb(s, A[3], t, B[3]),
            s * A[4] + t * B[4], s * A[5] + t * B[5])


@jit
def _put_vector_row(JI, row, G):
    """Rows row..row+2 of JI (8, 12) from the structured gradient G of a 3-vector."""
    for i in range(3):
        for j in range(NZ):
            JI[row + i, j] = 0.0
        JI[row + i, _ZD + i] = G[0]
        JI[row + i, _ZL] = G[1][i]
        JI[row + i, _ZVA + i] = G[2]
        JI[row + i, _ZVB + i] = G[3]
        JI[row + i, _ZWA] = G[4][i]
        JI[row + i, _ZWB] = G[5][i]


@jit
def _put_scalar_row(JI, row, G):
    for i in range(3):
        JI[row, _ZD + i] = G[0][i]
        JI[row, _ZVA + i] = G[2][i]
        JI[row, _ZVB + i] = G[3][i]
    JI[row, _ZL] = G[1]
    JI[row, _ZWA] = G[4]
    JI[row, _ZWB] = G[5]


@jit
def shifted_motion(qk, vk, ak, Oa, W, n):
    """V = u + W x and A = du/dt + 2 W u + W^2 x of node n (x = O_a + q_X), as 3-tuples;
    W is the cross-product matrix of omega as a tuple of its rows."""
    x = (qk[3 * n] + Oa[0], qk[3 * n + 1] + Oa[1], qk[3 * n + 2] + Oa[2])
    u = (vk[3 * n], vk[3 * n + 1], vk[3 * n + 2])
    Wxx = (dot(W[0], x), dot(W[1], x), dot(W[2], x))
    Wu = (dot(W[0], u), dot(W[1], u), dot(W[2], u))
    W2x = (dot(W[0], Wxx), dot(W[1], Wxx), dot(W[2], Wxx))
    V = (u[0] + Wxx[0], u[1] + Wxx[1], u[2] + Wxx[2])
    A = (ak[3 * n] + 2.0 * Wu[0] + W2x[0], ak[3 * n + 1] + 2.0 * Wu[1] + W2x[1],
         ak[3 * n + 2] + 2.0 * Wu[2] + W2x[2])
    return V, A


@jit
def inertia(mu_l, qk, Va, Vb, wa, wb, Aa, Ab, za, zb, f, k, jac, JI):
    r"""Inertia d/dt dT/dv - dT/dq of one element (element.inertia) from the shifted velocities
    V_n, w_n and accelerations A_n, z_n = dw_n/dt, into f[k]; with ``jac`` also its gradient
    JI (8, 12) in z."""
    l = qk[7] - qk[6]
    e = ((qk[3] - qk[0]) / l, (qk[4] - qk[1]) / l, (qk[5] - qk[2]) / l)
    ldot = wb - wa
    edot = ((Vb[0] - Va[0] - ldot * e[0]) / l, (Vb[1] - Va[1] - ldot * e[1]) / l,
            (Vb[2] - Va[2] - ldot * e[2]) / l)
    Ua = lincomb(1.0, Va, -wa, e)
    Ub = lincomb(1.0, Vb, -wb, e)
    Uda = (Aa[0] - za * e[0] - wa * edot[0], Aa[1] - za * e[1] - wa * edot[1], Aa[2] - za * e[2] - wa * edot[2])
    Udb = (Ab[0] - zb * e[0] - wb * edot[0], Ab[1] - zb * e[1] - wb * edot[1], Ab[2] - zb * e[2] - wb * edot[2])
    m = mu_l * l / 6.0
    mdot = mu_l * ldot / 6.0
    sU = lincomb(1.0, Ua, 1.0, Ub)
    sUd = lincomb(1.0, Uda, 1.0, Udb)
    MUa, MUb = lincomb(1.0, Ua, 1.0, sU), lincomb(1.0, Ub, 1.0, sU)          # [[2, 1], [1, 2]] U
    MUda, MUdb = lincomb(1.0, Uda, 1.0, sUd), lincomb(1.0, Udb, 1.0, sUd)
    Pa, Pb = scaled(m, MUa), scaled(m, MUb)           # dT/dU_n
    Pda, Pdb = lincomb(mdot, MUa, m, MUda), lincomb(mdot, MUb, m, MUdb)
    Wv = lincomb(wa, Pa, wb, Pb)                                          # -dT/de
    T = 0.5 * (dot(Ua, Pa) + dot(Ub, Pb))
    dT_dl = (T + dot(Wv, e)) / l
    Wl = (Wv[0] / l, Wv[1] / l, Wv[2] / l)
    for i in range(3):
        f[k, i] = Pda[i] - Wl[i]
        f[k, 3 + i] = Pdb[i] + Wl[i]
    f[k, 6] = -(dot(edot, Pa) + dot(e, Pda)) + dT_dl
    f[k, 7] = -(dot(edot, Pb) + dot(e, Pdb)) - dT_dl
    if not jac:
        return
    # -- the same chain, differentiated intermediate by intermediate ----------------------------
    il = 1.0 / l
    c6 = mu_l / 6.0                                                    # dm/dl = -dmdot/dw_a
    Ge = (il, scaled(-il, e), 0.0, 0.0, _ZERO3, _ZERO3)        # de/dd = I/l, de/dl = -e/l
    Gedot = (-ldot * il * il, lincomb(ldot * il * il, e, -il, edot), -il, il,
             scaled(il, e), scaled(-il, e))
    me = scaled(-1.0, e)
    GUa = (-wa * il, scaled(wa * il, e), 1.0, 0.0, me, _ZERO3)
    GUb = (-wb * il, scaled(wb * il, e), 0.0, 1.0, _ZERO3, me)
    # U_dot_n = A_n - z_n e - w_n edot (A_n held fixed: its q- and v-dependence is the frame's).
    GUda = _tplus(_tlc(-za, Ge, -wa, Gedot), _ZERO3, scaled(-1.0, edot), _ZERO3)
    GUdb = _tplus(_tlc(-zb, Ge, -wb, Gedot), _ZERO3, _ZERO3, scaled(-1.0, edot))
    GMUa, GMUb = _tlc(2.0, GUa, 1.0, GUb), _tlc(1.0, GUa, 2.0, GUb)
    GMUda, GMUdb = _tlc(2.0, GUda, 1.0, GUdb), _tlc(1.0, GUda, 2.0, GUdb)
    # P_n = m MU_n,  P_dot_n = mdot MU_n + m MU_dot_n  (m = mu_l l/6, mdot = mu_l (w_b - w_a)/6).
    GPa = _tplus(_tsc(m, GMUa), scaled(c6, MUa), _ZERO3, _ZERO3)
    GPb = _tplus(_tsc(m, GMUb), scaled(c6, MUb), _ZERO3, _ZERO3)
    GPda = _tplus(_tlc(mdot, GMUa, m, GMUda), scaled(c6, MUda),
                  scaled(-c6, MUa), scaled(c6, MUa))
    GPdb = _tplus(_tlc(mdot, GMUb, m, GMUdb), scaled(c6, MUdb),
                  scaled(-c6, MUb), scaled(c6, MUb))
    # W = w_a P_a + w_b P_b,  W / l.
    GW = _tplus(_tlc(wa, GPa, wb, GPb), _ZERO3, Pa, Pb)
    GWl = _tplus(_tsc(il, GW), scaled(-il, Wl), _ZERO3, _ZERO3)
    _put_vector_row(JI, 0, _tlc(1.0, GPda, -1.0, GWl))
    _put_vector_row(JI, 3, _tlc(1.0, GPdb, 1.0, GWl))
    # T = (U_a . P_a + U_b . P_b) / 2,  dT/dl = (T + W . e) / l.
    GT = _slc(0.5, _tdot(Ua, GUa, Pa, GPa), 0.5, _tdot(Ub, GUb, Pb, GPb))
    Gs = _slc(il, GT, il, _tdot(Wv, GW, e, Ge))
    GdTdl = (Gs[0], Gs[1] - il * dT_dl, Gs[2], Gs[3], Gs[4], Gs[5])
    # p rows: -(edot . P_n + e . P_dot_n) +- dT/dl.
    Gpa = _slc(-1.0, _tdot(edot, Gedot, Pa, GPa), -1.0, _tdot(e, Ge, Pda, GPda))
    Gpb = _slc(-1.0, _tdot(edot, Gedot, Pb, GPb), -1.0, _tdot(e, Ge, Pdb, GPdb))
    _put_scalar_row(JI, 6, _slc(1.0, Gpa, 1.0, GdTdl))
    _put_scalar_row(JI, 7, _slc(1.0, Gpb, -1.0, GdTdl))


@jit
def mass_unit(mu_l, l):
    """c = rho A l / 6 (kg) of an element of material length l (m; or an array of them): the
    translational blocks of its mass matrix are 2 c (own node) and c (other node), Eq. 14."""
    return mu_l * l / 6.0


@jit
def mass_matrix(mu_l, qk, M, k):
    """Extended mass matrix (Eq. 14 / App. A) of one element into M[k]."""
    l = qk[7] - qk[6]
    c = mass_unit(mu_l, l)
    e = ((qk[3] - qk[0]) / l, (qk[4] - qk[1]) / l, (qk[5] - qk[2]) / l)
    ee = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    for i in range(8):
        for j in range(8):
            M[k, i, j] = 0.0
    for i in range(3):
        M[k, i, i] = M[k, 3 + i, 3 + i] = 2.0 * c
        M[k, i, 3 + i] = M[k, 3 + i, i] = c
        M[k, i, 6] = M[k, 6, i] = -2.0 * c * e[i]
        M[k, i, 7] = M[k, 7, i] = -c * e[i]
        M[k, 3 + i, 6] = M[k, 6, 3 + i] = -c * e[i]
        M[k, 3 + i, 7] = M[k, 7, 3 + i] = -2.0 * c * e[i]
    M[k, 6, 6] = M[k, 7, 7] = 2.0 * c * ee
    M[k, 6, 7] = M[k, 7, 6] = c * ee


@jit
def frame_chain(JI, M, W, Jq, Jv, k):
    """Inertia Jacobians in (q, v) from its gradient JI in z (see the module docstring):
    with B_n = M[:, X_n] W,  Jq[:, X_n] = -/+ dI/dd + (dI/dV_n + B_n) W  (= dI/dV_n W + M_X W^2),
    Jv[:, X_n] = dI/dV_n + 2 B_n,  Jq[:, p] = -/+ dI/dl,  Jv[:, w_n] = dI/dw_n."""
    for r in range(8):
        for n in range(2):
            sign = -1.0 if n == 0 else 1.0
            c0 = 3 * n
            m = (M[k, r, c0], M[k, r, c0 + 1], M[k, r, c0 + 2])
            j = (JI[r, _ZVA + c0], JI[r, _ZVA + c0 + 1], JI[r, _ZVA + c0 + 2])
            B = (m[0] * W[0][0] + m[1] * W[1][0] + m[2] * W[2][0],
                 m[0] * W[0][1] + m[1] * W[1][1] + m[2] * W[2][1],
                 m[0] * W[0][2] + m[1] * W[1][2] + m[2] * W[2][2])
            y = (j[0] + B[0], j[1] + B[1], j[2] + B[2])
            for c in range(3):
                Jv[k, r, c0 + c] = j[c] + 2.0 * B[c]
                Jq[k, r, c0 + c] = sign * JI[r, _ZD + c] + (y[0] * W[0][c] + y[1] * W[1][c] + y[2] * W[2][c])
        Jq[k, r, 6] = -JI[r, _ZL]
        Jq[k, r, 7] = JI[r, _ZL]
        Jv[k, r, 6] = JI[r, _ZWA]
        Jv[k, r, 7] = JI[r, _ZWB]



@jit
def kinetic_energy(mu_l, qk, vk):
    """T = (rho A l / 6) (|U_a|^2 + U_a . U_b + |U_b|^2), U_n = v_n - w_n e, of one element (J),
    velocities as given (no frame shift): the energy whose Lagrange derivative :func:`inertia`
    is."""
    l = qk[7] - qk[6]
    e = ((qk[3] - qk[0]) / l, (qk[4] - qk[1]) / l, (qk[5] - qk[2]) / l)
    Ua = lincomb(1.0, (vk[0], vk[1], vk[2]), -vk[6], e)
    Ub = lincomb(1.0, (vk[3], vk[4], vk[5]), -vk[7], e)
    return mu_l * l / 6.0 * (dot(Ua, Ua) + dot(Ua, Ub) + dot(Ub, Ub))
