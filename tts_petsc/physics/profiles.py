r"""Prescribed climber paths p_j(t) along the tether (paper Eqs. 20, 26).

``constant``: p = p0 + sign V clip(t - t_d, 0, D/V); speed V from the start (t = t_d, included)
to the arrival (t_d + D/V, included), then at rest at the end of its path.  The two speed jumps
enter the acceleration as impulses spread over the step that holds them (:func:`velocity_jumps`,
:func:`impulse_acceleration`); the comparisons with t are made against the jump times themselves,
so that the path's rate and the step a jump is assigned to never disagree by round-off.

``start-stop`` (Eq. 26, corrected): with t' = t - t_d, t_a = tau L_eq/V, t_b = L_eq/V,
t_c = (1 + tau) L_eq/V, distance travelled

    s(t') = V t'/2 - (tau L_eq / 2 pi) sin(pi t'/t_a)               0 <= t' <= t_a
          = V t' - tau L_eq / 2                                      t_a <= t' <= t_b
          = V t'/2 + (1 - tau) L_eq / 2 + (tau L_eq / 2 pi) sin(pi (t' - t_b)/t_a)   t_b <= t' <= t_c

The paper's Eq. 26 is consistent only with alpha = tau and beta = 2/tau (position and speed are then
continuous at t_a and t_b, the speed is V (1 - cos(pi t'/t_a))/2 while accelerating, and
s(t_c) = L_eq).  p = p0 + sign s.
"""
from __future__ import annotations

import numpy as np


def climber_path(climber, t):
    """Material coordinate (m), its rate (m/s) and acceleration (m/s^2) at time t (s)."""
    V, L, sign = climber.speed, climber.distance, climber.sign
    tp = t - climber.delay
    if climber.profile == "constant":
        if t < climber.delay:
            s, sd = 0.0, 0.0
        elif t > arrival_time(climber):
            s, sd = L, 0.0
        else:
            s, sd = min(V * tp, L), V
        sdd = 0.0
    else:
        tau = climber.tau
        ta, tb, tc = tau * L / V, L / V, (1.0 + tau) * L / V
        k = np.pi / ta
        if tp <= 0.0:
            s, sd, sdd = 0.0, 0.0, 0.0
        elif tp <= ta:
            s = 0.5 * V * tp - tau * L / (2 * np.pi) * np.sin(k * tp)
            sd = 0.5 * V * (1.0 - np.cos(k * tp))
            sdd = 0.5 * V * k * np.sin(k * tp)
        elif tp <= tb:
            s, sd, sdd = V * tp - 0.5 * tau * L, V, 0.0
        elif tp <= tc:
            u = tp - tb
            s = 0.5 * V * tp + 0.5 * (1.0 - tau) * L + tau * L / (2 * np.pi) * np.sin(k * u)
            sd = 0.5 * V * (1.0 + np.cos(k * u))
            sdd = -0.5 * V * k * np.sin(k * u)
        else:
            s, sd, sdd = L, 0.0, 0.0
    return climber.start + sign * s, sign * sd, sign * sdd


def velocity_jumps(climber):
    """Discontinuities of dp/dt: list of (time s, jump m/s, side).  ``side`` is "right" when the
    path takes the new speed at the jump time (a delayed start) and "left" when it keeps the old
    one there (the arrival).  Only the constant profile has them; Eq. 26 is smooth in speed."""
    if climber.profile != "constant":
        return []
    v = climber.sign * climber.speed
    jumps = [(arrival_time(climber), -v, "left")]
    if climber.delay > 0.0:
        jumps.insert(0, (climber.delay, v, "right"))
    return jumps


def jump_in_step(tj, side, t0, t1):
    """Does the jump at tj (``side`` as in :func:`velocity_jumps`) fall in the step from t0 to t1
    (s)?  The steps partition the time line exactly when t0 is the previous step's t1 (as the
    integrator's own times are): a delayed start at a step's end belongs to that step, an arrival
    at a step's start to the step after it (the path keeps its old speed at the arrival time)."""
    return (t0 < tj <= t1) if side == "right" else (t0 <= tj < t1)


def impulse_acceleration(jumps, t0, h):
    """Acceleration (m/s^2) that spreads the velocity jumps inside the step from t0 of length h
    (s) over that step (what backward Euler does with a jump; first order at that step).  Every
    stage of the step (BDF2's half step at a restart, a theta method's midpoint) sees the same
    impulse: the momentum it gives is the jump's whatever stages the integrator takes."""
    a = 0.0
    t1 = t0 + h
    for tj, dv, side in jumps:
        if jump_in_step(tj, side, t0, t1):
            a += dv / h
    return a


def breakpoints(climber):
    """Times (s) where the path changes formula: start, (end of acceleration, start of braking,)
    arrival."""
    t_move = climber.distance / climber.speed
    if climber.profile == "constant":
        return [climber.delay, climber.delay + t_move]
    t_a = climber.tau * t_move
    return [climber.delay + t for t in (0.0, t_a, t_move, t_move + t_a)]


def arrival_time(climber):
    """Time (s) at which the climber reaches the end of its path."""
    T = climber.distance / climber.speed
    if climber.profile == "start-stop":
        T *= 1.0 + climber.tau
    return climber.delay + T
