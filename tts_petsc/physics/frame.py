r"""The frame the state is stored in, and the fictitious terms it brings (pure numpy).

The state holds node positions relative to a point X0 fixed in a frame rotating at the orbital
rate omega about the inertial z axis, and velocities relative to that frame
(:class:`RotatingFrame`).  The element kernels of :mod:`tts_petsc.physics.element` want
velocities and accelerations in an inertial sense; two exact identities give them small numbers:

* Shifted motion (:func:`shifted_motion`): the element inertia is evaluated relative to
  c = omega x X0, the inertial velocity of the frame's origin:
  V - c = u + omega x x and dV/dt - dc/dt = du/dt + 2 omega x u + omega x (omega x x)
  (x = X_rot - X0, u its rate in the frame).  Lagrange's equations of the whole tether are
  unchanged if T is replaced by T' = int rho A |v - c|^2 / 2 and a potential
  int rho A (dc/dt) . X is added (dc/dt = omega x c); the two differ by a total time derivative
  and by -|c|^2 M_tether / 2, which only moves the end nodes' multipliers.
* The potential rho A cdot . X of that shift (:func:`frame_forces`, :func:`frame_hessian`) is
  linear in X: closed-form forces and a constant Hessian.

Point masses (satellites, climbers) obey m (du/dt + 2 omega x u + omega x (omega x X) +
grad phi(X)) = F in rotating axes (:func:`point_mass_force`, :func:`point_mass_jacobian`).
"""
from __future__ import annotations

import numpy as np

from ..layout import V_DOFS, X_DOFS
from .element import PA, PB, XA, XB
from .vectors import cross


class RotatingFrame:
    """Frame rotating at rate omega about the inertial z axis (the orbit normal); node positions
    are stored relative to a point X0 fixed in it (X = Rz(omega t) (X0 + x)) and velocities
    relative to the frame (V = Rz(omega t) (u + omega x (X0 + x))).

    With omega the orbital rate of the initial relative equilibrium, a tether at rest in the
    orbital frame is a constant state: the integrator then acts only on the libration and the
    tether's oscillations, not on the orbit (which backward Euler would dissipate, a relative 1e-6
    of the orbital energy per step at dt = 1 s) nor on the rigid rotation (whose phase error would
    strain the very stiff tether).  Strain is computed from km-sized coordinates, not 6.6e6 m ones.
    The physics is unchanged: the element kernels see inertial velocities and accelerations
    (Coriolis and centrifugal terms added), and central gravity is invariant under the rotation.
    """

    def __init__(self, origin, omega):
        self.origin = np.asarray(origin, dtype=float)
        self.omega = float(omega)
        self.omega_vec = np.array([0.0, 0.0, self.omega])

    def rotation(self, t):
        c, s = np.cos(self.omega * t), np.sin(self.omega * t)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_inertial(self, t, state):
        """Node-ordered state with (x, V_rot) -> inertial (X, V)."""
        out = state.copy()
        Rt = self.rotation(t)
        X = self.origin + state[:, X_DOFS]
        out[:, X_DOFS] = X @ Rt.T
        out[:, V_DOFS] = (state[:, V_DOFS] + cross(self.omega_vec, X)) @ Rt.T
        return out

    def from_inertial(self, t, state):
        out = state.copy()
        Rt = self.rotation(t)
        X = state[:, X_DOFS] @ Rt
        out[:, X_DOFS] = X - self.origin
        out[:, V_DOFS] = state[:, V_DOFS] @ Rt - cross(self.omega_vec, X)
        return out

    def cross_matrix(self):
        w = self.omega_vec
        return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def shifted_motion(q, v, a, Oa, W, W2):
    """Element velocities and accelerations relative to the frame origin's motion (rotating
    axes), (ne, 8) each, from positions x = Oa + q_X (relative to the frame's origin, m),
    velocities u relative to the rotating frame (m/s) and their rates a (m/s^2).

    W, W2: the cross-product matrix of omega and its square (1/s, 1/s^2).  Complex-safe."""
    dtype = np.result_type(q, v, a)
    vs = v.astype(dtype)
    acc = a.astype(dtype)
    for X in (XA, XB):
        x, u = q[:, X] + Oa, v[:, X]
        vs[:, X] = u + x @ W.T
        acc[:, X] = a[:, X] + 2.0 * (u @ W.T) + x @ W2.T
    return vs, acc


def frame_forces(mu_l, cdot, q, Oa):
    """Generalised forces (ne, 8), N, of the fictitious potential rho A cdot . X of the shifted
    motion: F_Xa = F_Xb = rho A l cdot / 2, F_pb = -F_pa = rho A cdot . (x_a + x_b) / 2."""
    l = q[:, PB] - q[:, PA]
    f = np.zeros(q.shape)
    f[:, XA] = f[:, XB] = (0.5 * mu_l * l)[:, None] * cdot
    pot = mu_l * ((0.5 * (q[:, XA] + q[:, XB]) + Oa) @ cdot)
    f[:, PA], f[:, PB] = -pot, pot
    return f


def frame_hessian(mu_l, cdot):
    """The constant Hessian (8, 8), N/m, of the potential of :func:`frame_forces`."""
    H = np.zeros((8, 8))
    for X in (XA, XB):
        H[X, PB] = H[PB, X] = 0.5 * mu_l * cdot
        H[X, PA] = H[PA, X] = -0.5 * mu_l * cdot
    return H


def point_mass_force(mass, X, u, du, W, W2, field):
    """m (du/dt + 2 omega x u + omega x (omega x X) + grad phi(X)), (n, 3), N: the inertia and
    gravity of point masses ``mass`` (n,) at positions X (relative to the Earth's centre or the
    field's origin), velocities u relative to the rotating frame, rates du."""
    return mass[:, None] * (du + 2.0 * (u @ W.T) + X @ W2.T + field.gradient(X))


def point_mass_jacobian(mass, X, shift, W, W2, field):
    """Derivatives (n, 3, 3) of :func:`point_mass_force` with respect to X and to u, with
    du/dt = shift u + ... (the integrator's shift, 1/s)."""
    m = mass[:, None, None]
    return m * (field.hessian(X) + W2), m * (shift * np.eye(3) + 2.0 * W)
