r"""Compiled (numba) fused element pass: the element forces of the momentum rows and their exact
Jacobians, in one loop over the elements.

This is the hot-path twin of the numpy reference (:mod:`tts_petsc.physics.element` and the
rotating-frame terms of ``TetherProblem.element_forces`` / ``ijacobian`` in
:mod:`tts_petsc.assembly`); that reference stays the readable definition, and the tests
(``tests/test_compiled_kernels.py``) hold this module to it at round-off level.

What one element k contributes (local dof order of :mod:`~tts_petsc.physics.element`:
``q = (x_a, x_b, p_a, p_b)``, ``v = (u_a, u_b, w_a, w_b)``, ``a = dv/dt``, positions relative to
the element's first node's reference point ``O_a``, velocities relative to the rotating frame):

    f = I(q, V, A)                        inertia, d/dt dT/dv - dT/dq (Eqs. 12-14, 17, App. A-B)
      + F_frame(q)                        fictitious potential rho A cdot . X of the frame origin
      + dE_s/dq                           elastic, Green strain, slack -> 0 (Eqs. 15, 18, App. C)
      + dV_g/dq                           gravity, Gauss quadrature along the element (Eq. 16, App. D)
      + dD/dv                             Kelvin-Voigt damping, D = eta E A l epsdot^2 / 2 (eta > 0)

with the shifted motion of the rotating frame (``TetherProblem.shifted_motion``): for node n with
position x_n = O_a + q_{X,n} relative to the frame origin and W the cross-product matrix of omega,

    V_n = u_n + W x_n,      A_n = du_n/dt + 2 W u_n + W^2 x_n,      (w and dw/dt unshifted).

Derivatives (all analytic, no complex step and no differences):

* Inertia.  I depends on q only through d = x_b - x_a and l = p_b - p_a, and on the shifted
  velocities; it is linear in the shifted accelerations with the extended mass matrix M (Eq. 14,
  App. A).  Each intermediate of the reference (e, edot, U, U_dot, P, P_dot, W = sum_n w_n P_n,
  T, dT/dl) is carried together with its gradient in the 12 variables z = (d, l, V_a, V_b, w_a,
  w_b), the chain rule written out per intermediate (hand-written forward mode, see ``_inertia``).
  The 3-vectors among them depend on d and V_n only through multiples of the identity (their
  coefficients are functions of l and w), so a vector's gradient is 3 scalars and 3 vectors, not a
  3 x 12 block.  Then the frame:

      dI/dq_{X,n} = dI/dd (-/+) + dI/dV_n W + M[:, X_n] W^2,     dI/dp_{a,b} = -/+ dI/dl,
      dI/du_n     = dI/dV_n + M[:, X_n] 2W,                      dI/dw_n = dI/dw_n,

  evaluated as B_n = M[:, X_n] W, Jq_X = -/+ dI/dd + (dI/dV_n + B_n) W, Jv_X = dI/dV_n + 2 B_n.

* Elastic and gravity: gradient and Hessian as in :func:`element.elastic` / :func:`element.gravity`.
* Frame potential: a constant Hessian (X-p blocks +-rho A cdot / 2).
* Damping (raw relative velocities v, as in the reference; the strain rate is the same in the
  rotating frame since e . (W e) = 0): with epsdot = e . edot, f_d = eta E A epsdot e,
  f_l = -eta E A epsdot |e|^2 and

      d epsdot/d dV = e / l,          d epsdot/d ldot = -|e|^2 / l,
      d epsdot/d d  = (dV - 2 ldot e) / l^2,    d epsdot/d l = (-2 epsdot + ldot |e|^2 / l) / l.

Outputs, per element: ``f`` (8,) in N, ``Jq = df/dq`` (8, 8) and ``Jv = df/dv`` (8, 8) exactly as
``TetherProblem.ijacobian`` assembles them before its mask (``Jq`` includes the elastic, gravity
and frame Hessians; ``Jv`` is the complex-step part ``d[:, :, 8:]`` only), and the extended mass
matrix ``M`` (8, 8), kg.  The caller still adds ``shift * M`` to ``Jv`` after zeroing ``M[:, :, 6:8]``
(dw/dt is prescribed from the climber paths), and applies the prescribed-body row mask.

Entries: :func:`fused_element_terms` (f, Jq, Jv, M) and :func:`element_residual` (f only) over
stacked element arrays, and their ``*_into`` forms that fill buffers the caller keeps (the
reference tests use them); :func:`element_terms`, one element from tuples, is the body of the
element loop and what the compiled assembly (:mod:`tts_petsc.compiled_assembly`) calls inside its
own loop over the mesh.  Also here, as the twin of :mod:`tts_petsc.physics.profiles`: the climber
paths (Eq. 26 and the speed-jump impulse) of all climbers in one call (:func:`climber_paths_into`
over the tables of :func:`climber_table` and :func:`jump_table`).  The first call of a fresh
checkout compiles (~12 s for the assembly passes); later processes load the on-disk cache
(``__pycache__``, ~0.3 s).

Parameters are one flat float64 vector (see :func:`element_params`), because numba cannot take the
gravity/scene dataclasses and because one array is the cheapest argument to pass on every call.
"""
from __future__ import annotations

import os
import tempfile

import numba
import numpy as np
from numba import njit

from .element import gauss_points

#: Why the kernels are not cached where numba would put them (None: they are), one line for the
#: run to print once (:func:`tts_petsc.driver.element_kernels`).
CACHE_NOTE = None
_cache = True


def _private_cache_dir():
    """A cache directory of this user's own under the temporary directory, or None.  (A fixed
    name, so that the next run finds the kernels compiled; a directory someone else made there
    is not used: numba's cache files are pickles.)"""
    path = os.path.join(tempfile.gettempdir(), f"tts-petsc-numba-{os.getuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.stat(path, follow_symlinks=False)
        if info.st_uid != os.getuid() or info.st_mode & 0o077 or not os.path.isdir(path):
            return None
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return None
    return path


def _fall_back(error):
    """numba found no writable place for its cache (a read-only installation and a read-only
    HOME): use a private directory under the temporary directory, or no cache."""
    global CACHE_NOTE, _cache
    path = _private_cache_dir()
    if path is not None:
        numba.config.CACHE_DIR = path
        CACHE_NOTE = (f"tts-petsc: note: no writable numba cache next to the package nor in HOME; the compiled "
                      f"kernels are cached in {path} (set NUMBA_CACHE_DIR to choose the place)")
    else:
        _cache = False
        CACHE_NOTE = ("tts-petsc: note: no writable place for numba's cache (package, HOME, temporary "
                      "directory): the compiled kernels are compiled again by every run (~12 s); set "
                      "NUMBA_CACHE_DIR to a writable directory")


def jit(func):
    """Compile a kernel: cached on disk (no recompilation per process; where numba finds no
    writable place, see :func:`_fall_back`), and numpy's floating-point error model (x / 0 gives
    inf/nan as in the reference instead of a ZeroDivisionError check on every division, which
    made the residual three times slower)."""
    try:
        return njit(cache=_cache, error_model="numpy")(func)
    except RuntimeError as error:
        if "no locator available" not in str(error):
            raise
        _fall_back(error)
        return njit(cache=_cache, error_model="numpy")(func)


_jit = jit

__all__ = ["element_params", "params_for", "fused_element_terms", "element_residual",
           "fused_element_terms_into", "element_residual_into", "element_terms", "cross_matrix",
           "climber_table", "jump_table", "climber_paths", "climber_paths_into"]

#: Offsets in the parameter vector built by :func:`element_params`.
MU_L, EA, ETA, GRAVITY_MODEL, GRAVITY_MU, GRAVITY_RADIUS, GRAVITY_G = range(7)
ORIGIN, OMEGA, CDOT, NQ, QUAD = 7, 10, 13, 16, 17
CENTRAL, UNIFORM = 0, 1

#: Seeds of the inertia's forward-mode gradient: z = (d, l, V_a, V_b, w_a, w_b).
_NZ = 12
_ZD, _ZL, _ZVA, _ZVB, _ZWA, _ZWB = 0, 3, 4, 7, 10, 11

#: Index of (i, j) in the upper triangle (00, 01, 02, 11, 12, 22) of a symmetric 3x3 matrix.
_SYM = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])


def element_params(mu_l, EA, eta, quadrature, gravity_model, gravity_mu=0.0, gravity_radius=np.inf,
                   gravity_g=0.0, frame_origin=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0),
                   frame_acceleration=None):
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
    gravity_model : {"central", "uniform"}
        ``"central"``: phi = -mu/|X| + mu/radius (:class:`~tts_petsc.physics.gravity.CentralField`);
        ``"uniform"``: phi = g z (:class:`~tts_petsc.physics.gravity.UniformField`).
    gravity_mu : float
        Gravitational parameter, m^3/s^2 (central).
    gravity_radius : float
        Radius where the central potential is zero, m (``inf``: no offset).
    gravity_g : float
        Uniform field strength along -z, m/s^2 (uniform).
    frame_origin : (3,) array
        Origin X0 of the rotating frame in inertial axes, m: gravity is evaluated at
        X0 + O_a + q_X (and X0 sets the default ``frame_acceleration``); nothing else uses it.
    omega : (3,) array
        Frame rotation rate vector, rad/s (the project's frames rotate about z: (0, 0, omega)).
    frame_acceleration : (3,) array, optional
        cdot, the acceleration of the frame origin, m/s^2, whose fictitious potential
        rho A cdot . X enters the forces; default omega x (omega x X0) as ``TetherProblem`` uses.

    Returns
    -------
    (17 + 2 * quadrature,) float64 array.
    """
    if gravity_model not in ("central", "uniform"):
        raise ValueError(f"gravity_model = {gravity_model!r}: use 'central' or 'uniform'")
    origin = np.asarray(frame_origin, dtype=float).reshape(3)
    w = np.asarray(omega, dtype=float).reshape(3)
    cdot = np.cross(w, np.cross(w, origin)) if frame_acceleration is None \
        else np.asarray(frame_acceleration, dtype=float).reshape(3)
    s, wq = gauss_points(int(quadrature))
    head = [mu_l, EA, eta, CENTRAL if gravity_model == "central" else UNIFORM, gravity_mu,
            gravity_radius, gravity_g]
    return np.concatenate([np.array(head, dtype=float), origin, w, cdot, [float(len(s))], s, wq])


def params_for(scene, frame):
    """:func:`element_params` for a scene and its :class:`~tts_petsc.physics.orbital.RotatingFrame`,
    with the same field as :func:`~tts_petsc.physics.gravity.field_for`."""
    t, g, orbit = scene.tether, scene.gravity, scene.orbit
    return element_params(t.linear_density, t.axial_stiffness, t.damping, g.quadrature, g.model,
                          gravity_mu=orbit.mu, gravity_radius=orbit.radius, gravity_g=g.g,
                          frame_origin=frame.origin, omega=frame.omega_vec)


# -- 3-vectors as tuples (kept in registers) ---------------------------------------------------
@_jit
def _lc(s, a, t, b):
    """s a + t b."""
    return (s * a[0] + t * b[0], s * a[1] + t * b[1], s * a[2] + t * b[2])


@_jit
def _sc(s, a):
    """s a."""
    return (s * a[0], s * a[1], s * a[2])


@_jit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


# -- structured gradients in z = (d, l, V_a, V_b, w_a, w_b) ----------------------------------------
# A 3-vector Y of the inertia's chain depends on d and on V_a, V_b only through multiples of the
# identity (e, edot, U, U_dot are linear in them with scalar coefficients that depend on l and w
# only), so its gradient is stored as (Y_d, Y_l, Y_Va, Y_Vb, Y_wa, Y_wb) with dY/dd = Y_d I,
# dY/dV_n = Y_Vn I (scalars) and dY/dl, dY/dw_n (3-vectors).  A scalar S has the gradient
# (S_d, S_l, S_Va, S_Vb, S_wa, S_wb) with S_d, S_Va, S_Vb 3-vectors and S_l, S_wa, S_wb scalars.
_ZERO3 = (0.0, 0.0, 0.0)


@_jit
def _tlc(s, A, t, B):
    """Gradient of s Y + t Z for constant s, t."""
    return (s * A[0] + t * B[0], _lc(s, A[1], t, B[1]), s * A[2] + t * B[2], s * A[3] + t * B[3],
            _lc(s, A[4], t, B[4]), _lc(s, A[5], t, B[5]))


@_jit
def _tsc(s, A):
    """Gradient of s Y for a constant s."""
    return (s * A[0], _sc(s, A[1]), s * A[2], s * A[3], _sc(s, A[4]), _sc(s, A[5]))


@_jit
def _tplus(A, dl, dwa, dwb):
    """Gradient A plus extra 3-vector terms in its l, w_a and w_b components."""
    return (A[0], _lc(1.0, A[1], 1.0, dl), A[2], A[3], _lc(1.0, A[4], 1.0, dwa), _lc(1.0, A[5], 1.0, dwb))


@_jit
def _tdot(Y, GY, Z, GZ):
    """Gradient of the scalar Y . Z from the structured gradients of Y and Z."""
    return (_lc(GY[0], Z, GZ[0], Y), _dot(GY[1], Z) + _dot(Y, GZ[1]), _lc(GY[2], Z, GZ[2], Y),
            _lc(GY[3], Z, GZ[3], Y), _dot(GY[4], Z) + _dot(Y, GZ[4]), _dot(GY[5], Z) + _dot(Y, GZ[5]))


@_jit
def _slc(s, A, t, B):
    """Gradient of s S + t R for scalars S, R and constants s, t."""
    return (_lc(s, A[0], t, B[0]), s * A[1] + t * B[1], _lc(s, A[2], t, B[2]), _lc(s, A[3], t, B[3]),
            s * A[4] + t * B[4], s * A[5] + t * B[5])


@_jit
def _put_vector_row(JI, row, G):
    """Rows row..row+2 of JI (8, 12) from the structured gradient G of a 3-vector."""
    for i in range(3):
        for j in range(_NZ):
            JI[row + i, j] = 0.0
        JI[row + i, _ZD + i] = G[0]
        JI[row + i, _ZL] = G[1][i]
        JI[row + i, _ZVA + i] = G[2]
        JI[row + i, _ZVB + i] = G[3]
        JI[row + i, _ZWA] = G[4][i]
        JI[row + i, _ZWB] = G[5][i]


@_jit
def _put_scalar_row(JI, row, G):
    for i in range(3):
        JI[row, _ZD + i] = G[0][i]
        JI[row, _ZVA + i] = G[2][i]
        JI[row, _ZVB + i] = G[3][i]
    JI[row, _ZL] = G[1]
    JI[row, _ZWA] = G[4]
    JI[row, _ZWB] = G[5]


# -- per-element pieces (inlined into the one element loop) ----------------------------------------
@_jit
def _shifted_motion(qk, vk, ak, Oa, W, n):
    """V = u + W x and A = du/dt + 2 W u + W^2 x of node n (x = O_a + q_X), as 3-tuples;
    W is the cross-product matrix of omega as a tuple of its rows."""
    x = (qk[3 * n] + Oa[0], qk[3 * n + 1] + Oa[1], qk[3 * n + 2] + Oa[2])
    u = (vk[3 * n], vk[3 * n + 1], vk[3 * n + 2])
    Wxx = (_dot(W[0], x), _dot(W[1], x), _dot(W[2], x))
    Wu = (_dot(W[0], u), _dot(W[1], u), _dot(W[2], u))
    W2x = (_dot(W[0], Wxx), _dot(W[1], Wxx), _dot(W[2], Wxx))
    V = (u[0] + Wxx[0], u[1] + Wxx[1], u[2] + Wxx[2])
    A = (ak[3 * n] + 2.0 * Wu[0] + W2x[0], ak[3 * n + 1] + 2.0 * Wu[1] + W2x[1],
         ak[3 * n + 2] + 2.0 * Wu[2] + W2x[2])
    return V, A


@_jit
def _inertia(mu_l, qk, Va, Vb, wa, wb, Aa, Ab, za, zb, f, k, jac, JI):
    r"""Inertia d/dt dT/dv - dT/dq of one element (element.inertia) from the shifted velocities
    V_n, w_n and accelerations A_n, z_n = dw_n/dt, into f[k]; with ``jac`` also its gradient
    JI (8, 12) in z."""
    l = qk[7] - qk[6]
    e = ((qk[3] - qk[0]) / l, (qk[4] - qk[1]) / l, (qk[5] - qk[2]) / l)
    ldot = wb - wa
    edot = ((Vb[0] - Va[0] - ldot * e[0]) / l, (Vb[1] - Va[1] - ldot * e[1]) / l,
            (Vb[2] - Va[2] - ldot * e[2]) / l)
    Ua = _lc(1.0, Va, -wa, e)
    Ub = _lc(1.0, Vb, -wb, e)
    Uda = (Aa[0] - za * e[0] - wa * edot[0], Aa[1] - za * e[1] - wa * edot[1], Aa[2] - za * e[2] - wa * edot[2])
    Udb = (Ab[0] - zb * e[0] - wb * edot[0], Ab[1] - zb * e[1] - wb * edot[1], Ab[2] - zb * e[2] - wb * edot[2])
    m = mu_l * l / 6.0
    mdot = mu_l * ldot / 6.0
    sU = _lc(1.0, Ua, 1.0, Ub)
    sUd = _lc(1.0, Uda, 1.0, Udb)
    MUa, MUb = _lc(1.0, Ua, 1.0, sU), _lc(1.0, Ub, 1.0, sU)          # [[2, 1], [1, 2]] U
    MUda, MUdb = _lc(1.0, Uda, 1.0, sUd), _lc(1.0, Udb, 1.0, sUd)
    Pa, Pb = _sc(m, MUa), _sc(m, MUb)           # dT/dU_n
    Pda, Pdb = _lc(mdot, MUa, m, MUda), _lc(mdot, MUb, m, MUdb)
    Wv = _lc(wa, Pa, wb, Pb)                                          # -dT/de
    T = 0.5 * (_dot(Ua, Pa) + _dot(Ub, Pb))
    dT_dl = (T + _dot(Wv, e)) / l
    Wl = (Wv[0] / l, Wv[1] / l, Wv[2] / l)
    for i in range(3):
        f[k, i] = Pda[i] - Wl[i]
        f[k, 3 + i] = Pdb[i] + Wl[i]
    f[k, 6] = -(_dot(edot, Pa) + _dot(e, Pda)) + dT_dl
    f[k, 7] = -(_dot(edot, Pb) + _dot(e, Pdb)) - dT_dl
    if not jac:
        return
    # -- the same chain, differentiated intermediate by intermediate ----------------------------
    il = 1.0 / l
    c6 = mu_l / 6.0                                                    # dm/dl = -dmdot/dw_a
    Ge = (il, _sc(-il, e), 0.0, 0.0, _ZERO3, _ZERO3)        # de/dd = I/l, de/dl = -e/l
    Gedot = (-ldot * il * il, _lc(ldot * il * il, e, -il, edot), -il, il,
             _sc(il, e), _sc(-il, e))
    me = _sc(-1.0, e)
    GUa = (-wa * il, _sc(wa * il, e), 1.0, 0.0, me, _ZERO3)
    GUb = (-wb * il, _sc(wb * il, e), 0.0, 1.0, _ZERO3, me)
    # U_dot_n = A_n - z_n e - w_n edot (A_n held fixed: its q- and v-dependence is the frame's).
    GUda = _tplus(_tlc(-za, Ge, -wa, Gedot), _ZERO3, _sc(-1.0, edot), _ZERO3)
    GUdb = _tplus(_tlc(-zb, Ge, -wb, Gedot), _ZERO3, _ZERO3, _sc(-1.0, edot))
    GMUa, GMUb = _tlc(2.0, GUa, 1.0, GUb), _tlc(1.0, GUa, 2.0, GUb)
    GMUda, GMUdb = _tlc(2.0, GUda, 1.0, GUdb), _tlc(1.0, GUda, 2.0, GUdb)
    # P_n = m MU_n,  P_dot_n = mdot MU_n + m MU_dot_n  (m = mu_l l/6, mdot = mu_l (w_b - w_a)/6).
    GPa = _tplus(_tsc(m, GMUa), _sc(c6, MUa), _ZERO3, _ZERO3)
    GPb = _tplus(_tsc(m, GMUb), _sc(c6, MUb), _ZERO3, _ZERO3)
    GPda = _tplus(_tlc(mdot, GMUa, m, GMUda), _sc(c6, MUda),
                  _sc(-c6, MUa), _sc(c6, MUa))
    GPdb = _tplus(_tlc(mdot, GMUb, m, GMUdb), _sc(c6, MUdb),
                  _sc(-c6, MUb), _sc(c6, MUb))
    # W = w_a P_a + w_b P_b,  W / l.
    GW = _tplus(_tlc(wa, GPa, wb, GPb), _ZERO3, Pa, Pb)
    GWl = _tplus(_tsc(il, GW), _sc(-il, Wl), _ZERO3, _ZERO3)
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


@_jit
def _mass_matrix(mu_l, qk, M, k):
    """Extended mass matrix (element.mass_matrix, Eq. 14 / App. A) of one element into M[k]."""
    l = qk[7] - qk[6]
    c = mu_l * l / 6.0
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


@_jit
def _frame_chain(JI, M, W, Jq, Jv, k):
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


@_jit
def _add_reduced(H4, J, k):
    """J[k] += B^T H4 B with B the map q -> (d, l) (or v -> (dV, ldot)), element._B_DL: reduced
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


@_jit
def _elastic(EA, qk, f, k, jac, Jq, H4):
    """Strain-energy gradient (and Hessian) of one element, as element.elastic."""
    d0, d1, d2 = qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2]
    l = qk[7] - qk[6]
    dd = d0 * d0 + d1 * d1 + d2 * d2
    l2 = l * l
    eps = (dd - l * l) / (2.0 * l * l)
    if not eps > 0.0:
        return                                  # slack: no force, no stiffness
    ep = eps
    deps_dl = -dd / (l2 * l)
    gd = EA * ep / l
    g_l = 0.5 * EA * ep * ep + EA * l * ep * deps_dl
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
    d = (d0, d1, d2)
    a = EA / (l2 * l)
    hdl = -EA * (dd / (l2 * l2) + ep / l2)
    for i in range(3):
        for j in range(3):
            H4[i, j] = a * d[i] * d[j]
        H4[i, i] += EA * ep / l
        H4[i, 3] = H4[3, i] = hdl * d[i]
    H4[3, 3] = EA * (ep * dd / (l2 * l) + dd * dd / (l2 * l2 * l))
    _add_reduced(H4, Jq, k)


@_jit
def _acc6(S, w, x):
    """S + w x for 6-tuples."""
    return (S[0] + w * x[0], S[1] + w * x[1], S[2] + w * x[2], S[3] + w * x[3], S[4] + w * x[4],
            S[5] + w * x[5])


@_jit
def _add_sym(J, k, r0, c0, c, K, S, mirror):
    """J[k] block (r0, c0) += c (K I - S) with S symmetric (upper triangle 00 01 02 11 12 22);
    with ``mirror`` also its transpose into block (c0, r0)."""
    for i in range(3):
        for j in range(3):
            h = -c * S[_SYM[i, j]]
            if i == j:
                h += c * K
            J[k, r0 + i, c0 + j] += h
            if mirror:
                J[k, c0 + j, r0 + i] += h


@_jit
def _gravity(mu_l, params, qk, Oa, f, k, jac, Jq):
    """Gravity gradient (and Hessian) of one element by Gauss quadrature, as element.gravity,
    at X = (x_a + s d) + (X0 + O_a)."""
    model = int(params[GRAVITY_MODEL])
    gmu = params[GRAVITY_MU]
    phi0 = gmu / params[GRAVITY_RADIUS]
    g = params[GRAVITY_G]
    nq = int(params[NQ])
    go0 = params[ORIGIN] + Oa[0]
    go1 = params[ORIGIN + 1] + Oa[1]
    go2 = params[ORIGIN + 2] + Oa[2]
    d0, d1, d2 = qk[3] - qk[0], qk[4] - qk[1], qk[5] - qk[2]
    l = qk[7] - qk[6]
    c = mu_l * l
    phisum = 0.0
    gA0 = gA1 = gA2 = gB0 = gB1 = gB2 = 0.0
    # Hessian sums over the points for the weights w (1-s)^2, w s^2, w (1-s) s (blocks a-a, b-b,
    # a-b) of H = mu/r^3 I - 3 mu/r^5 X X^T: K_t = sum w_t mu/r^3, S_t = sum w_t 3 mu/r^5 (X X^T)
    # (upper triangle 00, 01, 02, 11, 12, 22).
    z6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    Kaa = Kbb = Kab = 0.0
    Saa, Sbb, Sab = z6, z6, z6
    for iq in range(nq):
        s = params[QUAD + iq]
        wq = params[QUAD + nq + iq]
        X0 = (qk[0] + s * d0) + go0
        X1 = (qk[1] + s * d1) + go1
        X2 = (qk[2] + s * d2) + go2
        if model == CENTRAL:
            r2 = X0 * X0 + X1 * X1 + X2 * X2
            r = np.sqrt(r2)
            phi = -gmu / r + phi0
            k1 = gmu / (r2 * r)
            G0, G1, G2 = k1 * X0, k1 * X1, k1 * X2
        else:
            phi = g * X2
            G0, G1, G2 = 0.0, 0.0, g
        phisum += phi * wq
        wa = wq * (1.0 - s)
        wb = wq * s
        gA0 += wa * G0
        gA1 += wa * G1
        gA2 += wa * G2
        gB0 += wb * G0
        gB1 += wb * G1
        gB2 += wb * G2
        if jac and model == CENTRAL:
            k2 = 3.0 * gmu / (r2 * r2 * r)
            xx = (k2 * X0 * X0, k2 * X0 * X1, k2 * X0 * X2, k2 * X1 * X1, k2 * X1 * X2, k2 * X2 * X2)
            waa, wbb, wab = wa * (1.0 - s), wb * s, wa * s
            Kaa += waa * k1
            Kbb += wbb * k1
            Kab += wab * k1
            Saa = _acc6(Saa, waa, xx)
            Sbb = _acc6(Sbb, wbb, xx)
            Sab = _acc6(Sab, wab, xx)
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
        return
    if model == CENTRAL:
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


@_jit
def _frame_potential(mu_l, params, qk, Oa, f, k, jac, Jq):
    """Forces (and constant Hessian) of the fictitious potential rho A cdot . X
    (TetherProblem._frame_forces / _frame_hessian)."""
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


@_jit
def _damping(EA, eta, qk, vk, f, k, jac, Jq, Jv, H4):
    """Kelvin-Voigt force dD/dv (element.damping_force) and its q- and v-Jacobians."""
    l = qk[7] - qk[6]
    il = 1.0 / l
    e = ((qk[3] - qk[0]) / l, (qk[4] - qk[1]) / l, (qk[5] - qk[2]) / l)
    ldot = vk[7] - vk[6]
    dV = (vk[3] - vk[0], vk[4] - vk[1], vk[5] - vk[2])
    edot = ((dV[0] - ldot * e[0]) / l, (dV[1] - ldot * e[1]) / l, (dV[2] - ldot * e[2]) / l)
    epsdot = e[0] * edot[0] + e[1] * edot[1] + e[2] * edot[2]
    ee = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    ce = eta * EA
    for i in range(3):
        fd = ce * epsdot * e[i]
        f[k, i] -= fd
        f[k, 3 + i] += fd
    fl = -ce * epsdot * ee
    f[k, 6] -= fl
    f[k, 7] += fl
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
    # In (dV, ldot).
    for j in range(3):
        for i in range(3):
            H4[i, j] = ce * e[i] * e[j] * il
        H4[3, j] = -ce * ee * e[j] * il
        H4[j, 3] = -ce * ee * e[j] * il
    H4[3, 3] = ce * ee * ee * il
    _add_reduced(H4, Jv, k)


@_jit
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
    W = cross_matrix(params)
    JI = np.empty((8, _NZ))                 # gradient of the inertia force in z
    H4 = np.empty((4, 4))                   # reduced (d, l) blocks
    for k in range(nc):
        # The element's data as tuples: no array views (each would cost reference counting).
        qk = (q[k, 0], q[k, 1], q[k, 2], q[k, 3], q[k, 4], q[k, 5], q[k, 6], q[k, 7])
        vk = (v[k, 0], v[k, 1], v[k, 2], v[k, 3], v[k, 4], v[k, 5], v[k, 6], v[k, 7])
        ak = (a[k, 0], a[k, 1], a[k, 2], a[k, 3], a[k, 4], a[k, 5], a[k, 6], a[k, 7])
        Oak = (Oa[k, 0], Oa[k, 1], Oa[k, 2])
        element_terms(qk, vk, ak, Oak, params, W, jac, f, Jq, Jv, M, k, JI, H4)


@_jit
def cross_matrix(params):
    """The cross-product matrix W of the frame's rotation rate (omega x = W x), as a tuple of
    its rows."""
    o0, o1, o2 = params[OMEGA], params[OMEGA + 1], params[OMEGA + 2]
    return ((0.0, -o2, o1), (o2, 0.0, -o0), (-o1, o0, 0.0))


@_jit
def element_terms(qk, vk, ak, Oak, params, W, jac, f, Jq, Jv, M, k, JI, H4):
    """One element's f[k] and, with ``jac``, Jq[k], Jv[k], M[k] (every entry overwritten), from
    its q, v, a (8-tuples) and O_a (3-tuple); W from :func:`cross_matrix`, JI (8, 12) and H4 (4, 4)
    scratch.  The body of the element loop, also called by :mod:`tts_petsc.compiled_assembly`."""
    mu_l, EA_, eta = params[MU_L], params[EA], params[ETA]
    Va, Aa = _shifted_motion(qk, vk, ak, Oak, W, 0)
    Vb, Ab = _shifted_motion(qk, vk, ak, Oak, W, 1)
    _inertia(mu_l, qk, Va, Vb, vk[6], vk[7], Aa, Ab, ak[6], ak[7], f, k, jac, JI)
    if jac:
        _mass_matrix(mu_l, qk, M, k)
        _frame_chain(JI, M, W, Jq, Jv, k)
    _frame_potential(mu_l, params, qk, Oak, f, k, jac, Jq)
    _elastic(EA_, qk, f, k, jac, Jq, H4)
    _gravity(mu_l, params, qk, Oak, f, k, jac, Jq)
    if eta > 0.0:
        _damping(EA_, eta, qk, vk, f, k, jac, Jq, Jv, H4)


# -- public entries --------------------------------------------------------------------------------
@_jit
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
    f : (nc, 8)  generalised force of the momentum rows, N (= TetherProblem.element_forces).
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


@_jit
def element_residual(q, v, a, Oa, params):
    """Element forces only (the IFunction's part), (nc, 8), N; arguments as
    :func:`fused_element_terms`."""
    f = np.empty((q.shape[0], 8))
    element_residual_into(q, v, a, Oa, params, f)
    return f


@_jit
def fused_element_terms_into(q, v, a, Oa, params, f, Jq, Jv, M):
    """:func:`fused_element_terms` into preallocated C-contiguous float64 arrays f (nc, 8) and
    Jq, Jv, M (nc, 8, 8), every entry overwritten.  Saves returning four new arrays to Python
    (~1.4 us a call, as much as 4 elements' work) when the caller keeps buffers per mesh."""
    _element_pass(q, v, a, Oa, params, True, f, Jq, Jv, M)


@_jit
def element_residual_into(q, v, a, Oa, params, f):
    """:func:`element_residual` into a preallocated (nc, 8) array f, every entry overwritten."""
    dummy = np.zeros((1, 8, 8))
    _element_pass(q, v, a, Oa, params, False, f, dummy, dummy, dummy)


# -- climber paths (the twin of physics/profiles.py) -------------------------------------------------
#: Columns of :func:`climber_table`: profile (CONSTANT or START_STOP), speed V (m/s), distance L
#: (m), sign of travel in p, start p0 (m), delay t_d (s), tau.
CL_PROFILE, CL_SPEED, CL_DISTANCE, CL_SIGN, CL_START, CL_DELAY, CL_TAU = range(7)
CONSTANT, START_STOP = 0, 1
#: Columns of :func:`jump_table`: time (s), jump of dp/dt (m/s), side (1: "right", 0: "left"),
#: climber index.
JUMP_TIME, JUMP_DV, JUMP_SIDE, JUMP_CLIMBER = range(4)


def climber_table(climbers):
    """(n_climbers, 7) float64 table of the scene's climbers for :func:`climber_paths_into`."""
    rows = [[CONSTANT if c.profile == "constant" else START_STOP, c.speed, c.distance, c.sign, c.start,
             c.delay, c.tau] for c in climbers]
    return np.array(rows, dtype=float).reshape(len(rows), 7)


def jump_table(climbers):
    """(n_jumps, 4) float64 table of every climber's speed jumps
    (:func:`tts_petsc.physics.profiles.velocity_jumps`) for :func:`climber_paths_into`."""
    from .profiles import velocity_jumps
    rows = [[tj, dv, 1.0 if side == "right" else 0.0, j]
            for j, c in enumerate(climbers) for tj, dv, side in velocity_jumps(c)]
    return np.array(rows, dtype=float).reshape(len(rows), 4)


@_jit
def _climber_path(c, t):
    """p, dp/dt, d^2p/dt^2 of the climber in row c of a climber table at time t: the formulas of
    :func:`tts_petsc.physics.profiles.climber_path`, operation for operation."""
    V, L, sign = c[CL_SPEED], c[CL_DISTANCE], c[CL_SIGN]
    tp = t - c[CL_DELAY]
    if c[CL_PROFILE] == CONSTANT:
        if t < c[CL_DELAY]:
            s, sd = 0.0, 0.0
        elif t > c[CL_DELAY] + L / V:                  # profiles.arrival_time, the same operations
            s, sd = L, 0.0
        else:
            s, sd = min(V * tp, L), V
        sdd = 0.0
    else:
        tau = c[CL_TAU]
        ta, tb, tc = tau * L / V, L / V, (1.0 + tau) * L / V
        k = np.pi / ta
        if tp <= 0.0:
            s, sd, sdd = 0.0, 0.0, 0.0
        elif tp <= ta:
            s = 0.5 * V * tp - tau * L / (2 * np.pi) * np.sin(k * tp)
            sd = 0.5 * V * (1.0 - np.cos(k * tp))
            sdd = 0.5 * V * k * np.sin(k * tp)
        elif tp <= tb:
            s, sd, sdd = V * tp - 0.5 * tau * L, V, 0.0
        elif tp <= tc:
            u = tp - tb
            s = 0.5 * V * tp + 0.5 * (1.0 - tau) * L + tau * L / (2 * np.pi) * np.sin(k * u)
            sd = 0.5 * V * (1.0 + np.cos(k * u))
            sdd = -0.5 * V * k * np.sin(k * u)
        else:
            s, sd, sdd = L, 0.0, 0.0
    return c[CL_START] + sign * s, sign * sd, sign * sdd


@_jit
def climber_paths_into(table, jumps, t, t0, h, out):
    """Material coordinate, rate and acceleration of every climber at time t into out (n, 3);
    with a step length h > 0 the speed jumps inside the step from t0 to t0 + h enter the
    acceleration as an impulse spread over the step
    (:func:`tts_petsc.physics.profiles.impulse_acceleration`)."""
    n = table.shape[0]
    if out.shape[0] != n or out.shape[1] != 3 or table.shape[1] != 7 or jumps.shape[1] != 4:
        raise ValueError("climber paths: table (n, 7), jumps (m, 4), out (n, 3)")
    for j in range(n):
        out[j, 0], out[j, 1], out[j, 2] = _climber_path(table[j], t)
    if h > 0.0:
        t1 = t0 + h
        for i in range(jumps.shape[0]):
            tj = jumps[i, JUMP_TIME]
            inside = (t0 < tj <= t1) if jumps[i, JUMP_SIDE] == 1.0 else (t0 <= tj < t1)
            if inside:
                j = int(jumps[i, JUMP_CLIMBER])
                out[j, 2] += jumps[i, JUMP_DV] / h


def climber_paths(climbers, t, h=None, t0=None):
    """(n_climbers, 3) array of (p, dp/dt, d^2p/dt^2) of the scene's climbers at time t (the
    impulse of a speed jump in the step of length h from t0, default t - h, as
    :meth:`TetherProblem.material_targets`)."""
    out = np.empty((len(climbers), 3))
    h = float(h or 0.0)
    climber_paths_into(climber_table(climbers), jump_table(climbers), float(t),
                       float(t - h if t0 is None else t0), h, out)
    return out
