"""A toy gravity model and a toy climber profile, each added as one class (plus its branch in the
one compiled dispatch, wrapped around the package's), and run through both the compiled passes
and the oracle (``tests/test_toy_physics.py``).

* gravity ``gradient`` (code 7): phi = g z + k z^2 / 2, a uniform field g along -z whose strength
  changes with height (grad = (0, 0, g + k z), Hessian k e_z e_z); the frame and axes of
  ``uniform``.
* profile ``linear-ramp`` (code 9): the speed ramps from 0 to V at a constant acceleration
  V^2 / (2 D) over the distance D, then the climber stops (a speed jump of -V at the arrival).

The branches are added before anything is compiled in the process: numba resolves a kernel's
callees when it compiles it, so the run must not load kernels cached without them
(``NUMBA_CACHE_DIR`` a fresh directory).
"""
from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
from numba import njit

from tts_petsc.physics import gravity as models
from tts_petsc.physics import profiles

from . import gravity as oracle_gravity
from . import profiles as oracle_profiles

K_GRADIENT = 1e-4          #: 1/s^2


# -- the gravity model -------------------------------------------------------------------------------
class GradientGravity(models.UniformGravity):
    """``gradient``: phi = g z + k z^2 / 2 (parameters g, k)."""
    name = "gradient"
    code = 7

    def pack(self, gravity, orbit):
        return (gravity.g, K_GRADIENT)


@njit
def _gradient_point(params, base, X0, X1, X2, hessian):
    g, k = params[base + 1], params[base + 2]
    return g * X2 + 0.5 * k * X2 * X2, 0.0, 0.0, g + k * X2, 0.0, (0.0, 0.0, 0.0, 0.0, 0.0, -k)


class GradientField:
    """The oracle's numpy field of ``gradient``."""

    def __init__(self, g, k):
        self.g, self.k = g, k

    def potential(self, X):
        return self.g * X[..., 2] + 0.5 * self.k * X[..., 2] ** 2

    def gradient(self, X):
        out = np.zeros(np.shape(X), dtype=np.result_type(X, float))
        out[..., 2] = self.g + self.k * X[..., 2]
        return out

    def hessian(self, X):
        out = np.zeros(np.shape(X) + (3,))
        out[..., 2, 2] = self.k
        return out


# -- the climber profile -----------------------------------------------------------------------------
class LinearRamp(profiles.Profile):
    """``linear-ramp``: constant acceleration V^2 / (2 D) from t_d until the distance D is
    covered, at t_d + 2 D / V, then at rest (parameters V, D)."""
    name = "linear-ramp"
    code = 9

    def pack(self, climber):
        return (climber.speed, climber.distance)

    def arrival_time(self, climber):
        return climber.delay + 2.0 * climber.distance / climber.speed

    def velocity_jumps(self, climber):
        return [(self.arrival_time(climber), -climber.sign * climber.speed, "left")]

    def breakpoints(self, climber):
        return [climber.delay, self.arrival_time(climber)]


_PARAMS, _DELAY = profiles.CL_PARAMS, profiles.CL_DELAY


@njit
def _ramp_path(c, t):
    V, L, delay = c[_PARAMS], c[_PARAMS + 1], c[_DELAY]
    if t <= delay:
        return 0.0, 0.0, 0.0
    if t <= delay + 2.0 * L / V:
        a = V * V / (2.0 * L)
        tp = t - delay
        return 0.5 * a * tp * tp, a * tp, a
    return L, 0.0, 0.0


def _ramp_numpy(climber, t):
    V, L = climber.speed, climber.distance
    if t <= climber.delay:
        return 0.0, 0.0, 0.0
    if t <= climber.delay + 2.0 * L / V:
        a = V * V / (2.0 * L)
        return 0.5 * a * (t - climber.delay) ** 2, a * (t - climber.delay), a
    return L, 0.0, 0.0


def install():
    """Register both classes, their branches in the compiled dispatches and the oracle's numpy
    versions (before any kernel is compiled in this process)."""
    from tts_petsc import compiled_assembly
    from tts_petsc.physics.kernels import climbers, gravity
    models.register(GradientGravity)
    profiles.register(LinearRamp)
    base_gravity, base_path = gravity.gravity_at, climbers.travelled
    gradient_code, ramp_code, code_column = float(GradientGravity.code), float(LinearRamp.code), profiles.CL_CODE

    @njit
    def gravity_at(params, base, X0, X1, X2, hessian):
        if params[base] == gradient_code:
            return _gradient_point(params, base, X0, X1, X2, hessian)
        return base_gravity(params, base, X0, X1, X2, hessian)

    @njit
    def travelled(c, t):
        if c[code_column] == ramp_code:
            return _ramp_path(c, t)
        return base_path(c, t)

    gravity.gravity_at = compiled_assembly.gravity_at = gravity_at
    climbers.travelled = travelled
    gravity.COMPILED_CODES += (GradientGravity.code,)
    climbers.COMPILED_CODES += (LinearRamp.code,)
    oracle_gravity.FIELDS["gradient"] = lambda g, orbit: GradientField(g.g, K_GRADIENT)
    oracle_profiles.PATHS["linear-ramp"] = _ramp_numpy


def toy_scene(make_scene):
    """A hanging tether (fixed main satellite) in the ``gradient`` field with a ``linear-ramp``
    climber, damped: every toy term and the speed jump at the arrival within 40 s."""
    scene = make_scene(gravity={"model": "uniform", "g": 9.81}, main={"mass": 1000.0, "fixed": True},
                       tether={"damping": 0.5, "elements": 3},
                       climbers=[{"mass": 100.0, "start": 9000.0, "direction": "up", "speed": 2.0, "distance": 40.0}],
                       time={"end": 44.0, "dt": 1.0, "output": 4.0})
    return dataclasses.replace(scene, gravity=dataclasses.replace(scene.gravity, model="gradient"),
                               climbers=tuple(dataclasses.replace(c, profile="linear-ramp") for c in scene.climbers))


def main(out_path):
    """Residual and Jacobian of both on a perturbed state, and a short run of both: JSON to
    ``out_path``."""
    import petsc4py
    petsc4py.init([])
    install()
    from scenes import make_scene
    from tts_petsc.driver import Simulation
    from .problem import OracleSimulation, StepStandIn
    scene = toy_scene(make_scene)
    fast, ref = Simulation(scene), OracleSimulation(scene)
    rng = np.random.default_rng(3)
    u = fast.U.getArray().copy()
    u += rng.normal(scale=1e-3, size=u.shape)
    U, Ud = fast.U.duplicate(), fast.U.duplicate()
    U.setArray(u)
    Ud.setArray(rng.normal(size=u.shape))
    out = {}
    t = 39.5                    # the climber accelerating; the arrival (t = 40) inside the step
    for name, sim in (("compiled", fast), ("oracle", ref)):
        F = U.duplicate()
        sim.problem.ifunction(StepStandIn(39.0, 1.0), t, U, Ud, F)
        J = sim.mesh.create_matrix()
        sim.problem.ijacobian(StepStandIn(39.0, 1.0), t, U, Ud, 2.0, J, J)
        out[name] = {"F": F.getArray().tolist(), "J": J.convert("dense").getDenseArray().tolist()}
    for name, cls in (("compiled", Simulation), ("oracle", OracleSimulation)):
        result = cls(scene).run(None, progress=False, keep_rows=True)
        out[name]["run"] = {key: [np.asarray(f[key]).tolist() for f in result.rows]
                            for key in ("energy/total", "energy/drive_work", "climbers/drive_force",
                                        "tether/position_inertial")}
    with open(out_path, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1])
