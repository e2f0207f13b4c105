r"""Gravity, written once on the compiled side: each model's potential, gradient and Hessian at a
point (one function per model), the one dispatch on the model's code (:func:`gravity_at`), and
the element's gravity by Gauss quadrature along it (:func:`element_gravity`, Eq. 16, App. D).

Every compiled pass that needs gravity calls :func:`gravity_at`: the element pass at its
quadrature points, the assembly passes at the point masses (satellites, climbers), and
:func:`gravity_points` (arrays of points, for the set-up and the outputs).

The parameters of a model sit in a float64 vector at an offset ``base``: ``params[base]`` is the
code (:attr:`tts_petsc.physics.gravity.GravityModel.code`), ``params[base + 1 :]`` what the
model's ``pack`` gave (:func:`tts_petsc.physics.gravity.packed`).  The Hessian is returned as
``K I - S`` with a scalar K and a symmetric S (upper triangle 00 01 02 11 12 22): for central
gravity K = mu / r^3 and S = 3 mu / r^5 X X^T; J2 (:func:`_j2`) adds its own K and S.
"""
from __future__ import annotations

import numpy as np

from ..gravity import CentralGravity, J2Gravity, UniformGravity
from .jit import jit
from .tuples import add_scaled6

CENTRAL, UNIFORM, J2 = CentralGravity.code, UniformGravity.code, J2Gravity.code
#: The codes :func:`gravity_at` has a branch for.
COMPILED_CODES = (CENTRAL, UNIFORM, J2)
_ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jit
def _central(params, base, X0, X1, X2, hessian):
    """phi = -mu / r + mu / R (params: mu, R)."""
    gmu = params[base + 1]
    r2 = X0 * X0 + X1 * X1 + X2 * X2
    r = np.sqrt(r2)
    phi = -gmu / r + gmu / params[base + 2]
    k1 = gmu / (r2 * r)
    if not hessian:
        return phi, k1 * X0, k1 * X1, k1 * X2, 0.0, _ZERO6
    k2 = 3.0 * gmu / (r2 * r2 * r)
    S = (k2 * X0 * X0, k2 * X0 * X1, k2 * X0 * X2, k2 * X1 * X1, k2 * X1 * X2, k2 * X2 * X2)
    return phi, k1 * X0, k1 * X1, k1 * X2, k1, S


@jit
def _uniform(params, base, X0, X1, X2, hessian):
    """phi = g z (params: g)."""
    g = params[base + 1]
    return g * X2, 0.0, 0.0, g, 0.0, _ZERO6


@jit
def _j2(params, base, X0, X1, X2, hessian):
    """phi = -mu / r + phi0 + c (3 z^2 / r^5 - 1 / r^3), c = mu J2 R_E^2 / 2, z = k . X (params:
    mu, phi0, J2 R_E^2, the pole k).  With a = 6 c z / r^5 and b = c (3 / r^5 - 15 z^2 / r^7) the
    J2 part's gradient is a k + b X and its Hessian
    b I + 6 c / r^5 k k^T - 30 c z / r^7 (k X^T + X k^T) + c (105 z^2 / r^9 - 15 / r^7) X X^T."""
    gmu = params[base + 1]
    c = 0.5 * gmu * params[base + 3]
    k = (params[base + 4], params[base + 5], params[base + 6])
    X = (X0, X1, X2)
    r2 = X0 * X0 + X1 * X1 + X2 * X2
    r = np.sqrt(r2)
    z = k[0] * X0 + k[1] * X1 + k[2] * X2
    ir2 = 1.0 / r2
    ir3 = 1.0 / (r2 * r)
    ir5 = ir3 * ir2
    ir7 = ir5 * ir2
    zz = z * z
    phi = -gmu / r + params[base + 2] + c * (3.0 * zz * ir5 - ir3)
    a = 6.0 * c * z * ir5
    K = gmu * ir3 + c * (3.0 * ir5 - 15.0 * zz * ir7)       # central mu / r^3 plus J2's b
    G0, G1, G2 = K * X0 + a * k[0], K * X1 + a * k[1], K * X2 + a * k[2]
    if not hessian:
        return phi, G0, G1, G2, 0.0, _ZERO6
    # S = 3 mu / r^5 X X^T minus the J2 Hessian's part beyond b I, in sxx X X^T + skk k k^T +
    # skx (k X^T + X k^T)
    sxx = 3.0 * gmu * ir5 - c * (105.0 * zz * ir7 * ir2 - 15.0 * ir7)
    skk = -6.0 * c * ir5
    skx = 30.0 * c * z * ir7
    S = (sxx * X[0] * X[0] + skk * k[0] * k[0] + skx * 2.0 * k[0] * X[0],
         sxx * X[0] * X[1] + skk * k[0] * k[1] + skx * (k[0] * X[1] + X[0] * k[1]),
         sxx * X[0] * X[2] + skk * k[0] * k[2] + skx * (k[0] * X[2] + X[0] * k[2]),
         sxx * X[1] * X[1] + skk * k[1] * k[1] + skx * 2.0 * k[1] * X[1],
         sxx * X[1] * X[2] + skk * k[1] * k[2] + skx * (k[1] * X[2] + X[1] * k[2]),
         sxx * X[2] * X[2] + skk * k[2] * k[2] + skx * 2.0 * k[2] * X[2])
    return phi, G0, G1, G2, K, S


@jit
def gravity_at(params, base, X0, X1, X2, hessian):
    """phi (J/kg), grad phi (3 floats, m/s^2) and, with ``hessian``, its Hessian as (K, S) (module
    docstring) at the point X (m) of the model whose code is ``params[base]``.  An unknown code
    raises ValueError: it is never run as another model."""
    code = params[base]
    if code == CENTRAL:
        return _central(params, base, X0, X1, X2, hessian)
    if code == UNIFORM:
        return _uniform(params, base, X0, X1, X2, hessian)
    if code == J2:
        return _j2(params, base, X0, X1, X2, hessian)
    raise ValueError("gravity: a model code with no branch in the compiled dispatch (kernels/gravity.py)")


@jit
def _add_sym(J, k, r0, c0, c, K, S, mirror):
    """J[k] block (r0, c0) += c (K I - S) with S symmetric (upper triangle 00 01 02 11 12 22);
    with ``mirror`` also its transpose into block (c0, r0)."""
    for i in range(3):
        for j in range(3):
            ij = i * 3 + j - (i * (i + 1)) // 2 if i <= j else j * 3 + i - (j * (j + 1)) // 2
            h = -c * S[ij]
            if i == j:
                h += c * K
            J[k, r0 + i, c0 + j] += h
            if mirror:
                J[k, c0 + j, r0 + i] += h


@jit
def element_gravity(mu_l, params, base, origin, nq, quad, qk, Oa, f, k, jac, Jq):
    """Gravity of one element, V_g = rho A l int_0^1 phi(X_a + s d) ds by Gauss quadrature: adds
    dV_g/dq into f[k] (N) and, with ``jac``, the Hessian into Jq[k] (N/m); returns V_g (J).

    qk: the element's (x_a, x_b, p_a, p_b), positions relative to O_a (Oa, 3-tuple) and O_a
    relative to the point ``origin`` (offset in params of its 3 components) of the field's
    frame; nq Gauss points and weights at offsets quad, quad + nq of params.  V_g / l does not
    depend on p, so all p-p second derivatives vanish."""
    go0 = params[origin] + Oa[0]
    go1 = params[origin + 1] + Oa[1]
    go2 = params[origin + 2] + Oa[2]
    d0, d1, d2 = qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2]
    l = qk[7] - qk[6]
    c = mu_l * l
    phisum = 0.0
    gA0 = gA1 = gA2 = gB0 = gB1 = gB2 = 0.0
    # Hessian sums over the points for the weights w (1-s)^2, w s^2, w (1-s) s (blocks a-a, b-b,
    # a-b) of H = K I - S.
    Kaa = Kbb = Kab = 0.0
    Saa, Sbb, Sab = _ZERO6, _ZERO6, _ZERO6
    for iq in range(nq):
        s = params[quad + iq]
        wq = params[quad + nq + iq]
        phi, G0, G1, G2, K, S = gravity_at(params, base, (qk[0] + s * d0) + go0, (qk[1] + s * d1) + go1,
                                           (qk[2] + s * d2) + go2, jac)
        phisum += phi * wq
        wa = wq * (1.0 - s)
        wb = wq * s
        gA0 += wa * G0
        gA1 += wa * G1
        gA2 += wa * G2
        gB0 += wb * G0
        gB1 += wb * G1
        gB2 += wb * G2
        if jac:
            waa, wbb, wab = wa * (1.0 - s), wb * s, wa * s
            Kaa += waa * K
            Kbb += wbb * K
            Kab += wab * K
            Saa = add_scaled6(Saa, waa, S)
            Sbb = add_scaled6(Sbb, wbb, S)
            Sab = add_scaled6(Sab, wab, S)
    V = c * phisum
    f[k, 0] += c * gA0
    f[k, 1] += c * gA1
    f[k, 2] += c * gA2
    f[k, 3] += c * gB0
    f[k, 4] += c * gB1
    f[k, 5] += c * gB2
    f[k, 6] += -V / l
    f[k, 7] += V / l
    if not jac:
        return V
    _add_sym(Jq, k, 0, 0, c, Kaa, Saa, False)
    _add_sym(Jq, k, 3, 3, c, Kbb, Sbb, False)
    _add_sym(Jq, k, 0, 3, c, Kab, Sab, True)
    gA = (gA0, gA1, gA2)
    gB = (gB0, gB1, gB2)
    for i in range(3):
        for col, sign in ((6, -1.0), (7, 1.0)):
            Jq[k, i, col] += sign * mu_l * gA[i]
            Jq[k, 3 + i, col] += sign * mu_l * gB[i]
            Jq[k, col, i] += sign * mu_l * gA[i]
            Jq[k, col, 3 + i] += sign * mu_l * gB[i]
    return V


@jit
def gravity_points(params, X, order):
    """phi (n,), grad phi (n, 3) and, for ``order`` 2, the Hessian (n, 3, 3) at the points X
    (n, 3) of the model packed in params (code at offset 0); what ``order`` leaves out is zero."""
    n = X.shape[0]
    phi = np.zeros(n)
    grad = np.zeros((n, 3))
    hess = np.zeros((n, 3, 3))
    for i in range(n):
        p, G0, G1, G2, K, S = gravity_at(params, 0, X[i, 0], X[i, 1], X[i, 2], order == 2)
        phi[i] = p
        if order >= 1:
            grad[i, 0], grad[i, 1], grad[i, 2] = G0, G1, G2
        if order == 2:
            hess[i, 0, 0], hess[i, 0, 1], hess[i, 0, 2] = K - S[0], -S[1], -S[2]
            hess[i, 1, 0], hess[i, 1, 1], hess[i, 1, 2] = -S[1], K - S[3], -S[4]
            hess[i, 2, 0], hess[i, 2, 1], hess[i, 2, 2] = -S[2], -S[4], K - S[5]
    return phi, grad, hess
