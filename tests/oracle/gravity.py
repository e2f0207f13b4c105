"""Gravity fields: potential phi (J/kg), its gradient (= minus the acceleration, m/s^2) and Hessian
(1/s^2), evaluated on arrays of points with a trailing axis of 3.

* ``CentralField``: phi = -mu / |X| + mu / R (paper Sec. II.A, central gravity of the Earth), with
  the constant chosen zero on the orbit radius R: it changes no force on a normal or moving node,
  but keeps the p-components of element forces (rho A phi, Eq. D.2-D.3) at tens of newtons
  instead of 1e5 N, which would set the Newton residual's round-off floor.
* ``UniformField``: phi = g z, a uniform field of strength g along -z (ground-like tests).
* ``J2Field``: central plus the J2 term, written as a quadratic form over r^5:
  phi = -mu / |X| + phi0 + c X^T A X / r^5 with A = 3 k k^T - I, c = mu J2 R_E^2 / 2, k the pole
  (3 (k.X)^2 - r^2 = X^T A X), phi0 zero on the orbit radius in the equator.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


@dataclass(frozen=True)
class J2Field:
    mu: float  #: gravitational parameter, m^3/s^2
    radius: float  #: orbit radius: phi = 0 there in the equator, m
    j2: float  #: J2 coefficient
    earth_radius: float  #: R_E, m
    pole: tuple = (0.0, 0.0, 1.0)  #: unit vector k of the symmetry axis, in the field's axes

    def _parts(self, X):
        k = np.asarray(self.pole, dtype=float)
        A = 3.0 * np.outer(k, k) - _EYE
        c = 0.5 * self.mu * self.j2 * self.earth_radius ** 2
        r2 = (X * X).sum(axis=-1)
        AX = X @ A                                       # A symmetric
        return A, c, r2, np.sqrt(r2), AX, (AX * X).sum(axis=-1)

    def potential(self, X):
        _, c, r2, r, _, q = self._parts(X)
        phi0 = self.mu / self.radius + c / self.radius ** 3      # -c X^T A X / r^5 = c / r^3 in the equator
        return CentralField(self.mu).potential(X) + phi0 + c * q / (r2 * r2 * r)

    def gradient(self, X):
        _, c, r2, r, AX, q = self._parts(X)
        r5 = r2 * r2 * r
        return CentralField(self.mu).gradient(X) + c * (2.0 * AX / r5[..., None] - (5.0 * q / (r5 * r2))[..., None] * X)

    def hessian(self, X):
        A, c, r2, r, AX, q = self._parts(X)
        r5 = r2 * r2 * r
        r7 = r5 * r2
        outer = lambda a, b: a[..., :, None] * b[..., None, :]
        H = 2.0 * A / r5[..., None, None] - 10.0 * (outer(AX, X) + outer(X, AX)) / r7[..., None, None] \
            - (5.0 * q / r7)[..., None, None] * _EYE + (35.0 * q / (r7 * r2))[..., None, None] * outer(X, X)
        return CentralField(self.mu).hessian(X) + c * H

    def turned(self, rotation):
        """The same field in axes turned by ``rotation`` (X = rotation @ X'): the pole R^T k."""
        return J2Field(self.mu, self.radius, self.j2, self.earth_radius,
                       tuple(np.asarray(rotation).T @ np.asarray(self.pole)))


def _j2_field(gravity, orbit):
    i = np.radians(orbit.inclination_deg)
    return J2Field(orbit.mu, orbit.radius, gravity.j2, gravity.earth_radius, (0.0, np.sin(i), np.cos(i)))


#: The numpy field of each gravity model, by name: (gravity section, orbit section) -> field.
FIELDS = {"central": lambda gravity, orbit: CentralField(orbit.mu, orbit.radius),
          "uniform": lambda gravity, orbit: UniformField(gravity.g),
          "j2": _j2_field}


def field_for(gravity, orbit):
    """The numpy field of a scene's ``[gravity]``; a model the oracle does not know is an error."""
    try:
        return FIELDS[gravity.model](gravity, orbit)
    except KeyError:
        raise ValueError(f"oracle: no numpy field for gravity model {gravity.model!r}") from None
