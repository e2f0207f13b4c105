r"""The element of two nodes without a moving material point (w_a = w_b = 0, dw/dt = 0: no climber
on either, the tether's normal nodes): a plain Lagrangian two-node element, the same element as
:func:`~tts_petsc.physics.kernels.element.element_terms` computes (the same f, Jq, Jv, M to
round-off, ``tests/verification/test_lagrangian_elements.py``) at a fraction of its cost.

Only the inertia differs from the general kernel's route: at w = 0 the chain of :mod:`.inertia`
collapses to closed forms (c = rho A l / 6, c6 = rho A / 6, d = x_b - x_a, e = d / l, shifted
velocities V_n and accelerations A_n of :func:`~.inertia.shifted_motion`, g = V_b - V_a,
MUa = 2 V_a + V_b, MUb = V_a + 2 V_b, Ma = 2 A_a + A_b, Mb = A_a + 2 A_b):

    f_Xa = c Ma,   f_Xb = c Mb,   f_pa = c6 (3 |V_a|^2 - d . Ma),   f_pb = -c6 (3 |V_b|^2 + d . Mb)

(the consistent mass, and the material rows of Eq. 17 at w = 0), with their gradient in
z = (d, l, V_a, V_b, w_a, w_b): the X rows depend on l only (dI/dl = c6 Ma, c6 Mb) and on w
(dI_Xa/dw = (-2 c6 MUb, -2 c6 g), dI_Xb/dw = (-2 c6 g, 2 c6 MUa)); the p rows on d (-c6 Ma,
-c6 Mb), on V_a (6 c6 V_a, row a), V_b (-6 c6 V_b, row b) and on w (2 c6 (d . g) / l times
[[2, 1], [1, 2]]).  The rotating frame's chain (:func:`~.inertia.frame_chain`) and the other
terms (frame potential, strain law, gravity, damping) are the general kernel's own functions.
"""
from __future__ import annotations

from .element import ENGINEERING, EA, ETA, GRAVITY, MU_L, NQ, ORIGIN, QUAD, STRAIN
from .element import _damping_engineering, _damping_green, _elastic, _frame_potential
from .gravity import element_gravity
from .inertia import mass_matrix, shifted_motion
from .jit import jit

__all__ = ["is_lagrangian", "lagrangian_terms"]


@jit
def is_lagrangian(vk, ak):
    """Whether an element (its v and a, 8-tuples) has no moving material point: w_a = w_b = 0 and
    dw_a/dt = dw_b/dt = 0 exactly (the state decides, not the mesh: a climber at rest counts)."""
    return vk[6] == 0.0 and vk[7] == 0.0 and ak[6] == 0.0 and ak[7] == 0.0


@jit
def _times_w(y0, y1, y2, W):
    """The row vector y W (3-tuple) for the cross-product matrix W (a tuple of its rows)."""
    return (y0 * W[0][0] + y1 * W[1][0] + y2 * W[2][0], y0 * W[0][1] + y1 * W[1][1] + y2 * W[2][1],
            y0 * W[0][2] + y1 * W[1][2] + y2 * W[2][2])


@jit
def _inertia_jacobian(c, c6, e, Va, Vb, Ma, Mb, dg_l, W, Jq, Jv, k):
    """The inertia's Jq[k], Jv[k] (every entry written) at w = 0: the closed-form gradient of the
    module docstring through the frame's chain (B_n = M[:, X_n] W, Jv_X = dI/dV_n + 2 B_n,
    Jq_X = -/+ dI/dd + (dI/dV_n + B_n) W)."""
    for i in range(3):
        Wi = W[i]
        W2i = _times_w(Wi[0], Wi[1], Wi[2], W)          # row i of W^2
        for j in range(3):
            # X rows: the translational mass c [[2, 1], [1, 2]], no d or V dependence
            Jv[k, i, j] = 4.0 * c * Wi[j]
            Jv[k, i, 3 + j] = 2.0 * c * Wi[j]
            Jv[k, 3 + i, j] = 2.0 * c * Wi[j]
            Jv[k, 3 + i, 3 + j] = 4.0 * c * Wi[j]
            Jq[k, i, j] = 2.0 * c * W2i[j]
            Jq[k, i, 3 + j] = c * W2i[j]
            Jq[k, 3 + i, j] = c * W2i[j]
            Jq[k, 3 + i, 3 + j] = 2.0 * c * W2i[j]
        Jq[k, i, 6] = -c6 * Ma[i]
        Jq[k, i, 7] = c6 * Ma[i]
        Jq[k, 3 + i, 6] = -c6 * Mb[i]
        Jq[k, 3 + i, 7] = c6 * Mb[i]
        g = Vb[i] - Va[i]
        Jv[k, i, 6] = -2.0 * c6 * (Va[i] + 2.0 * Vb[i])
        Jv[k, i, 7] = -2.0 * c6 * g
        Jv[k, 3 + i, 6] = -2.0 * c6 * g
        Jv[k, 3 + i, 7] = 2.0 * c6 * (2.0 * Va[i] + Vb[i])
    # p rows: M[6, X] = (-2 c e, -c e), M[7, X] = (-c e, -2 c e)
    eW = _times_w(e[0], e[1], e[2], W)
    ya = (6.0 * c6 * Va[0] - 2.0 * c * eW[0], 6.0 * c6 * Va[1] - 2.0 * c * eW[1], 6.0 * c6 * Va[2] - 2.0 * c * eW[2])
    yb = (-6.0 * c6 * Vb[0] - 2.0 * c * eW[0], -6.0 * c6 * Vb[1] - 2.0 * c * eW[1],
          -6.0 * c6 * Vb[2] - 2.0 * c * eW[2])
    ya_W = _times_w(ya[0], ya[1], ya[2], W)
    yb_W = _times_w(yb[0], yb[1], yb[2], W)
    eWW = _times_w(eW[0], eW[1], eW[2], W)
    for j in range(3):
        Jv[k, 6, j] = 6.0 * c6 * Va[j] - 4.0 * c * eW[j]
        Jv[k, 6, 3 + j] = -2.0 * c * eW[j]
        Jv[k, 7, j] = -2.0 * c * eW[j]
        Jv[k, 7, 3 + j] = -6.0 * c6 * Vb[j] - 4.0 * c * eW[j]
        Jq[k, 6, j] = c6 * Ma[j] + ya_W[j]
        Jq[k, 6, 3 + j] = -c6 * Ma[j] - c * eWW[j]
        Jq[k, 7, j] = c6 * Mb[j] - c * eWW[j]
        Jq[k, 7, 3 + j] = -c6 * Mb[j] + yb_W[j]
    for r in (6, 7):
        Jq[k, r, 6] = 0.0
        Jq[k, r, 7] = 0.0
    Jv[k, 6, 6] = Jv[k, 7, 7] = 4.0 * c6 * dg_l
    Jv[k, 6, 7] = Jv[k, 7, 6] = 2.0 * c6 * dg_l


@jit
def lagrangian_inertia(mu_l, qk, vk, ak, Oak, W, jac, f, Jq, Jv, M, k):
    """The inertia of an element with w = 0 and dw/dt = 0 (:func:`is_lagrangian`; module
    docstring): f[k] (N, every entry written) and, with ``jac``, Jq[k], Jv[k] (the frame's
    chain included, every entry written) and M[k] (:func:`~.inertia.mass_matrix`)."""
    Va, Aa = shifted_motion(qk, vk, ak, Oak, W, 0)
    Vb, Ab = shifted_motion(qk, vk, ak, Oak, W, 1)
    l = qk[7] - qk[6]
    c = mu_l * l / 6.0
    c6 = mu_l / 6.0
    d = (qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2])
    Ma = (Aa[0] + (Aa[0] + Ab[0]), Aa[1] + (Aa[1] + Ab[1]), Aa[2] + (Aa[2] + Ab[2]))
    Mb = (Ab[0] + (Aa[0] + Ab[0]), Ab[1] + (Aa[1] + Ab[1]), Ab[2] + (Aa[2] + Ab[2]))
    for i in range(3):
        f[k, i] = c * Ma[i]
        f[k, 3 + i] = c * Mb[i]
    VaVa = Va[0] * Va[0] + Va[1] * Va[1] + Va[2] * Va[2]
    VbVb = Vb[0] * Vb[0] + Vb[1] * Vb[1] + Vb[2] * Vb[2]
    f[k, 6] = c6 * (3.0 * VaVa - (d[0] * Ma[0] + d[1] * Ma[1] + d[2] * Ma[2]))
    f[k, 7] = -c6 * (3.0 * VbVb + (d[0] * Mb[0] + d[1] * Mb[1] + d[2] * Mb[2]))
    if not jac:
        return
    mass_matrix(mu_l, qk, M, k)
    e = (d[0] / l, d[1] / l, d[2] / l)
    dg_l = (d[0] * (Vb[0] - Va[0]) + d[1] * (Vb[1] - Va[1]) + d[2] * (Vb[2] - Va[2])) / l
    _inertia_jacobian(c, c6, e, Va, Vb, Ma, Mb, dg_l, W, Jq, Jv, k)


@jit
def lagrangian_terms(qk, vk, ak, Oak, params, W, jac, f, Jq, Jv, M, k, H4):
    """:func:`~tts_petsc.physics.kernels.element.element_terms` for an element with w = 0 and
    dw/dt = 0 (:func:`is_lagrangian`; for any other element its results are wrong): f[k] and,
    with ``jac``, Jq[k], Jv[k], M[k], every entry overwritten; H4 (4, 4) scratch.  The terms
    after the inertia are the general kernel's, in its order."""
    mu_l, EA_, eta, law = params[MU_L], params[EA], params[ETA], params[STRAIN]
    lagrangian_inertia(mu_l, qk, vk, ak, Oak, W, jac, f, Jq, Jv, M, k)
    _frame_potential(mu_l, params, qk, Oak, f, k, jac, Jq)
    _elastic(EA_, law, qk, f, k, jac, Jq, H4)
    element_gravity(mu_l, params, GRAVITY, ORIGIN, int(params[NQ]), QUAD, qk, Oak, f, k, jac, Jq)
    if eta > 0.0:
        if law == ENGINEERING:
            _damping_engineering(EA_, eta, qk, vk, f, k, jac, Jq, Jv, H4)
        else:
            _damping_green(EA_, eta, qk, vk, f, k, jac, Jq, Jv, H4)
