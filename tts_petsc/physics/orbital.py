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

from .vectors import cross


def orbital_axes(r_cm, v_cm):
    """Rows are X_o, Y_o, Z_o in inertial components (3x3); a vector's orbital components are
    ``axes @ vector``."""
    z = -r_cm / np.linalg.norm(r_cm)
    h = cross(r_cm, v_cm)
    y = -h / np.linalg.norm(h)
    x = cross(y, z)
    return np.array([x, y, z])


def libration_angles(R):
    """alpha, beta (rad) of line vectors R (..., 3) given in the orbital frame (Eq. 25)."""
    RX, RY, RZ = R[..., 0], R[..., 1], R[..., 2]
    alpha = np.arctan2(RX, RZ)
    beta = np.arctan(-RY / (RZ * np.cos(alpha) + RX * np.sin(alpha)))
    return alpha, beta
