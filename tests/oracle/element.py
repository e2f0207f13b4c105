r"""The oracle's two-node NPFEM-ALE tether element: kinetic, strain and gravity terms, vectorised over
elements (numpy; the package's definition is tts_petsc/physics/kernels).

Each element k joins nodes a = k and b = k+1. Its generalised coordinates are
``q = (X_a, X_b, p_a, p_b)`` (8 values: nodal positions in the Earth-centred inertial frame, m,
and nodal material coordinates, m) and its generalised velocities ``v = (V_a, V_b, w_a, w_b)``.
With ``l = p_b - p_a``, ``d = X_b - X_a``, ``e = d / l`` (= X', paper Eq. 18) and the linear
shape functions N1 = 1 - s, N2 = s (s = (p - p_a)/l, paper Eqs. 2-4), the velocity of the
material point p is (paper Eq. 6, with dN/dp_k X_a = -N1 X')

    v(p) = N1 U_a + N2 U_b,   U_a = V_a - w_a e,   U_b = V_b - w_b e.

Kinetic energy:   T = (rho A l / 6) (|U_a|^2 + U_a.U_b + |U_b|^2).  Its Hessian in v is the extended
8x8 mass matrix of Eq. 14 / App. A (rank 6: U_a = U_b = 0 has a two-dimensional solution).

Strain energy:    E_s = (E A l / 2) max(eps, 0)^2,  eps = (|d|^2 - l^2) / (2 l^2)  (Green strain,
Eq. 18, element-uniform, zero tension when slack), or eps = lambda - 1 with the stretch
lambda = |d| / l (``law="engineering"``: tension E A eps, as mooring codes).

Gravity:          V_g = rho A l int_0^1 phi(X_a + s d) ds  (Gauss quadrature, Eq. 16 / App. D).

Equations of motion are Lagrange's equations of the whole tether,
``d/dt dT/dv - dT/dq + dE_s/dq + dV_g/dq = generalised constraint forces``.  The inertia part
``d/dt dT/dv - dT/dq = M(q) a + c(q, v)`` is the paper's ``M_e X_e'' + Q_p`` (Eqs. 13, 17, App. B).

Where this differs from the paper (derived here; see README "Model notes"):

* The paper evaluates Eq. 15 and Eq. 17 element by element at a fixed xi-domain (D'Alembert per
  element).  Material flowing through a moving node then carries strain energy (E A eps^2 / 2 per
  unit length) and, at a kink, momentum across the node that Eqs. 15/17 do not account for, so the
  power of the multipliers would not close the energy balance.  Lagrange's equations of the sum of
  the element energies (used here) include these terms: the p-component of the elastic force is
  ``dE_s/dl = E A eps (eps/2 - |e|^2)`` instead of ``-E A eps |e|^2``, and the inertia includes the
  ``rho A w^2 (X'_{k+1} - X'_k)`` reaction at a kinked moving node.  Both vanish as eps -> 0 and for
  a straight tether, and the energy balance dE/dt = sum_j lambda_j dp_j/dt holds exactly.
* Appendix A, Eq. A.1: the third row starts with M_13^T, not M_12^T; App. B Eq. B.9 is Q^{2,3}.

All functions take arrays with a leading element axis and are complex-safe (no conj, no abs on
inputs), so that their derivatives can be taken by complex-step differentiation.
"""
from __future__ import annotations

import functools

import numpy as np


#: Local dof order of the 8 element coordinates: X_a (0:3), X_b (3:6), p_a (6), p_b (7).
XA, XB, PA, PB = slice(0, 3), slice(3, 6), 6, 7


def _dot(x, y):
    """Row-wise dot product of (..., 3) arrays without complex conjugation."""
    return (x * y).sum(axis=-1)


def split(q):
    """Split (ne, 8) coordinates into X_a, X_b, p_a, p_b."""
    return q[:, XA], q[:, XB], q[:, PA], q[:, PB]


def inertia(mu_l, q, v, a):
    """Generalised inertia force ``d/dt dT/dv - dT/dq`` of each element (Lagrange, Eqs. 12-14, 17).

    Parameters
    ----------
    mu_l : float
        Linear density rho A, kg/m.
    q, v, a : (ne, 8) arrays
        Coordinates (m), velocities (m/s) and their time derivatives (m/s^2) in local order.

    Returns
    -------
    (ne, 8) array, N.
    """
    ne = q.shape[0]
    l = q[:, PB] - q[:, PA]
    e = (q[:, XB] - q[:, XA]) / l[:, None]
    V = v[:, 0:6].reshape(ne, 2, 3)                   # nodes a, b stacked
    w = v[:, 6:8]
    A = a[:, 0:6].reshape(ne, 2, 3)
    z = a[:, 6:8]
    ldot = w[:, 1] - w[:, 0]
    edot = ((V[:, 1] - V[:, 0]) - ldot[:, None] * e) / l[:, None]
    U = V - w[:, :, None] * e[:, None, :]
    U_dot = A - z[:, :, None] * e[:, None, :] - w[:, :, None] * edot[:, None, :]
    m = (mu_l * l / 6.0)[:, None, None]
    mdot = (mu_l * ldot / 6.0)[:, None, None]
    # [[2, 1], [1, 2]] acting on the node axis: U + (U_a + U_b).
    MU = U + U.sum(axis=1, keepdims=True)
    P = m * MU                                        # dT/dU_a, dT/dU_b
    P_dot = mdot * MU + m * (U_dot + U_dot.sum(axis=1, keepdims=True))
    W = (w[:, :, None] * P).sum(axis=1)               # -dT/de
    T = 0.5 * (U * P).sum(axis=(1, 2))
    dT_dl = (T + _dot(W, e)) / l                      # dT/dl at fixed X, v
    Wl = W / l[:, None]
    out = np.empty(q.shape, dtype=np.result_type(q, v, a))
    out[:, XA] = P_dot[:, 0] - Wl
    out[:, XB] = P_dot[:, 1] + Wl
    proj = -((edot[:, None, :] * P).sum(axis=-1) + (e[:, None, :] * P_dot).sum(axis=-1))
    out[:, PA] = proj[:, 0] + dT_dl
    out[:, PB] = proj[:, 1] - dT_dl
    return out


def mass_matrix(mu_l, q):
    """Extended element mass matrix ``d(inertia)/da`` (Eq. 14, App. A), shape (ne, 8, 8), kg."""
    Xa, Xb, pa, pb = split(q)
    l = pb - pa
    e = (Xb - Xa) / l[:, None]
    m = mu_l * l
    ne = q.shape[0]
    # Basis: U_a = J_a v, U_b = J_b v with J_a = [I, 0, -e, 0], J_b = [0, I, 0, -e].
    Ja = np.zeros((ne, 3, 8))
    Jb = np.zeros((ne, 3, 8))
    eye = np.eye(3)
    Ja[:, :, XA] = eye
    Jb[:, :, XB] = eye
    Ja[:, :, PA] = -e
    Jb[:, :, PB] = -e
    Maa = np.einsum("kia,kib->kab", Ja, Ja)
    Mbb = np.einsum("kia,kib->kab", Jb, Jb)
    Mab = np.einsum("kia,kib->kab", Ja, Jb)
    return (m / 6.0)[:, None, None] * (2.0 * Maa + 2.0 * Mbb + Mab + Mab.transpose(0, 2, 1))


def _nodal_material_velocities(q, v):
    """Element length l, nodal positions and the material velocities U_a, U_b at the nodes."""
    Xa, Xb, pa, pb = split(q)
    l = pb - pa
    e = (Xb - Xa) / l[:, None]
    return l, Xa, Xb, v[:, XA] - v[:, PA][:, None] * e, v[:, XB] - v[:, PB][:, None] * e


def kinetic_energy(mu_l, q, v):
    """Kinetic energy of each element, J."""
    l, Xa, Xb, Ua, Ub = _nodal_material_velocities(q, v)
    return mu_l * l / 6.0 * (_dot(Ua, Ua) + _dot(Ua, Ub) + _dot(Ub, Ub))


def strain(q, law="green"):
    """Strain of each element, computed from the difference vector (no cancellation of orbit-sized
    coordinates): Green (Eq. 18), or engineering lambda - 1 = sqrt(1 + 2 eps_G) - 1, written
    2 eps_G / (1 + sqrt(1 + 2 eps_G)) (no cancellation at small strain either)."""
    Xa, Xb, pa, pb = split(q)
    d = Xb - Xa
    l = pb - pa
    green = (_dot(d, d) - l * l) / (2.0 * l * l)
    if law == "engineering":
        return 2.0 * green / (1.0 + np.sqrt(1.0 + 2.0 * green))
    return green


def tension(EA, q, law="green"):
    """Axial force of each element, N, for eps > 0, 0 when slack: Green E A eps |X'| (2nd
    Piola-Kirchhoff stress times the stretch), engineering E A eps."""
    eps = strain(q, law)
    if law == "engineering":
        return EA * np.maximum(eps, 0.0)
    return EA * np.maximum(eps, 0.0) * np.sqrt(1.0 + 2.0 * eps)


def strain_energy(EA, q, law="green"):
    """Strain energy of each element, J: E A l max(eps, 0)^2 / 2."""
    eps = np.maximum(strain(q, law), 0.0)
    l = q[:, PB] - q[:, PA]
    return 0.5 * EA * l * eps * eps


def elastic(EA, q, hessian=True, law="green"):
    """Gradient ``dE_s/dq`` (ne, 8) and Hessian (ne, 8, 8; None unless ``hessian``) of the strain
    energy (Eqs. 15, 18, App. C with the transported-energy correction of the module docstring),
    N and N/m."""
    if law == "engineering":
        return _elastic_engineering(EA, q, hessian)
    Xa, Xb, pa, pb = split(q)
    d = Xb - Xa
    l = pb - pa
    dd = _dot(d, d)
    eps = (dd - l * l) / (2.0 * l * l)
    taut = eps > 0.0
    ep = np.where(taut, eps, 0.0)
    chi = taut.astype(float)
    l2 = l * l
    # Gradient in (d, l):  dE/dd = E A eps d / l,  dE/dl = E A eps^2 / 2 + E A l eps deps/dl.
    deps_dl = -dd / (l2 * l)
    g_d = (EA * ep / l)[:, None] * d
    g_l = 0.5 * EA * ep * ep + EA * l * ep * deps_dl
    if not hessian:
        return _from_dl(g_d, g_l), None
    # Hessian in (d, l).
    H_dd = (EA * chi / (l2 * l))[:, None, None] * (d[:, :, None] * d[:, None, :]) \
        + (EA * ep / l)[:, None, None] * np.eye(3)
    H_dl = (-EA * (chi * dd / (l2 * l2) + ep / l2))[:, None] * d
    H_ll = EA * (ep * dd / (l2 * l) + chi * dd * dd / (l2 * l2 * l))
    return _from_dl(g_d, g_l), _hessian_from_dl(H_dd, H_dl, H_ll)


def _elastic_engineering(EA, q, hessian):
    """:func:`elastic` of the engineering law, E_s = E A l eps^2 / 2, eps = lambda - 1 > 0 (lambda
    = |d| / l): with the unit vector n = d / |d|, dE/dd = E A eps n, dE/dl = -E A (lambda^2 - 1) / 2
    = -E A eps (eps + 2) / 2; d2E/dd2 = E A (n n^T / l + eps (I - n n^T) / |d|),
    d2E/dd dl = -E A lambda n / l, d2E/dl2 = E A lambda^2 / l."""
    Xa, Xb, pa, pb = split(q)
    d = Xb - Xa
    l = pb - pa
    r = np.sqrt(_dot(d, d))
    n = d / r[:, None]
    eps = strain(q, "engineering")
    taut = (eps > 0.0).astype(float)
    eps = taut * eps
    lam = 1.0 + eps
    g_d = (EA * eps)[:, None] * n
    g_l = -0.5 * EA * eps * (eps + 2.0)
    if not hessian:
        return _from_dl(g_d, g_l), None
    nn = n[:, :, None] * n[:, None, :]
    H_dd = (EA * taut / l)[:, None, None] * nn + (EA * eps / r)[:, None, None] * (np.eye(3) - nn)
    H_dl = (-EA * taut * lam / l)[:, None] * n
    H_ll = EA * taut * lam * lam / l
    return _from_dl(g_d, g_l), _hessian_from_dl(H_dd, H_dl, H_ll)


def _from_dl(g_d, g_l):
    """The (ne, 8) gradient of its (d, l) components."""
    grad = np.empty((len(g_l), 8), dtype=np.result_type(g_d, g_l))
    grad[:, XA] = -g_d
    grad[:, XB] = g_d
    grad[:, PA] = -g_l
    grad[:, PB] = g_l
    return grad


def _hessian_from_dl(H_dd, H_dl, H_ll):
    """The (ne, 8, 8) Hessian of its (d, l) blocks."""
    H = np.zeros((len(H_ll), 4, 4))
    H[:, 0:3, 0:3] = H_dd
    H[:, 0:3, 3] = H_dl
    H[:, 3, 0:3] = H_dl
    H[:, 3, 3] = H_ll
    return _B_DL.T @ H @ _B_DL


#: Maps element coordinates q to (d, l): d = X_b - X_a, l = p_b - p_a.
_B_DL = np.zeros((4, 8))
_B_DL[0:3, 0:3] = -np.eye(3)
_B_DL[0:3, 3:6] = np.eye(3)
_B_DL[3, 6] = -1.0
_B_DL[3, 7] = 1.0


def damping_force(EA, eta, q, v, law="green"):
    """Kelvin-Voigt damping ``dD/dv`` (ne, 8), N, from the Rayleigh function
    D = eta E A l epsdot^2 / 2, epsdot the law's material strain rate (Green: e . edot;
    engineering: d|e|/dt = e . edot / |e|), taut or slack.  Complex-safe."""
    Xa, Xb, pa, pb = split(q)
    l = pb - pa
    e = (Xb - Xa) / l[:, None]
    ldot = v[:, PB] - v[:, PA]
    edot = ((v[:, XB] - v[:, XA]) - ldot[:, None] * e) / l[:, None]
    if law == "engineering":
        # The Rayleigh function's gradient in (ddot, ldot) is l eta E A epsdot depsdot/d(ddot, ldot),
        # with depsdot/dddot = e / (|e| l) and depsdot/dldot = -|e| / l.
        norm_e = np.sqrt(_dot(e, e))
        epsdot = _dot(e, edot) / norm_e
        f_d = (eta * EA * epsdot / norm_e)[:, None] * e
        f_l = -eta * EA * epsdot * norm_e
    else:
        epsdot = _dot(e, edot)
        f_d = (eta * EA * epsdot)[:, None] * e               # dD/d(ddot)
        f_l = -eta * EA * epsdot * _dot(e, e)                # dD/d(ldot)
    out = np.empty(q.shape, dtype=np.result_type(q, v))
    out[:, XA] = -f_d
    out[:, XB] = f_d
    out[:, PA] = -f_l
    out[:, PB] = f_l
    return out


@functools.lru_cache(maxsize=None)
def gauss_points(n):
    """Gauss-Legendre points and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def gravity(mu_l, field, q, quadrature, origin=None, hessian=True):
    """Gravity potential V_g (ne,), gradient dV_g/dq (ne, 8) and Hessian (ne, 8, 8; None unless
    ``hessian``) of each element (Eq. 16, App. D), by Gauss quadrature along the element.

    ``field`` provides ``potential(X)``, ``gradient(X)`` (= -acceleration) and ``hessian(X)``;
    positions in q are relative to ``origin`` (default 0).
    V_g / l does not depend on p, so all p-p second derivatives vanish.
    """
    s, wq = gauss_points(quadrature)
    Xa, Xb, pa, pb = split(q)
    l = pb - pa
    d = Xb - Xa
    Xg = Xa[:, None, :] + s[None, :, None] * d[:, None, :]        # (ne, nq, 3)
    if origin is not None:
        Xg = Xg + origin
    phi = field.potential(Xg)                                      # (ne, nq)
    gphi = field.gradient(Xg)                                      # (ne, nq, 3)
    c = mu_l * l
    V = c * (phi @ wq)
    wa_ = wq * (1.0 - s)
    wb_ = wq * s
    gA = np.einsum("q,kqi->ki", wa_, gphi)          # per unit mass-length, times c below
    gB = np.einsum("q,kqi->ki", wb_, gphi)
    ne = q.shape[0]
    grad = np.empty((ne, 8))
    grad[:, XA] = c[:, None] * gA
    grad[:, XB] = c[:, None] * gB
    grad[:, PA] = -V / l
    grad[:, PB] = V / l
    if not hessian:
        return V, grad, None
    Hphi = field.hessian(Xg)                                       # (ne, nq, 3, 3)
    hess = np.zeros((ne, 8, 8))
    hess[:, XA, XA] = c[:, None, None] * np.einsum("q,kqij->kij", wa_ * (1.0 - s), Hphi)
    hess[:, XB, XB] = c[:, None, None] * np.einsum("q,kqij->kij", wb_ * s, Hphi)
    hab = c[:, None, None] * np.einsum("q,kqij->kij", wa_ * s, Hphi)
    hess[:, XA, XB] = hab
    hess[:, XB, XA] = hab.transpose(0, 2, 1)
    # d/dp_b (grad_X) = grad_X / l, d/dp_a = -grad_X / l (V_g/l is p-independent).
    for col, sign in ((PA, -1.0), (PB, 1.0)):
        hess[:, XA, col] = sign * mu_l * gA
        hess[:, XB, col] = sign * mu_l * gB
        hess[:, col, XA] = sign * mu_l * gA
        hess[:, col, XB] = sign * mu_l * gB
    return V, grad, hess


def complex_step_jacobian(func, x, *row_args, h=1e-30):
    """Jacobian of a row-wise function ``func(x, *row_args) -> (ne, m)`` w.r.t. the columns of
    x (ne, n) by complex-step differentiation: exact to round-off (no subtractive cancellation).

    All n perturbations are evaluated in one batched call of ``func`` on (n * ne) rows; the
    ``row_args`` (arrays with ne rows) are repeated to match.  Returns (ne, m, n).
    """
    ne, n = x.shape
    xc = np.broadcast_to(x, (n, ne, n)).astype(complex)
    xc[np.arange(n), :, np.arange(n)] += 1j * h
    args = [np.tile(arg, (n,) + (1,) * (arg.ndim - 1)) for arg in row_args]
    f = func(xc.reshape(n * ne, n), *args).imag.reshape(n, ne, -1) / h
    return f.transpose(1, 2, 0)
