r"""The two-node NPFEM-ALE tether element's layout, and the momenta of its material (outputs).

Each element k joins nodes a = k and b = k+1. Its generalised coordinates are
``q = (X_a, X_b, p_a, p_b)`` (8 values: nodal positions, m, and nodal material coordinates, m)
and its generalised velocities ``v = (V_a, V_b, w_a, w_b)``.  With ``l = p_b - p_a``,
``d = X_b - X_a``, ``e = d / l`` (= X', paper Eq. 18) and the linear shape functions N1 = 1 - s,
N2 = s (s = (p - p_a)/l, paper Eqs. 2-4), the velocity of the material point p is (paper Eq. 6)

    v(p) = N1 U_a + N2 U_b,   U_a = V_a - w_a e,   U_b = V_b - w_b e.

The element's energies and forces (kinetic, strain, gravity; inertia, elastic, damping) are
the compiled kernels of :mod:`tts_petsc.physics.kernels`; what is here are the momenta of
that velocity field, which only the outputs and the remesh check use (no equation of motion
needs them).
"""
from __future__ import annotations

import functools

import numpy as np

from .vectors import cross

#: Local dof order of the 8 element coordinates: X_a (0:3), X_b (3:6), p_a (6), p_b (7).
XA, XB, PA, PB = slice(0, 3), slice(3, 6), 6, 7


@functools.lru_cache(maxsize=None)
def gauss_points(n):
    """Gauss-Legendre points and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def _nodal_material_velocities(q, v):
    """Element length l, nodal positions and the material velocities U_a, U_b at the nodes."""
    Xa, Xb, pa, pb = q[:, XA], q[:, XB], q[:, PA], q[:, PB]
    l = pb - pa
    e = (Xb - Xa) / l[:, None]
    return l, Xa, Xb, v[:, XA] - v[:, PA][:, None] * e, v[:, XB] - v[:, PB][:, None] * e


def momentum(mu_l, q, v):
    """Linear momentum of each element's material, (ne, 3), kg m/s."""
    l, Xa, Xb, Ua, Ub = _nodal_material_velocities(q, v)
    return (mu_l * l)[:, None] * 0.5 * (Ua + Ub)


def angular_momentum(mu_l, q, v):
    """Angular momentum of each element's material about the origin, (ne, 3), kg m^2/s.

    Exact for the linear fields: int (N1 Xa + N2 Xb) x (N1 Ua + N2 Ub) rho A dp.
    """
    l, Xa, Xb, Ua, Ub = _nodal_material_velocities(q, v)
    c = (mu_l * l / 6.0)[:, None]
    # 2 Xa x Ua + Xa x Ub + Xb x Ua + 2 Xb x Ub, in two products
    return c * (cross(Xa, 2 * Ua + Ub) + cross(Xb, Ua + 2 * Ub))
