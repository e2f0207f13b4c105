r"""Climber profiles: the prescribed paths p_j(t) along the tether (paper Eqs. 20, 26), one class
each in the registry :data:`PROFILES` (a climber's ``profile``).

A profile knows its name, its integer ``code`` (the branch of the one compiled dispatch,
:func:`tts_petsc.physics.kernels.climbers.travelled`, where its distance travelled s(t), rate
and acceleration are written), how it packs a climber's parameters for the compiled passes
(:meth:`Profile.pack`), and what the set-up and the steppers need from it: its speed jumps
(:meth:`Profile.velocity_jumps`), breakpoints and arrival time.  p = p0 + sign s.

``constant``: s = V clip(t - t_d, 0, D/V); speed V from the start (t = t_d, included) to the
arrival (t_d + D/V, included), then at rest at the end of its path.  The two speed jumps enter
the acceleration as impulses spread over the step that holds them (:func:`jump_in_step`); the
comparisons with t are made against the jump times themselves, so that the path's rate and the
step a jump is assigned to never disagree by round-off.

``start-stop`` (Eq. 26, corrected): with t' = t - t_d, t_a = tau L_eq/V, t_b = L_eq/V,
t_c = (1 + tau) L_eq/V, distance travelled

    s(t') = V t'/2 - (tau L_eq / 2 pi) sin(pi t'/t_a)               0 <= t' <= t_a
          = V t' - tau L_eq / 2                                      t_a <= t' <= t_b
          = V t'/2 + (1 - tau) L_eq / 2 + (tau L_eq / 2 pi) sin(pi (t' - t_b)/t_a)   t_b <= t' <= t_c

The paper's Eq. 26 is consistent only with alpha = tau and beta = 2/tau (position and speed are then
continuous at t_a and t_b, the speed is V (1 - cos(pi t'/t_a))/2 while accelerating, and
s(t_c) = L_eq).  It is smooth in speed: no jumps.

A new profile is one class here (registered with :func:`register`) plus its branch in the
compiled dispatch; a code the dispatch does not know is refused there.
"""
from __future__ import annotations

import functools

import numpy as np

from .registry import Registry

#: Parameter slots a profile may pack (:meth:`Profile.pack`).
PARAMETER_SLOTS = 3


class Profile:
    """Base of the profiles: what every profile provides (see the module docstring)."""
    name = None
    code = None

    def pack(self, climber):
        """The profile's parameters (at most :data:`PARAMETER_SLOTS` floats)."""
        raise NotImplementedError

    def velocity_jumps(self, climber):
        """Discontinuities of dp/dt: list of (time s, jump m/s, side), ``side`` "right" when the
        path takes the new speed at the jump time (a delayed start) and "left" when it keeps the
        old one there (the arrival)."""
        return []

    def breakpoints(self, climber):
        """Times (s) where the path changes formula."""
        raise NotImplementedError

    def arrival_time(self, climber):
        """Time (s) at which the climber reaches the end of its path."""
        raise NotImplementedError


class ConstantSpeed(Profile):
    """``constant``: speed V from t_d for D/V (parameters V m/s, D m)."""
    name = "constant"
    code = 0

    def pack(self, climber):
        return (climber.speed, climber.distance)

    def velocity_jumps(self, climber):
        v = climber.sign * climber.speed
        jumps = [(self.arrival_time(climber), -v, "left")]
        if climber.delay > 0.0:
            jumps.insert(0, (climber.delay, v, "right"))
        return jumps

    def breakpoints(self, climber):
        return [climber.delay, climber.delay + climber.distance / climber.speed]

    def arrival_time(self, climber):
        return climber.delay + climber.distance / climber.speed


class StartStop(Profile):
    """``start-stop`` (Eq. 26): accelerate over tau L/V, cruise at V, brake over tau L/V
    (parameters V m/s, L_eq m, tau)."""
    name = "start-stop"
    code = 1

    def pack(self, climber):
        return (climber.speed, climber.distance, climber.tau)

    def breakpoints(self, climber):
        t_move = climber.distance / climber.speed
        t_a = climber.tau * t_move
        return [climber.delay + t for t in (0.0, t_a, t_move, t_move + t_a)]

    def arrival_time(self, climber):
        return climber.delay + climber.distance / climber.speed * (1.0 + climber.tau)


#: The profiles a climber may name (``profile``).
PROFILES = Registry("climber profile", "profile", "profiles")
register = PROFILES.register

for _profile in (ConstantSpeed, StartStop):
    register(_profile)


def profile_of(climber):
    """The registered profile a climber names; an unknown name is an error, never a default."""
    return PROFILES.named(climber.profile)


#: Columns of a climber's row (:func:`climber_row`): the profile's code, start p0 (m), sign of
#: travel in p, delay t_d (s), then the profile's parameters.
CL_CODE, CL_START, CL_SIGN, CL_DELAY, CL_PARAMS = range(5)
ROW = CL_PARAMS + PARAMETER_SLOTS


@functools.lru_cache(maxsize=1024)
def climber_row(climber):
    """(ROW,) float64 row of a climber for the compiled path (read-only, kept per climber)."""
    profile = profile_of(climber)
    values = tuple(float(v) for v in profile.pack(climber))
    if len(values) > PARAMETER_SLOTS:
        raise ValueError(f"climber profile {profile.name!r} packs {len(values)} parameters; at most {PARAMETER_SLOTS}")
    row = np.array([float(profile.code), climber.start, climber.sign, climber.delay] + list(values)
                   + [0.0] * (PARAMETER_SLOTS - len(values)))
    row.flags.writeable = False
    return row


def climber_table(climbers):
    """(n_climbers, ROW) float64 table of the scene's climbers for the compiled passes."""
    return np.array([climber_row(c) for c in climbers], dtype=float).reshape(len(climbers), ROW)


#: Columns of :func:`jump_table`: time (s), jump of dp/dt (m/s), side (1: "right", 0: "left"),
#: climber index.
JUMP_TIME, JUMP_DV, JUMP_SIDE, JUMP_CLIMBER = range(4)


def jump_table(climbers):
    """(n_jumps, 4) float64 table of every climber's speed jumps for the compiled passes."""
    rows = [[tj, dv, 1.0 if side == "right" else 0.0, j]
            for j, c in enumerate(climbers) for tj, dv, side in velocity_jumps(c)]
    return np.array(rows, dtype=float).reshape(len(rows), 4)


def climber_path(climber, t):
    """Material coordinate (m), its rate (m/s) and acceleration (m/s^2) at time t (s), from the
    compiled path (numba is imported at the first call: the scene loader starts without it)."""
    from .kernels.climbers import path_at
    p, pd, pdd = path_at(climber_row(climber), float(t))
    return float(p), float(pd), float(pdd)


def velocity_jumps(climber):
    """The climber's speed jumps (:meth:`Profile.velocity_jumps`)."""
    return profile_of(climber).velocity_jumps(climber)


def breakpoints(climber):
    """Times (s) where the climber's path changes formula (:meth:`Profile.breakpoints`)."""
    return profile_of(climber).breakpoints(climber)


def arrival_time(climber):
    """Time (s) at which the climber reaches the end of its path (:meth:`Profile.arrival_time`)."""
    return profile_of(climber).arrival_time(climber)


def jump_in_step(tj, side, t0, t1):
    """Does the jump at tj (``side`` as in :meth:`Profile.velocity_jumps`) fall in the step from
    t0 to t1 (s)?  The compiled test (:func:`tts_petsc.physics.kernels.climbers.jump_inside`),
    run as Python."""
    from .kernels.climbers import jump_inside
    return getattr(jump_inside, "py_func", jump_inside)(tj, side == "right", t0, t1)
