r"""Orbital frame and libration angles (paper Sec. II.E, Eq. 25).

The orbital frame O'X_oY_oZ_o has its origin at the centre of mass (CM), Z_o toward the Earth's
centre (-r_CM/|r_CM|), Y_o = -h/|h| with h = r_CM x v_CM (minus the orbit normal), and
X_o = Y_o x Z_o (in the orbital plane, along the direction of motion for a circular orbit).

Libration angles of a line vector R = (R_X, R_Y, R_Z) in that frame (Eq. 25):
alpha = atan(R_X / R_Z), beta = atan(-R_Y / (R_Z cos(alpha) + R_X sin(alpha))).
The virtual lines run main -> climber 1 -> ... -> sub in tether order.
"""
from __future__ import annotations

import numpy as np


def orbital_axes(r_cm, v_cm):
    """Rows are X_o, Y_o, Z_o in inertial components (3x3); a vector's orbital components are
    ``axes @ vector``."""
    z = -r_cm / np.linalg.norm(r_cm)
    h = np.cross(r_cm, v_cm)
    y = -h / np.linalg.norm(h)
    x = np.cross(y, z)
    return np.array([x, y, z])


def libration_angles(R):
    """alpha, beta (rad) of line vectors R (..., 3) given in the orbital frame (Eq. 25)."""
    RX, RY, RZ = R[..., 0], R[..., 1], R[..., 2]
    alpha = np.arctan2(RX, RZ)
    beta = np.arctan(-RY / (RZ * np.cos(alpha) + RX * np.sin(alpha)))
    return alpha, beta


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
        X = self.origin + state[:, 0:3]
        out[:, 0:3] = X @ Rt.T
        out[:, 3:6] = (state[:, 3:6] + np.cross(self.omega_vec, X)) @ Rt.T
        return out

    def from_inertial(self, t, state):
        out = state.copy()
        Rt = self.rotation(t)
        X = state[:, 0:3] @ Rt
        out[:, 0:3] = X - self.origin
        out[:, 3:6] = state[:, 3:6] @ Rt - np.cross(self.omega_vec, X)
        return out

    def cross_matrix(self):
        w = self.omega_vec
        return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
