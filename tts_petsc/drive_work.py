"""The climbers' drive work, W = sum_j int lambda_j w_j dt: the right-hand side of the energy
balance dE/dt = sum_j lambda_j w_j, booked by the driver after every step (no PETSc).

Trapezoid, except around a speed jump of a climber (a constant-speed profile starting after a
delay, or arriving).  The step from t0 to t1 = t0 + h that holds a jump at tj carries its impulse
J, spread over the step (:func:`tts_petsc.physics.kernels.climbers.climber_paths_into`), so its end
force is lambda_{n+1} = J / h + F^+ (the regular drive force after the jump).  An impulsive
constraint does the work J (w^- + w^+) / 2 (the jump of the kinetic energy
(1/2) (v^+ - v^-) . M (v^+ + v^-), with M (v^+ - v^-) the impulse), and the regular force
F^- (p(tj) - p(t0)) + F^+ (p(t1) - p(tj)) over the step.  With F^- ~ lambda_n and F^+ ~
lambda_{n+2} (the next step's end force, the first regular value after the jump):

    W = h (lambda_{n+1} - lambda_{n+2}) (w^- + w^+) / 2 + lambda_n (p(tj) - p(t0))
        + lambda_{n+2} (p(t1) - p(tj)),

counted in two parts: what is known when the step is taken, and the lambda_{n+2} terms with the
next step, which counts its own work as lambda_{n+2} times the path's displacement (its left end
lambda_{n+1} is no point value of the force: the trapezoid there would count h lambda_{n+1} w^+ / 2
= J w^+ / 2 once more, which is zero at an arrival but the whole impulse's work at a delayed
start, 450 J of 12 kJ at 10 m/s at every dt).  Each step's error is O(h) in the force, so the
balance closes at first order in dt whatever the jump's place in the step.  A step retried in
shorter sub-steps is integrated sub-step by sub-step.
"""
from __future__ import annotations

import numpy as np

from .physics.profiles import climber_path, jump_in_step, velocity_jumps


class DriveWork:
    """Books the drive work of each step into a :class:`~tts_petsc.run_state.RunState`
    (``drive_work``, J; ``drive_left`` and ``drive_pending``, what the next step starts from)."""

    def __init__(self, climbers):
        self._climbers = climbers
        self._jumps = [velocity_jumps(c) for c in climbers]
        self._all_jumps = [(tj, side) for jumps in self._jumps for tj, _, side in jumps]

    def add(self, state, substeps):
        """Add the work of a step's accepted ``substeps`` (:class:`~tts_petsc.stepping.Substep`)."""
        if not self._jumps:
            return
        for substep in substeps:
            state.drive_work += self._work(state, substep.start, substep.end, substep.drive)

    def _work(self, state, t0, t1, right):
        """The work (J) of the sub-step from t0 to t1 (s) whose end drive is ``right`` (q, 2: N,
        m/s); sets ``state.drive_left`` to what the next sub-step starts from (a NaN force after a
        jump) and ``state.drive_pending`` to the displacements (m) whose work waits for it."""
        h = t1 - t0
        stored = state.drive_left
        if stored is not None and state.drive_pending is None and not np.isnan(stored[:, 0]).any() \
                and not any(jump_in_step(tj, side, t0, t1) for tj, side in self._all_jumps):
            # The common step (no jump in it or just before it): the trapezoid of the loop below.
            state.drive_left = right.copy()
            return float((0.5 * h * (stored[:, 0] * stored[:, 1] + right[:, 0] * right[:, 1])).sum())
        left = right if stored is None else stored
        pending = np.zeros(len(self._climbers)) if state.drive_pending is None else state.drive_pending.copy()
        ended = right.copy()
        work = 0.0
        for j, (climber, jumps) in enumerate(zip(self._climbers, self._jumps)):
            force = right[j, 0]
            inside = [tj for tj, _, side in jumps if jump_in_step(tj, side, t0, t1)]
            if inside:
                (p0, w0, _), (p1, w1, _) = climber_path(climber, t0), climber_path(climber, t1)
                pj = climber_path(climber, min(inside))[0]
                work += 0.5 * h * force * (w0 + w1)
                pending[j] += (p1 - pj) - 0.5 * h * (w0 + w1)
                if stored is None or np.isnan(left[j, 0]):
                    pending[j] += pj - p0                # no force before the jump known: F^+
                else:
                    work += left[j, 0] * (pj - p0)
                ended[j, 0] = np.nan
                continue
            if np.isnan(left[j, 0]):                       # the step after a jump
                work += force * (climber_path(climber, t1)[0] - climber_path(climber, t0)[0])
            else:
                work += 0.5 * h * (left[j, 0] * left[j, 1] + force * right[j, 1])
            work += force * pending[j]
            pending[j] = 0.0
        state.drive_left = ended
        state.drive_pending = pending if np.any(pending) else None
        return work
