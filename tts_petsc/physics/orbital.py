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


class ReferenceOrbit:
    """Circular Kepler orbit of radius R in the inertial x-y plane, at (R, 0, 0) at t = 0.

    Node positions and velocities are stored relative to it (X = X_ref(t) + x), so that the
    integrator acts on the tether's motion about the orbit rather than on the orbit itself: backward
    Euler would otherwise dissipate the orbital energy (a relative 1e-6 per step at dt = 1 s), and
    strain is computed from km-sized rather than 6.6e6 m coordinates.
    """

    def __init__(self, radius, mu):
        self.radius, self.omega = float(radius), float(np.sqrt(mu / radius ** 3))

    def __call__(self, t):
        c, s = np.cos(self.omega * t), np.sin(self.omega * t)
        X = self.radius * np.array([c, s, 0.0])
        V = self.radius * self.omega * np.array([-s, c, 0.0])
        return X, V, -self.omega ** 2 * X


class NoReference:
    """Absolute coordinates (uniform gravity scenes)."""

    def __call__(self, t):
        z = np.zeros(3)
        return z, z, z
