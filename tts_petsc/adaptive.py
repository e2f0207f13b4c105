"""Where error-controlled steps must end, and how long the next one may be (no PETSc).

With ``time.tolerance`` the step length is PETSc's (TSAdapt over the local error estimate of
TSBDF, on node positions only: :func:`tts_petsc.solver.error_tolerance_vector`, scaled by
:func:`local_tolerance`); the error-controlled stepper
(:class:`tts_petsc.stepping.ErrorControlledStepper`) asks a :class:`StepPlanner` before each step
to cut it so that it ends, to within an ulp, on

* the next output time k ``time.output`` and ``time.end``;
* every breakpoint of a climber's path (:func:`tts_petsc.physics.profiles.breakpoints`);
* both ends of each *jump step*: a constant-speed profile's speed jumps at a start or an arrival,
  and the jump is spread over the step that contains it as an impulse
  (:func:`tts_petsc.physics.kernels.climbers.climber_paths_into`), the step before a start
  (``side`` "right") or after an arrival ("left").  That step is cut to
  ``tolerance / (4 |jump|)`` (the position error of spreading a speed jump over a step of length h
  is at most h |jump|; 4 is :data:`ERROR_ACCUMULATION`), taken with backward Euler (which
  delivers the whole impulse in the step: BDF2 would deliver 2/3 of it and the rest over the
  following steps, and a restarted BDF2 step 1.25 or 0.5 of it), accepted whatever the error estimate says (a jump is not smooth: its estimate does
  not shrink with h), and followed by a restart of the BDF history (the next estimate must not
  span the jump).

A cut step ends on its stop by a stretch of up to :data:`STRETCH` of the proposed length, or is
halved when two steps reach the stop (as PETSc's own match-step rule), so that no sliver of a step
is left before a stop.
"""
from __future__ import annotations

import bisect
import math

from .physics.profiles import breakpoints, jump_in_step, velocity_jumps

#: A proposed step may grow by this fraction to end on a stop (PETSc's match-step rule uses 1 %;
#: the adaptor proposes 0.9 of the step its estimate allows, 0.73 of the error for BDF2).
STRETCH = 0.1

#: How much more than the sum of its steps' estimated local errors a run's position error is, at
#: most, as measured (README "Error-controlled steps"): up to 3.3 times in Case 2 over 3,000 s, 2.0
#: over 9,800 s (the velocity errors, which the norm does not weigh, add to the positions in the
#: following steps), 1.5 in Case 1, 0.25 with three climbers.  The local budget is divided by it:
#: not a bound, a measured factor with a margin.
ERROR_ACCUMULATION = 4.0


def local_tolerance(time, h):
    """The local error a step of length h (s) may make in any node position, m: its share
    h / time.end of ``time.tolerance``, divided by :data:`ERROR_ACCUMULATION` (error per unit step:
    the local errors of the whole run sum to a quarter of the tolerance)."""
    return time.tolerance * h / (time.end * ERROR_ACCUMULATION)


class StepPlanner:
    """Step lengths of an adaptive run.

    Parameters
    ----------
    scene : Scene
        With ``time.tolerance`` set.
    dt_max : float
        The largest step, s (``time.dt_max``, or ``-ts_adapt_dt_max``, which wins).
    """

    def __init__(self, scene, dt_max):
        time = scene.time
        self.end = time.end
        self.dt_max = dt_max
        self.tolerance = time.tolerance
        self.eps = 1e-9 * time.dt                 #: times closer than this are the same stop, s
        self.jumps = [jump for c in scene.climbers for jump in velocity_jumps(c)]
        stops = {t: False for c in scene.climbers for t in breakpoints(c)}
        for tj, dv, side in self.jumps:
            h = self.jump_step(dv)
            if side == "right":                  # a start: the step ending on tj carries it
                stops.update({tj - h: False, tj: False})
            else:                                # an arrival: the step starting on tj
                stops.update({tj: True, tj + h: False})
        self.stops = sorted(t for t in stops if 0.0 < t < self.end)
        #: For each stop: must a step end on or before it (an arrival: the step that ends past
        #: it would carry its jump), rather than on or after it?
        self.not_past = [stops[t] for t in self.stops]

    def jump_step(self, dv):
        """Length of the step that carries a speed jump dv (m/s): its position error h |dv| is
        the tolerance over :data:`ERROR_ACCUMULATION`, what all the run's local errors may add up
        to (s; at least 1e-6 ``time.dt``, a thousand times the closest two stops may be)."""
        return min(max(self.tolerance / (ERROR_ACCUMULATION * abs(dv)), 1e3 * self.eps), self.dt_max)

    def next_stop(self, t, next_output):
        """(time, not_past) of the first stop after t (s): a breakpoint, the next output time,
        or ``time.end``; ``not_past``: a step must end on or before it, not after."""
        i = bisect.bisect_right(self.stops, t + self.eps)
        stop = (min(next_output, self.end), False)
        if i < len(self.stops) and self.stops[i] <= stop[0]:
            stop = (self.stops[i], self.not_past[i])
        return stop

    def length(self, t, proposal, next_output):
        """The length of the step from t (s) given the adaptor's proposal (s): onto the next
        stop, half way to it, or the proposal (at most ``dt_max``)."""
        h = min(proposal, self.dt_max)
        stop, not_past = self.next_stop(t, next_output)
        left = stop - t
        if h * (1.0 + STRETCH) >= left and left <= self.dt_max:
            return landing(t, stop, not_past)
        if 2.0 * h > left:
            return 0.5 * left
        return h

    def jump_inside(self, t, h):
        """Does the step from t of length h carry a speed jump (the test of the assembly's
        impulse, :func:`tts_petsc.physics.profiles.jump_in_step`)?"""
        return any(jump_in_step(tj, side, t, t + h) for tj, _, side in self.jumps)


def landing(t, stop, not_past=False):
    """The step length h (s) from t that ends on ``stop`` to the last bit or so: t + h >= stop,
    or with ``not_past`` t + h <= stop, within an ulp of stop.  (t + (stop - t) may miss stop by an
    ulp, on either side: 0.22865592468643925 + (46.83681864528722 - 0.22865592468643925) is
    46.83681864528721; and no h may give stop exactly.)  PETSc computes a step's end as t + h too,
    so a speed jump at a stop falls in the step the planner says."""
    h = stop - t
    ulp = math.ulp(stop)
    if not_past:
        while t + h > stop:
            h -= ulp
    else:
        while t + h < stop:
            h += ulp
    return h


def dt_max_of(options, scene):
    """The largest step: ``-ts_adapt_dt_max`` in the options in force, else ``time.dt_max``, else
    ``time.dt`` (s)."""
    value = options.get("ts_adapt_dt_max")
    if value not in (None, ""):
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if math.isfinite(number) and number > 0:
            return number
    return scene.time.dt_max if scene.time.dt_max is not None else scene.time.dt
