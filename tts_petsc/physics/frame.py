r"""The frame the state is stored in (:class:`RotatingFrame`), and the fictitious terms it brings.

The state holds node positions relative to a point X0 fixed in a frame rotating at the orbital
rate omega about the inertial z axis, and velocities relative to that frame.  The element
kernels (:mod:`tts_petsc.physics.kernels`) want velocities and accelerations in an inertial
sense; two exact identities give them small numbers:

* Shifted motion (``kernels.inertia.shifted_motion``): the element inertia is evaluated relative to
  c = omega x X0, the inertial velocity of the frame's origin:
  V - c = u + omega x x and dV/dt - dc/dt = du/dt + 2 omega x u + omega x (omega x x)
  (x = X_rot - X0, u its rate in the frame).  Lagrange's equations of the whole tether are
  unchanged if T is replaced by T' = int rho A |v - c|^2 / 2 and a potential
  int rho A (dc/dt) . X is added (dc/dt = omega x c); the two differ by a total time derivative
  and by -|c|^2 M_tether / 2, which only moves the end nodes' multipliers.
* The potential rho A cdot . X of that shift (``kernels.element``'s frame potential) is
  linear in X: closed-form forces and a constant Hessian.

Point masses (satellites, climbers) obey m (du/dt + 2 omega x u + omega x (omega x X) +
grad phi(X)) = F in rotating axes (the vertex rows of :mod:`tts_petsc.compiled_assembly`).
"""
from __future__ import annotations

import numpy as np

from ..layout import V_DOFS, X_DOFS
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
    J2 gravity is too in an equatorial orbit; on an inclined one the Earth's pole turns in these
    axes, and the compiled passes get the field in them at every t
    (:meth:`tts_petsc.physics.gravity.GravityModel.in_rotating_axes`).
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
