"""Gravity models: one class each, in the registry :data:`MODELS` (a scene's ``gravity.model``).

A model knows its name, its integer ``code`` (the branch of the one compiled dispatch,
:func:`tts_petsc.physics.kernels.gravity.gravity_at`, where its potential, gradient and Hessian
at a point are written), how it packs its parameters for the compiled passes (:meth:`pack`), and
what follows from it for the rest of the code (the reference frame, the output axes, the
initial geometry).

* ``central``: phi = -mu / |X| + mu / R (paper Sec. II.A, central gravity of the Earth), with
  the constant chosen zero on the orbit radius R: it changes no force on a normal or moving node,
  but keeps the p-components of element forces (rho A phi, Eq. D.2-D.3) at tens of newtons
  instead of 1e5 N, which would set the Newton residual's round-off floor.
* ``uniform``: phi = g z, a uniform field of strength g along -z (ground-like tests).
* ``j2``: central gravity plus the Earth's oblateness, the J2 (degree-2 zonal) term:
  phi = -mu / r + (mu J2 R_E^2 / (2 r^3)) (3 (k . X)^2 / r^2 - 1) + const, k the Earth's pole.
  The orbit is inclined by ``orbit.inclination_deg`` to the equator; the program's inertial axes
  stay those of the orbit (x toward the ascending node, where the system starts, z along the
  initial orbit normal), so the pole is k = (0, sin i, cos i) there.  The constant makes phi zero
  on the orbit radius in the equator.

A new model is one class here (registered with :func:`register`) plus its point function's
branch in the compiled dispatch; a code the dispatch does not know is refused there.
"""
from __future__ import annotations

import numpy as np

from .orbital import orbital_axes
from .registry import Registry

#: Parameter slots a model may pack (:meth:`GravityModel.pack`).
PARAMETER_SLOTS = 6

#: The Earth's J2 and equatorial radius, the defaults of ``gravity.j2`` and
#: ``gravity.earth_radius``: J2 = -C20 sqrt(5) of the EGM2008 model (NGA, Pavlis et al. 2012,
#: C20 = -4.84165143790815e-4, tide-free), R_E = 6378137 m (WGS84 semi-major axis).
EARTH_J2 = 1.08262668e-3
EARTH_RADIUS = 6378137.0


class GravityModel:
    """Base of the models: what every model provides (see the module docstring)."""
    name = None
    code = None
    orbiting = False          #: the reference rotates at the orbital rate
    line_axis, line_sign = 2, -1.0    #: initial node i at X[line_axis] = line_sign * r_i

    def pack(self, gravity, orbit):
        """The model's parameters (at most :data:`PARAMETER_SLOTS` floats) for its compiled
        point function, from the scene's ``[gravity]`` and ``[orbit]`` sections."""
        raise NotImplementedError

    def field(self, gravity, orbit):
        """The scene's field, evaluated on point arrays by the compiled dispatch."""
        return Field(self, self.pack(gravity, orbit))

    def frame_origin(self, orbit):
        raise NotImplementedError

    def output_axes(self, r_cm, v_cm):
        raise NotImplementedError

    def circular_rate(self, gravity, orbit):
        """Angular rate of a point mass on the circular orbit of radius ``orbit.radius`` in the
        frame's plane, rad/s (0 without an orbit): the frame's rate with a fixed main satellite."""
        return 0.0

    def rotating_pole(self, params):
        """The slots of packed ``params`` (code at 0) that hold a direction which the frame's
        rotation about z turns (the field is not invariant under it), or None: the compiled passes
        then need them in rotating axes at every t (:meth:`in_rotating_axes`)."""
        return None

    def in_rotating_axes(self, params, rotation, out):
        """Write into ``out`` the packed ``params`` of the field seen in axes turned by
        ``rotation`` (X_inertial = rotation @ X_rotating), for a model with a :meth:`rotating_pole`."""
        slots = self.rotating_pole(params)
        out[slots] = params[slots] @ rotation


class CentralGravity(GravityModel):
    """Model ``central``: the system orbits the Earth in its inverse-square field.

    The frame of the state rotates with the orbit about the inertial z axis, its origin on the
    orbit radius (``frame_origin``); outputs are in the orbital frame of Eq. 25 at the CM; the
    initial tether lies along the local vertical, the inertial +x axis (``line_axis``), with the
    main satellite on top at the largest radius."""
    name = "central"
    code = 0
    orbiting = True
    line_axis, line_sign = 0, 1.0

    def pack(self, gravity, orbit):
        """(mu m^3/s^2, radius of zero potential m)."""
        return (orbit.mu, orbit.radius)

    def frame_origin(self, orbit):
        return np.array([orbit.radius, 0.0, 0.0])

    def output_axes(self, r_cm, v_cm):
        """Rows X_o, Y_o, Z_o of the orbital frame (Eq. 25): Z_o toward the Earth's centre."""
        return orbital_axes(r_cm, v_cm)

    def circular_rate(self, gravity, orbit):
        """Kepler: sqrt(mu / R^3)."""
        return float(np.sqrt(orbit.mu / orbit.radius ** 3))


class UniformGravity(GravityModel):
    """Model ``uniform``: a uniform field g along -z (ground-like tests), no orbit.

    The frame is inertial (no rotation) with its origin at the main satellite's start; outputs
    use the axes X_o = x, Y_o = -y, Z_o = -z (Z_o along g, "down", as Z_o points to the Earth in
    orbit); the initial tether hangs from the origin along -z, node i at depth r_i."""
    name = "uniform"
    code = 1

    def pack(self, gravity, orbit):
        """(g m/s^2,)."""
        return (gravity.g,)

    def frame_origin(self, orbit):
        return np.zeros(3)

    def output_axes(self, r_cm, v_cm):
        return np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


class J2Gravity(CentralGravity):
    """Model ``j2``: central gravity plus the J2 term of the Earth's oblateness (module docstring).

    Frame, outputs and initial geometry as ``central``: the frame rotates about the orbit normal
    (the inertial z axis) at the rate of the initial relative equilibrium, the tether starts along
    the inertial x axis, the ascending node, on the equator.  There the J2 force is radial, so the
    equilibrium of :mod:`tts_petsc.initial` holds at t = 0 with the equatorial J2 rate
    (omega^2 = mu / R^3 (1 + 3/2 J2 (R_E / R)^2) for a point mass).  In the equatorial orbit
    (i = 0) the field is symmetric about the frame's axis: a relative equilibrium, as under central
    gravity.  Inclined, the pole turns in the rotating frame (the packed pole is set in rotating
    axes at every t, :meth:`in_rotating_axes`) and no relative equilibrium exists: the dynamics
    resolve the regression of the node, the orbit's O(J2) short-period terms and the drift of the
    mean motion from the frame's rate."""
    name = "j2"
    code = 2

    def pack(self, gravity, orbit):
        """(mu m^3/s^2, phi0 J/kg, J2 R_E^2 m^2, pole k_x, k_y, k_z) with phi0 making phi zero at
        radius R in the equator."""
        mu, R, c2 = orbit.mu, orbit.radius, gravity.j2 * gravity.earth_radius ** 2
        i = np.radians(orbit.inclination_deg)
        return (mu, mu / R + 0.5 * mu * c2 / R ** 3, c2, 0.0, np.sin(i), np.cos(i))

    def circular_rate(self, gravity, orbit):
        """sqrt(mu / R^3 (1 + 3/2 J2 (R_E / R)^2)): the circular orbit in the equator, and the
        instantaneous one at a node of an inclined orbit."""
        R = orbit.radius
        return float(np.sqrt(orbit.mu / R ** 3 * (1.0 + 1.5 * gravity.j2 * (gravity.earth_radius / R) ** 2)))

    def rotating_pole(self, params):
        """The pole (slots 4-6), unless it lies along the frame's axis z (an equatorial orbit)."""
        return None if params[4] == 0.0 and params[5] == 0.0 else slice(4, 7)


#: The gravity models a scene may name (``gravity.model``); the scene loader accepts these only.
MODELS = Registry("gravity model", "gravity.model", "models")
register = MODELS.register
model_for = MODELS.named

for _model in (CentralGravity, UniformGravity, J2Gravity):
    register(_model)


def packed(model, values):
    """(code, p_1 .. p_SLOTS) float64 array of a model's packed parameters."""
    values = tuple(float(v) for v in values)
    if len(values) > PARAMETER_SLOTS:
        raise ValueError(f"gravity model {model.name!r} packs {len(values)} parameters; at most {PARAMETER_SLOTS}")
    return np.array((float(model.code),) + values + (0.0,) * (PARAMETER_SLOTS - len(values)))


class Field:
    """A model's field with its parameters, on arrays of points (..., 3) relative to the Earth's
    centre (or the field's origin): potential phi (J/kg), gradient (= minus the acceleration,
    m/s^2) and Hessian (1/s^2), all from the compiled point function of the model."""

    def __init__(self, model, values):
        self.model = model
        self.params = packed(model, values)          #: (code, parameters): the dispatch's input

    def _at(self, X, order):
        from .kernels.gravity import gravity_points
        X = np.asarray(X, dtype=float)
        phi, grad, hess = gravity_points(self.params, np.ascontiguousarray(X.reshape(-1, 3)), order)
        return phi.reshape(X.shape[:-1]), grad.reshape(X.shape), hess.reshape(X.shape + (3,))

    def potential(self, X):
        return self._at(X, 0)[0]

    def gradient(self, X):
        return self._at(X, 1)[1]

    def hessian(self, X):
        return self._at(X, 2)[2]


def field_for(gravity, orbit):
    """The field a scene's ``[gravity]`` section asks for."""
    return model_for(gravity.model).field(gravity, orbit)
