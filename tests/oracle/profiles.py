r"""The oracle's climber paths p_j(t) (paper Eqs. 20, 26), in numpy, one function per profile in
:data:`PATHS` (an unknown profile is an error); the package's definition is
tts_petsc/physics/kernels/climbers.py.  The speed jumps are the package's profile classes'
(``tts_petsc.physics.profiles.velocity_jumps``): Python quantities, not compiled ones.

``constant``: p = p0 + sign V clip(t - t_d, 0, D/V); speed V from the start (t = t_d, included)
to the arrival (t_d + D/V, included), then at rest at the end of its path.  The two speed jumps
enter the acceleration as impulses spread over the step that holds them (:func:`velocity_jumps`,
:func:`impulse_acceleration`); the comparisons with t are made against the jump times themselves,
so that the path's rate and the step a jump is assigned to never disagree by round-off.

``start-stop``: Eq. 26 as corrected in :mod:`tts_petsc.physics.profiles` (its docstring has the
formulas and why alpha = tau, beta = 2/tau); built here from its speed.  p = p0 + sign s.
"""
from __future__ import annotations

import numpy as np


def _constant(climber, t):
    """Speed V from the start to the arrival, both included (written apart from the package's:
    the path clipped, the speed a window)."""
    V, L = climber.speed, climber.distance
    moving = climber.delay <= t <= climber.delay + L / V
    return min(V * max(t - climber.delay, 0.0), L), (V if moving else 0.0), 0.0


def _start_stop(climber, t):
    """Eq. 26 built from its speed (written apart from the package's closed form): accelerating
    from rest, V (1 - cos(pi u / t_a)) / 2 integrated; braking, the start mirrored in time
    about the arrival t_c; cruising at V in between."""
    V, L, tau = climber.speed, climber.distance, climber.tau
    ta, tc = tau * L / V, (1.0 + tau) * L / V
    k = np.pi / ta
    tp = t - climber.delay

    def from_rest(u):
        """Distance, speed and acceleration u s after a start from rest."""
        return 0.5 * V * (u - np.sin(k * u) / k), 0.5 * V * (1.0 - np.cos(k * u)), 0.5 * V * k * np.sin(k * u)

    if tp <= 0.0:
        return 0.0, 0.0, 0.0
    if tp >= tc:
        return L, 0.0, 0.0
    if tp <= ta:
        return from_rest(tp)
    if tp >= tc - ta:
        s, v, a = from_rest(tc - tp)
        return L - s, v, -a
    return from_rest(ta)[0] + V * (tp - ta), V, 0.0


#: Distance travelled s(t), ds/dt, d^2s/dt^2 of each profile, by name.
PATHS = {"constant": _constant, "start-stop": _start_stop}


def climber_path(climber, t):
    """Material coordinate (m), its rate (m/s) and acceleration (m/s^2) at time t (s)."""
    try:
        path = PATHS[climber.profile]
    except KeyError:
        raise ValueError(f"oracle: no numpy path for profile {climber.profile!r}") from None
    s, sd, sdd = path(climber, t)
    return climber.start + climber.sign * s, climber.sign * sd, climber.sign * sdd


def jump_in_step(tj, side, t0, t1):
    """Does the jump at tj fall in the step from t0 to t1 (s)?  (A delayed start, side "right",
    at a step's end belongs to that step; an arrival at a step's start to the step after it.)"""
    return (t0 < tj <= t1) if side == "right" else (t0 <= tj < t1)


def impulse_acceleration(jumps, t0, h):
    """Acceleration (m/s^2) that spreads the velocity jumps inside the step from t0 of length h
    (s) over that step."""
    a = 0.0
    t1 = t0 + h
    for tj, dv, side in jumps:
        if jump_in_step(tj, side, t0, t1):
            a += dv / h
    return a
