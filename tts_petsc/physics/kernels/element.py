r"""The fused element pass: the element forces of the momentum rows and their exact Jacobians, in
one loop over the elements; the element terms that are not inertia or gravity; and the
element quantities the outputs use (strain, tension, energies), from the same functions.

What one element k contributes (local dof order ``q = (x_a, x_b, p_a, p_b)``,
``v = (u_a, u_b, w_a, w_b)``, ``a = dv/dt``, positions relative to the element's first node's
reference point ``O_a``, velocities relative to the rotating frame):

    f = I(q, V, A)                        inertia (:mod:`.inertia`, Eqs. 12-14, 17, App. A-B)
      + F_frame(q)                        fictitious potential rho A cdot . X of the frame origin
      + dE_s/dq                           elastic, the scene's strain law, slack -> 0 (Eqs. 15, 18, App. C)
      + dV_g/dq                           gravity, Gauss quadrature (:mod:`.gravity`, Eq. 16, App. D)
      + dD/dv                             Kelvin-Voigt damping, D = eta E A l epsdot^2 / 2 (eta > 0)

Strain laws (:mod:`tts_petsc.physics.strain`; d = x_b - x_a, l = p_b - p_a, r = |d|): Green
eps = (r^2 - l^2) / (2 l^2) (Eq. 18, element-uniform), tension E A eps r / l; engineering
eps = r / l - 1, tension E A eps.  Both: strain energy E_s = E A l max(eps, 0)^2 / 2, no tension
when slack (r <= l, the same elements in both).  In (d, l) the engineering law's gradient and
Hessian are

    dE/dd = E A eps d / r,   dE/dl = -E A (r^2 - l^2) / (2 l^2),
    d2E/dd2 = E A (d d^T / r^3 + eps I / r),   d2E/dd dl = -E A d / l^2,   d2E/dl2 = E A r^2 / l^3.

* Frame potential: forces rho A l cdot / 2 on both nodes' X, -/+ rho A cdot . (x_a + x_b) / 2 + O_a
  on p; a constant Hessian (X-p blocks +-rho A cdot / 2).
* Damping (raw relative velocities v; the strain rate is the same in the rotating frame since
  e . (W e) = 0), of the law's own strain rate, taut or slack: Green epsdot = e . edot,
  f_d = eta E A epsdot e, f_l = -eta E A epsdot |e|^2 and

      d epsdot/d dV = e / l,          d epsdot/d ldot = -|e|^2 / l,
      d epsdot/d d  = (dV - 2 ldot e) / l^2,    d epsdot/d l = (-2 epsdot + ldot |e|^2 / l) / l;

  engineering epsdot = n . edot = (rdot - ldot r / l) / l (n = d / r, rdot = n . dV),
  f_d = eta E A epsdot n, f_l = -eta E A epsdot r / l and

      d epsdot/d dV = n / l,          d epsdot/d ldot = -r / l^2,
      d epsdot/d d  = (dV - rdot n) / (r l) - ldot n / l^2,    d epsdot/d l = -rdot / l^2 + 2 ldot r / l^3.

Outputs, per element: ``f`` (8,) in N, ``Jq = df/dq`` (8, 8) and ``Jv = df/dv`` (8, 8) (without
``shift * M``), and the extended mass matrix ``M`` (8, 8), kg.  The caller adds ``shift * M`` to
``Jv`` after zeroing ``M[:, :, 6:8]`` (dw/dt is prescribed from the climber paths), and applies the
prescribed-body row mask (:mod:`tts_petsc.compiled_assembly`).

Entries: :func:`fused_element_terms` (f, Jq, Jv, M) and :func:`element_residual` (f only) over
stacked element arrays, and their ``*_into`` forms that fill buffers the caller keeps;
:func:`element_terms`, one element from tuples, is the body of the element loop and what the
compiled assembly calls inside its own loop over the mesh.  :func:`static_terms_into` (elastic
and gravity only, for the initial equilibrium) and :func:`element_outputs` (strain, tension,
energies) serve the set-up and the outputs.

Parameters are one flat float64 vector (see :func:`element_params`), because numba cannot take the
scene's dataclasses and because one array is the cheapest argument to pass on every call.
"""
from __future__ import annotations

import numpy as np

from ..element import gauss_points
from ..gravity import PARAMETER_SLOTS, field_for
from ..profiles import profile_of
from ..strain import law_for
from .gravity import element_gravity
from .inertia import NZ, frame_chain, inertia, kinetic_energy, mass_matrix, shifted_motion
from .jit import jit
from .tuples import cross_rows

__all__ = ["element_params", "params_for", "fused_element_terms", "element_residual",
           "fused_element_terms_into", "element_residual_into", "element_terms", "cross_matrix",
           "static_terms_into", "element_outputs"]

#: Offsets in the parameter vector built by :func:`element_params`: tether data (with the strain
#: law's code), the gravity model's code and parameters (:func:`tts_petsc.physics.gravity.packed`),
#: the frame, quadrature.
MU_L, EA, ETA, STRAIN, GRAVITY = range(5)
ORIGIN = GRAVITY + 1 + PARAMETER_SLOTS
OMEGA, CDOT, NQ = ORIGIN + 3, ORIGIN + 6, ORIGIN + 9
QUAD = NQ + 1

#: The strain laws' codes (:mod:`tts_petsc.physics.strain`) that have a branch in :func:`_elastic`
#: and damping (:func:`element_terms`).
GREEN, ENGINEERING = 0, 1
COMPILED_LAWS = (GREEN, ENGINEERING)


def element_params(mu_l, EA, eta, quadrature, gravity, frame_origin=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0),
                   frame_acceleration=None, strain="green"):
    """Pack the element pass's parameters into the flat float64 vector the kernels take.

    Parameters
    ----------
    mu_l : float
        Linear density rho A, kg/m.
    EA : float
        Axial stiffness E A, N.
    eta : float
        Kelvin-Voigt time constant, s (0: no damping).
    quadrature : int
        Gauss points per element for gravity (Eq. 16).
    gravity : (1 + PARAMETER_SLOTS,) array
        The model's code and parameters, :attr:`tts_petsc.physics.gravity.Field.params`.
    frame_origin : (3,) array
        Origin X0 of the rotating frame in inertial axes, m: gravity is evaluated at
        X0 + O_a + q_X (and X0 sets the default ``frame_acceleration``); nothing else uses it.
    omega : (3,) array
        Frame rotation rate vector, rad/s (the project's frames rotate about z: (0, 0, omega)).
    frame_acceleration : (3,) array, optional
        cdot, the acceleration of the frame origin, m/s^2, whose fictitious potential
        rho A cdot . X enters the forces; default omega x (omega x X0).
    strain : str
        The strain law's name (``tether.strain``, :mod:`tts_petsc.physics.strain`).

    Returns
    -------
    (QUAD + 2 * quadrature,) float64 array.
    """
    gravity = np.asarray(gravity, dtype=float).reshape(-1)
    if len(gravity) != 1 + PARAMETER_SLOTS:
        raise ValueError(f"gravity: {len(gravity)} values; a model's code and {PARAMETER_SLOTS} parameters")
    origin = np.asarray(frame_origin, dtype=float).reshape(3)
    w = np.asarray(omega, dtype=float).reshape(3)
    cdot = np.cross(w, np.cross(w, origin)) if frame_acceleration is None \
        else np.asarray(frame_acceleration, dtype=float).reshape(3)
    law = law_for(strain)
    if law.code not in COMPILED_LAWS:
        raise ValueError(f"strain law {law.name!r} (code {law.code}) has no branch in the compiled elastic term "
                         f"(tts_petsc/physics/kernels/element.py: _elastic, element_terms): add it there")
    s, wq = gauss_points(int(quadrature))
    return np.concatenate([[mu_l, EA, eta, float(law.code)], gravity, origin, w, cdot, [float(len(s))], s, wq])


def params_for(scene, frame):
    """:func:`element_params` for a scene and its :class:`~tts_petsc.physics.frame.RotatingFrame`;
    a gravity model or climber profile whose code has no branch in the compiled dispatch is
    refused here, at set-up, naming it."""
    from . import climbers, gravity
    model = scene.gravity.model
    code = field_for(scene.gravity, scene.orbit).model.code
    if code not in gravity.COMPILED_CODES:
        raise ValueError(f"gravity model {model!r} (code {code}) has no branch in the compiled dispatch "
                         f"(tts_petsc/physics/kernels/gravity.py: gravity_at): add its point function there")
    for c in scene.climbers:
        code = profile_of(c).code
        if code not in climbers.COMPILED_CODES:
            raise ValueError(f"climber profile {c.profile!r} (code {code}) has no branch in the compiled dispatch "
                             f"(tts_petsc/physics/kernels/climbers.py: travelled): add its path there")
    t = scene.tether
    return element_params(t.linear_density, t.axial_stiffness, t.damping, scene.gravity.quadrature,
                          field_for(scene.gravity, scene.orbit).params, frame_origin=frame.origin,
                          omega=frame.omega_vec, strain=t.strain)


@jit
def green_strain(dd, l):
    """Green strain (|d|^2 - l^2) / (2 l^2) of an element (Eq. 18) from |d|^2 = dd and its
    material length l (differences of small numbers: no cancellation of orbit-sized ones)."""
    return (dd - l * l) / (2.0 * l * l)


@jit
def cross_matrix(params):
    """The cross-product matrix W of the frame's rotation rate (omega x = W x), as a tuple of
    its rows."""
    return cross_rows(params[OMEGA], params[OMEGA + 1], params[OMEGA + 2])


@jit
def _add_reduced(H4, J, k):
    """J[k] += B^T H4 B with B the map q -> (d, l) (or v -> (dV, ldot)): reduced
    index i < 3 is dof i of node a (sign -) and of node b (sign +), i = 3 is p_a (-) and p_b (+)."""
    for i in range(4):
        ra, rb = (i, 3 + i) if i < 3 else (6, 7)
        for j in range(4):
            ca, cb = (j, 3 + j) if j < 3 else (6, 7)
            h = H4[i, j]
            J[k, ra, ca] += h
            J[k, ra, cb] -= h
            J[k, rb, ca] -= h
            J[k, rb, cb] += h



@jit
def engineering_strain(dd, l):
    """Engineering strain |d| / l - 1 of an element from |d|^2 = dd and its material length l, as
    (dd - l^2) / (l (|d| + l)) (no cancellation near eps = 0)."""
    return (dd - l * l) / (l * (np.sqrt(dd) + l))


@jit
def _check_law(params):
    """Refuse a strain-law code without a branch (once a pass, not per element)."""
    law = params[STRAIN]
    if law != GREEN and law != ENGINEERING:
        raise ValueError("element pass: a strain-law code without a branch; build params with element_params")


@jit
def _elastic(EA, law, qk, f, k, jac, Jq, H4):
    """Gradient dE_s/dq into f[k] (N) and, with ``jac``, Hessian into Jq[k] (N/m) of the strain
    energy E_s = E A l max(eps, 0)^2 / 2 of the strain law ``law`` (a code; any but ENGINEERING is
    Green: element_params and the passes refuse other codes, :func:`_check_law`; Eqs. 15, 18, App. C),
    including the energy the material carries through a moving node: dE_s/dl = E A eps^2 / 2 +
    E A l eps deps/dl (README "Model notes").  In (d, l), dE/dd = gd d (Green gd = E A eps / l,
    engineering E A eps / |d|), and the Hessian is a d d^T + gd I, hdl d, h33 (module docstring).
    H4 (4, 4) is scratch."""
    d0, d1, d2 = qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2]
    l = qk[7] - qk[6]
    dd = d0 * d0 + d1 * d1 + d2 * d2
    l2 = l * l
    eps = green_strain(dd, l)
    if not eps > 0.0:
        return                                  # slack (|d| <= l, either law): no force, no stiffness
    engineering = law == ENGINEERING
    r = 0.0                                     # |d| (engineering law only)
    if engineering:
        r = np.sqrt(dd)
        gd = EA * engineering_strain(dd, l) / r
        g_l = -EA * eps
    else:
        deps_dl = -dd / (l2 * l)
        gd = EA * eps / l
        g_l = 0.5 * EA * eps * eps + EA * l * eps * deps_dl
    f[k, 0] -= gd * d0
    f[k, 1] -= gd * d1
    f[k, 2] -= gd * d2
    f[k, 3] += gd * d0
    f[k, 4] += gd * d1
    f[k, 5] += gd * d2
    f[k, 6] -= g_l
    f[k, 7] += g_l
    if not jac:
        return
    if engineering:
        a = EA / (r * dd)
        hdl = -EA / l2
        h33 = EA * dd / (l2 * l)
    else:
        a = EA / (l2 * l)
        hdl = -EA * (dd / (l2 * l2) + eps / l2)
        h33 = EA * (eps * dd / (l2 * l) + dd * dd / (l2 * l2 * l))
    d = (d0, d1, d2)
    for i in range(3):
        for j in range(3):
            H4[i, j] = a * d[i] * d[j]
        H4[i, i] += gd
        H4[i, 3] = H4[3, i] = hdl * d[i]
    H4[3, 3] = h33
    _add_reduced(H4, Jq, k)


@jit
def _frame_potential(mu_l, params, qk, Oa, f, k, jac, Jq):
    """Forces (and constant Hessian) of the fictitious potential rho A cdot . X of the frame
    origin's acceleration cdot (module docstring; physics/frame.py)."""
    l = qk[7] - qk[6]
    pot = 0.0
    for i in range(3):
        cd = params[CDOT + i]
        f[k, i] += 0.5 * mu_l * l * cd
        f[k, 3 + i] += 0.5 * mu_l * l * cd
        pot += (0.5 * (qk[i] + qk[3 + i]) + Oa[i]) * cd
    pot *= mu_l
    f[k, 6] -= pot
    f[k, 7] += pot
    if not jac:
        return
    for i in range(3):
        h = 0.5 * mu_l * params[CDOT + i]
        for X in (i, 3 + i):
            Jq[k, X, 7] += h
            Jq[k, 7, X] += h
            Jq[k, X, 6] -= h
            Jq[k, 6, X] -= h


@jit
def _axial_damping_force(c, g, s, f, k):
    """Add the Kelvin-Voigt force c (g, -s) of a law whose strain rate is (g . dV - s ldot) / l to
    f[k]: -c g on node a's X rows, +c g on b's, +c s on p_a's row and -c s on p_b's."""
    for i in range(3):
        f[k, i] -= c * g[i]
        f[k, 3 + i] += c * g[i]
    f[k, 6] += c * s
    f[k, 7] -= c * s


@jit
def _axial_damping_rate_jacobian(ce, g, s, il, Jv, H4, k):
    """The v-Jacobian of a Kelvin-Voigt force ce epsdot (g, -s) whose rate is epsdot = (g . dV -
    s ldot) / l: ce / l (g, -s) (g, -s)^T in (dV, ldot), added into Jv[k]."""
    for j in range(3):
        for i in range(3):
            H4[i, j] = ce * g[i] * g[j] * il
        H4[3, j] = -ce * s * g[j] * il
        H4[j, 3] = -ce * s * g[j] * il
    H4[3, 3] = ce * s * s * il
    _add_reduced(H4, Jv, k)


@jit
def _damping_green(EA, eta, qk, vk, f, k, jac, Jq, Jv, H4):
    """Kelvin-Voigt force dD/dv of the Green strain rate epsdot = e . edot (module docstring) and
    its q- and v-Jacobians."""
    l = qk[7] - qk[6]
    il = 1.0 / l
    e = ((qk[3] - qk[0]) / l, (qk[4] - qk[1]) / l, (qk[5] - qk[2]) / l)
    ldot = vk[7] - vk[6]
    dV = (vk[3] - vk[0], vk[4] - vk[1], vk[5] - vk[2])
    edot = ((dV[0] - ldot * e[0]) / l, (dV[1] - ldot * e[1]) / l, (dV[2] - ldot * e[2]) / l)
    epsdot = e[0] * edot[0] + e[1] * edot[1] + e[2] * edot[2]
    ee = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    ce = eta * EA
    _axial_damping_force(ce * epsdot, e, ee, f, k)
    if not jac:
        return
    # In (d, l): rows (f_d, f_l), columns (d, l).
    dE_dl = (-2.0 * epsdot + ldot * ee * il) * il
    for j in range(3):
        dE_dd = (dV[j] - 2.0 * ldot * e[j]) * il * il
        for i in range(3):
            H4[i, j] = ce * e[i] * dE_dd
        H4[j, j] += ce * epsdot * il
        H4[3, j] = -ce * (ee * dE_dd + 2.0 * epsdot * e[j] * il)
        H4[j, 3] = ce * (e[j] * dE_dl - epsdot * e[j] * il)
    H4[3, 3] = -ce * (ee * dE_dl - 2.0 * epsdot * ee * il)
    _add_reduced(H4, Jq, k)
    _axial_damping_rate_jacobian(ce, e, ee, il, Jv, H4, k)



@jit
def _damping_engineering(EA, eta, qk, vk, f, k, jac, Jq, Jv, H4):
    """Kelvin-Voigt force of the engineering strain rate epsdot = (rdot - ldot r / l) / l and its
    Jacobians (module docstring): f_d = eta E A epsdot n, f_l = -eta E A epsdot r / l."""
    l = qk[7] - qk[6]
    il = 1.0 / l
    d = (qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2])
    r = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    n = (d[0] / r, d[1] / r, d[2] / r)
    rho = r * il                                   # the stretch |d| / l
    ldot = vk[7] - vk[6]
    dV = (vk[3] - vk[0], vk[4] - vk[1], vk[5] - vk[2])
    rdot = n[0] * dV[0] + n[1] * dV[1] + n[2] * dV[2]
    epsdot = (rdot - ldot * rho) * il
    ce = eta * EA
    _axial_damping_force(ce * epsdot, n, rho, f, k)
    if not jac:
        return
    # In (d, l): rows (f_d, f_l), columns (d, l).
    dE_dl = (-rdot + 2.0 * ldot * rho) * il * il
    for j in range(3):
        dE_dd = (dV[j] - rdot * n[j]) / (r * l) - ldot * n[j] * il * il
        for i in range(3):
            H4[i, j] = ce * (n[i] * dE_dd - epsdot * n[i] * n[j] / r)
        H4[j, j] += ce * epsdot / r
        H4[3, j] = -ce * (rho * dE_dd + epsdot * n[j] * il)
        H4[j, 3] = ce * n[j] * dE_dl
    H4[3, 3] = -ce * (rho * dE_dl - epsdot * rho * il)
    _add_reduced(H4, Jq, k)
    _axial_damping_rate_jacobian(ce, n, rho, il, Jv, H4, k)


@jit
def _element_pass(q, v, a, Oa, params, jac, f, Jq, Jv, M):
    """The one loop over elements: f[k] and, with ``jac``, Jq[k], Jv[k], M[k]."""
    # numba does not check bounds: refuse mismatched shapes here rather than write past an array.
    nc = q.shape[0]
    if (q.shape[1] != 8 or v.shape[0] != nc or v.shape[1] != 8 or a.shape[0] != nc or a.shape[1] != 8
            or Oa.shape[0] != nc or Oa.shape[1] != 3 or f.shape[0] != nc or f.shape[1] != 8):
        raise ValueError("element pass: q, v, a must be (nc, 8), Oa (nc, 3) and f (nc, 8)")
    if jac:
        for J in (Jq, Jv, M):
            if J.shape[0] != nc or J.shape[1] != 8 or J.shape[2] != 8:
                raise ValueError("element pass: Jq, Jv and M must be (nc, 8, 8)")
    if params.shape[0] < QUAD + 2 * int(params[NQ]):
        raise ValueError("element pass: params is shorter than its quadrature; build it with element_params")
    _check_law(params)
    W = cross_matrix(params)
    JI = np.empty((8, NZ))                 # gradient of the inertia force in z
    H4 = np.empty((4, 4))                   # reduced (d, l) blocks
    for k in range(nc):
        # The element's data as tuples: no array views (each would cost reference counting).
        qk = (q[k, 0], q[k, 1], q[k, 2], q[k, 3], q[k, 4], q[k, 5], q[k, 6], q[k, 7])
        vk = (v[k, 0], v[k, 1], v[k, 2], v[k, 3], v[k, 4], v[k, 5], v[k, 6], v[k, 7])
        ak = (a[k, 0], a[k, 1], a[k, 2], a[k, 3], a[k, 4], a[k, 5], a[k, 6], a[k, 7])
        Oak = (Oa[k, 0], Oa[k, 1], Oa[k, 2])
        element_terms(qk, vk, ak, Oak, params, W, jac, f, Jq, Jv, M, k, JI, H4)


@jit
def element_terms(qk, vk, ak, Oak, params, W, jac, f, Jq, Jv, M, k, JI, H4):
    """One element's f[k] and, with ``jac``, Jq[k], Jv[k], M[k] (every entry overwritten), from
    its q, v, a (8-tuples) and O_a (3-tuple); W from :func:`cross_matrix`, JI (8, 12) and H4 (4, 4)
    scratch.  The body of the element loop, also called by :mod:`tts_petsc.compiled_assembly`."""
    mu_l, EA_, eta, law = params[MU_L], params[EA], params[ETA], params[STRAIN]
    Va, Aa = shifted_motion(qk, vk, ak, Oak, W, 0)
    Vb, Ab = shifted_motion(qk, vk, ak, Oak, W, 1)
    inertia(mu_l, qk, Va, Vb, vk[6], vk[7], Aa, Ab, ak[6], ak[7], f, k, jac, JI)
    if jac:
        mass_matrix(mu_l, qk, M, k)
        frame_chain(JI, M, W, Jq, Jv, k)
    _frame_potential(mu_l, params, qk, Oak, f, k, jac, Jq)
    _elastic(EA_, law, qk, f, k, jac, Jq, H4)
    element_gravity(mu_l, params, GRAVITY, ORIGIN, int(params[NQ]), QUAD, qk, Oak, f, k, jac, Jq)
    if eta > 0.0:                           # Kelvin-Voigt damping of the law's strain rate
        if law == ENGINEERING:
            _damping_engineering(EA_, eta, qk, vk, f, k, jac, Jq, Jv, H4)
        else:
            _damping_green(EA_, eta, qk, vk, f, k, jac, Jq, Jv, H4)



# -- public entries --------------------------------------------------------------------------------
@jit
def fused_element_terms(q, v, a, Oa, params):
    """Element forces and their exact Jacobians in one pass.

    Parameters
    ----------
    q : (nc, 8) float64 array
        Element coordinates (x_a, x_b, p_a, p_b): positions relative to O_a (m) in rotating axes,
        material coordinates (m).
    v : (nc, 8) float64 array
        Velocities relative to the rotating frame (u_a, u_b, m/s) and material rates (w_a, w_b, m/s).
    a : (nc, 8) float64 array
        Their time derivatives, m/s^2 (columns 6:8: the prescribed dw/dt of the climber paths).
    Oa : (nc, 3) float64 array
        Reference position of each element's first node relative to the frame origin, m.
    params : float64 array
        From :func:`element_params`.

    Returns
    -------
    f : (nc, 8)  generalised force of the momentum rows, N.
    Jq : (nc, 8, 8)  df/dq (inertia incl. frame terms, elastic, gravity, frame potential, damping).
    Jv : (nc, 8, 8)  df/dv at fixed a (inertia incl. Coriolis 2 M W, damping); WITHOUT shift * M.
    M : (nc, 8, 8)  extended mass matrix df/da, kg (full; ijacobian zeroes M[:, :, 6:8] before
        adding shift * M to Jv).
    """
    nc = q.shape[0]
    f = np.empty((nc, 8))
    Jq = np.empty((nc, 8, 8))
    Jv = np.empty((nc, 8, 8))
    M = np.empty((nc, 8, 8))
    _element_pass(q, v, a, Oa, params, True, f, Jq, Jv, M)
    return f, Jq, Jv, M


@jit
def element_residual(q, v, a, Oa, params):
    """Element forces only (the IFunction's part), (nc, 8), N; arguments as
    :func:`fused_element_terms`."""
    f = np.empty((q.shape[0], 8))
    element_residual_into(q, v, a, Oa, params, f)
    return f


@jit
def fused_element_terms_into(q, v, a, Oa, params, f, Jq, Jv, M):
    """:func:`fused_element_terms` into preallocated C-contiguous float64 arrays f (nc, 8) and
    Jq, Jv, M (nc, 8, 8), every entry overwritten.  Saves returning four new arrays to Python
    (~1.4 us a call, as much as 4 elements' work) when the caller keeps buffers per mesh."""
    _element_pass(q, v, a, Oa, params, True, f, Jq, Jv, M)


@jit
def element_residual_into(q, v, a, Oa, params, f):
    """:func:`element_residual` into a preallocated (nc, 8) array f, every entry overwritten."""
    dummy = np.zeros((1, 8, 8))
    _element_pass(q, v, a, Oa, params, False, f, dummy, dummy, dummy)


# -- the set-up and the outputs ----------------------------------------------------------------------
@jit
def static_terms_into(q, params, f, H, H4):
    """Elastic and gravity terms of elements at rest, the loads of the static equilibrium: their
    gradient into f (nc, 8), N, and Hessian into H (nc, 8, 8), N/m (every entry overwritten);
    positions in q relative to the field's origin (``params``' frame origin and O_a zero)."""
    zero = (0.0, 0.0, 0.0)
    nq = int(params[NQ])
    _check_law(params)
    for k in range(q.shape[0]):
        qk = (q[k, 0], q[k, 1], q[k, 2], q[k, 3], q[k, 4], q[k, 5], q[k, 6], q[k, 7])
        for i in range(8):
            f[k, i] = 0.0
            for j in range(8):
                H[k, i, j] = 0.0
        _elastic(params[EA], params[STRAIN], qk, f, k, True, H, H4)
        element_gravity(params[MU_L], params, GRAVITY, ORIGIN, nq, QUAD, qk, zero, f, k, True, H)


@jit
def element_outputs(q, v, params, with_gravity):
    """(5, nc): per element the strain law's strain, tension (N: Green E A eps |d| / l,
    engineering E A eps, when taut; 0 slack), strain energy (J), kinetic energy (J, velocities as
    given) and, ``with_gravity``, the gravitational energy V_g (J; else 0); positions in q
    relative to the field's origin."""
    nc = q.shape[0]
    out = np.empty((5, nc))
    f = np.empty((1, 8))
    dummy = np.zeros((1, 8, 8))
    zero = (0.0, 0.0, 0.0)
    nq = int(params[NQ])
    _check_law(params)
    engineering = params[STRAIN] == ENGINEERING
    for k in range(nc):
        qk = (q[k, 0], q[k, 1], q[k, 2], q[k, 3], q[k, 4], q[k, 5], q[k, 6], q[k, 7])
        vk = (v[k, 0], v[k, 1], v[k, 2], v[k, 3], v[k, 4], v[k, 5], v[k, 6], v[k, 7])
        d0, d1, d2 = qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2]
        l = qk[7] - qk[6]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        if engineering:
            eps = engineering_strain(dd, l)
            taut = max(eps, 0.0)
            out[1, k] = params[EA] * taut
        else:
            eps = green_strain(dd, l)
            taut = max(eps, 0.0)
            out[1, k] = params[EA] * taut * np.sqrt(1.0 + 2.0 * eps)
        out[0, k] = eps
        out[2, k] = 0.5 * params[EA] * l * taut * taut
        out[3, k] = kinetic_energy(params[MU_L], qk, vk)
        out[4, k] = 0.0
        if with_gravity:
            out[4, k] = element_gravity(params[MU_L], params, GRAVITY, ORIGIN, nq, QUAD, qk, zero, f, 0, False,
                                        dummy)
    return out
