r"""The oracle's fictitious terms of the rotating frame (numpy; the frame itself is
:class:`tts_petsc.physics.frame.RotatingFrame`).

The state holds node positions relative to a point X0 fixed in a frame rotating at the orbital
rate omega about the inertial z axis, and velocities relative to that frame
(:class:`~tts_petsc.physics.frame.RotatingFrame`).  The element terms of :mod:`.element` want
velocities and accelerations in an inertial sense.  The two exact identities that give them
small numbers, the shifted motion (:func:`shifted_motion`)
and the linear potential of that shift (:func:`frame_forces`, :func:`frame_hessian`), are stated
and justified in :mod:`tts_petsc.physics.frame`'s docstring.

Point masses (satellites, climbers) obey m (du/dt + 2 omega x u + omega x (omega x X) +
grad phi(X)) = F in rotating axes (:func:`point_mass_force`, :func:`point_mass_jacobian`).
"""
from __future__ import annotations

import numpy as np

from .element import PA, PB, XA, XB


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
