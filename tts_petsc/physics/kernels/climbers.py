r"""Climber paths, written once on the compiled side: each profile's distance travelled s(t), its
rate and acceleration (one function per profile, formulas in :mod:`tts_petsc.physics.profiles`),
the one dispatch on the profile's code (:func:`travelled`), and the paths of all climbers with
the impulse of the speed jumps inside a step (:func:`climber_paths_into`).

A climber is a row of :func:`tts_petsc.physics.profiles.climber_row`: code, start p0 (m), sign
of travel, delay t_d (s), the profile's parameters.
"""
from __future__ import annotations

import numpy as np

from ..profiles import (CL_CODE, CL_DELAY, CL_PARAMS, CL_SIGN, CL_START, JUMP_CLIMBER, JUMP_DV, JUMP_SIDE,
                        JUMP_TIME, ROW, ConstantSpeed, StartStop, climber_table, jump_table)
from .jit import jit

CONSTANT, START_STOP = ConstantSpeed.code, StartStop.code
#: The codes :func:`travelled` has a branch for.
COMPILED_CODES = (CONSTANT, START_STOP)


@jit
def _constant(c, t):
    """Speed V from t_d (included) to the arrival t_d + D/V (included) (parameters V, D)."""
    V, L, delay = c[CL_PARAMS], c[CL_PARAMS + 1], c[CL_DELAY]
    if t < delay:
        return 0.0, 0.0, 0.0
    if t > delay + L / V:                       # profiles.ConstantSpeed.arrival_time, the same operations
        return L, 0.0, 0.0
    return min(V * (t - delay), L), V, 0.0


@jit
def _start_stop(c, t):
    """Eq. 26 (parameters V, L_eq, tau)."""
    V, L, tau = c[CL_PARAMS], c[CL_PARAMS + 1], c[CL_PARAMS + 2]
    tp = t - c[CL_DELAY]
    ta, tb, tc = tau * L / V, L / V, (1.0 + tau) * L / V
    k = np.pi / ta
    if tp <= 0.0:
        return 0.0, 0.0, 0.0
    if tp <= ta:
        return (0.5 * V * tp - tau * L / (2 * np.pi) * np.sin(k * tp), 0.5 * V * (1.0 - np.cos(k * tp)),
                0.5 * V * k * np.sin(k * tp))
    if tp <= tb:
        return V * tp - 0.5 * tau * L, V, 0.0
    if tp <= tc:
        u = tp - tb
        return (0.5 * V * tp + 0.5 * (1.0 - tau) * L + tau * L / (2 * np.pi) * np.sin(k * u),
                0.5 * V * (1.0 + np.cos(k * u)), -0.5 * V * k * np.sin(k * u))
    return L, 0.0, 0.0


@jit
def travelled(c, t):
    """Distance travelled s (m), ds/dt and d^2s/dt^2 at time t (s) of the climber in row c, by
    its profile's code.  An unknown code raises ValueError: it is never run as another profile."""
    code = c[CL_CODE]
    if code == CONSTANT:
        return _constant(c, t)
    if code == START_STOP:
        return _start_stop(c, t)
    raise ValueError("climber paths: a profile code with no branch in the compiled dispatch (kernels/climbers.py)")


@jit
def path_at(c, t):
    """p = p0 + sign s (m), dp/dt and d^2p/dt^2 of the climber in row c at time t (s)."""
    s, sd, sdd = travelled(c, t)
    sign = c[CL_SIGN]
    return c[CL_START] + sign * s, sign * sd, sign * sdd


@jit
def jump_inside(tj, right, t0, t1):
    """Does a speed jump at tj fall in the step from t0 to t1 (s)?  The steps partition the time
    line exactly when t0 is the previous step's t1 (as the integrator's own times are): a
    delayed start (``right``: the path takes the new speed at tj) at a step's end belongs to that
    step, an arrival at a step's start to the step after it."""
    return (t0 < tj <= t1) if right else (t0 <= tj < t1)


@jit
def climber_paths_into(table, jumps, t, t0, h, out):
    """Material coordinate, rate and acceleration of every climber at time t into out (n, 3);
    with a step length h > 0 the speed jumps inside the step from t0 to t0 + h enter the
    acceleration as an impulse spread over the step (what backward Euler does with a jump; every
    stage of the step sees the same impulse, so the momentum it gives is the jump's)."""
    n = table.shape[0]
    if out.shape[0] != n or out.shape[1] != 3 or table.shape[1] != ROW or jumps.shape[1] != 4:
        raise ValueError("climber paths: table (n, ROW), jumps (m, 4), out (n, 3)")
    for j in range(n):
        out[j, 0], out[j, 1], out[j, 2] = path_at(table[j], t)
    if h > 0.0:
        t1 = t0 + h
        for i in range(jumps.shape[0]):
            if jump_inside(jumps[i, JUMP_TIME], jumps[i, JUMP_SIDE] == 1.0, t0, t1):
                j = int(jumps[i, JUMP_CLIMBER])
                out[j, 2] += jumps[i, JUMP_DV] / h


def climber_paths(climbers, t, h=None, t0=None):
    """(n_climbers, 3) array of (p, dp/dt, d^2p/dt^2) of the scene's climbers at time t (the
    impulse of a speed jump in the step of length h from t0, default t - h)."""
    out = np.empty((len(climbers), 3))
    h = float(h or 0.0)
    climber_paths_into(climber_table(climbers), jump_table(climbers), float(t),
                       float(t - h if t0 is None else t0), h, out)
    return out
