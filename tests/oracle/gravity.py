"""Gravity fields: potential phi (J/kg), its gradient (= minus the acceleration, m/s^2) and Hessian
(1/s^2), evaluated on arrays of points with a trailing axis of 3.

* ``CentralField``: phi = -mu / |X| + mu / R (paper Sec. II.A, central gravity of the Earth), with
  the constant chosen zero on the orbit radius R: it changes no force on a normal or moving node,
  but keeps the p-components of element forces (rho A phi, Eq. D.2-D.3) at tens of newtons
  instead of 1e5 N, which would set the Newton residual's round-off floor.
* ``UniformField``: phi = g z, a uniform field of strength g along -z (ground-like tests).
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


#: The numpy field of each gravity model, by name: (gravity section, orbit section) -> field.
FIELDS = {"central": lambda gravity, orbit: CentralField(orbit.mu, orbit.radius),
          "uniform": lambda gravity, orbit: UniformField(gravity.g)}


def field_for(gravity, orbit):
    """The numpy field of a scene's ``[gravity]``; a model the oracle does not know is an error."""
    try:
        return FIELDS[gravity.model](gravity, orbit)
    except KeyError:
        raise ValueError(f"oracle: no numpy field for gravity model {gravity.model!r}") from None
