"""Gravity fields: potential phi (J/kg), its gradient (= minus the acceleration, m/s^2) and Hessian
(1/s^2), evaluated on arrays of points with a trailing axis of 3.

* ``CentralField``: phi = -mu / |X| + mu / R (paper Sec. II.A, central gravity of the Earth), with
  the constant chosen zero on the orbit radius R: it changes no force on a normal or moving node,
  but keeps the p-components of element forces (rho A phi, Eq. D.2-D.3) at tens of newtons
  instead of 1e5 N, which would set the Newton residual's round-off floor.
* ``UniformField``: phi = g z, a uniform field of strength g along -z (ground-like tests).

A scene's ``gravity.model`` names a *model* in :data:`MODELS`: the field, and what follows from
it for the rest of the code (the reference frame, the output axes, the initial geometry).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .orbital import orbital_axes

_EYE = np.eye(3)


@dataclass(frozen=True)
class CentralField:
    mu: float  #: gravitational parameter, m^3/s^2
    radius: float = np.inf  #: radius where the potential is zero, m

    def potential(self, X):
        return -self.mu / np.sqrt((X * X).sum(axis=-1)) + self.mu / self.radius

    def gradient(self, X):
        r2 = (X * X).sum(axis=-1)
        return (self.mu / (r2 * np.sqrt(r2)))[..., None] * X

    def hessian(self, X):
        r2 = (X * X).sum(axis=-1)
        r = np.sqrt(r2)
        c1 = self.mu / (r2 * r)
        c2 = 3.0 * self.mu / (r2 * r2 * r)
        return c1[..., None, None] * _EYE - c2[..., None, None] * (X[..., :, None] * X[..., None, :])


@dataclass(frozen=True)
class UniformField:
    g: float  #: field strength along -z, m/s^2

    def potential(self, X):
        return self.g * X[..., 2]

    def gradient(self, X):
        out = np.zeros(np.shape(X))
        out[..., 2] = self.g
        return out

    def hessian(self, X):
        return np.zeros(np.shape(X) + (3,))


class CentralGravity:
    """Model ``central``: the system orbits the Earth in its inverse-square field.

    The frame of the state rotates with the orbit about the inertial z axis, its origin on the
    orbit radius (``frame_origin``); outputs are in the orbital frame of Eq. 25 at the CM; the
    initial tether lies along the local vertical, the inertial +x axis (``line_axis``), with the
    main satellite on top at the largest radius."""
    name = "central"
    orbiting = True           #: the reference rotates at the orbital rate
    line_axis, line_sign = 0, 1.0    #: initial node i at X[line_axis] = line_sign * r_i (radius)

    def field(self, gravity, orbit):
        return CentralField(orbit.mu, orbit.radius)

    def frame_origin(self, orbit):
        return np.array([orbit.radius, 0.0, 0.0])

    def output_axes(self, r_cm, v_cm):
        """Rows X_o, Y_o, Z_o of the orbital frame (Eq. 25): Z_o toward the Earth's centre."""
        return orbital_axes(r_cm, v_cm)


class UniformGravity:
    """Model ``uniform``: a uniform field g along -z (ground-like tests), no orbit.

    The frame is inertial (no rotation) with its origin at the main satellite's start; outputs
    use the axes X_o = x, Y_o = -y, Z_o = -z (Z_o along g, "down", as Z_o points to the Earth in
    orbit); the initial tether hangs from the origin along -z, node i at depth r_i."""
    name = "uniform"
    orbiting = False
    line_axis, line_sign = 2, -1.0

    def field(self, gravity, orbit):
        return UniformField(gravity.g)

    def frame_origin(self, orbit):
        return np.zeros(3)

    def output_axes(self, r_cm, v_cm):
        return np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


#: The gravity models a scene may name (``gravity.model``); the scene loader accepts these only.
MODELS = {model.name: model() for model in (CentralGravity, UniformGravity)}


def model_for(name):
    """The registered model called ``name``; an unknown name is an error, never a default."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"gravity.model = {name!r}: unknown; models: {', '.join(MODELS)}") from None


def field_for(gravity, orbit):
    """The field a scene's ``[gravity]`` section asks for."""
    return model_for(gravity.model).field(gravity, orbit)
