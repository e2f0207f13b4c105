"""Hooks: what happens around the time steps of a run, each with its own cadence.

The time loop (:meth:`tts_petsc.driver.Simulation.run`) calls, on every rank and in list order,

* ``start(sim)`` once, after set-up and before the first output;
* ``step(sim)`` after every accepted time step;
* ``output(sim, frame)`` at output times (``time.output``), with ``frame`` the diagnostics dict
  of README "Outputs" on rank 0 and None on the other ranks;
* ``remesh(sim, event)`` after a divide or merge (``event``: a record of ``/remesh``);
* ``after_step(sim)`` at the end of each step's work (outputs written, remeshing done): the run
  state is then complete (checkpoints);
* ``finish(sim, result)`` once at the end, whatever the status (completed, failed, interrupted).

``sim`` is the :class:`~tts_petsc.driver.Simulation`: ``sim.state`` is its
:class:`~tts_petsc.run_state.RunState` (time, drive work, counters, ...), ``sim.scene`` the scene.
A user hook subclasses :class:`Hook`; a plain callable ``f(sim, frame)`` is an output hook.
The built-in hooks below are the run's own bookkeeping; a scene pays only for those it needs
(no remesh planning without ``[remesh]``, no files without an output directory).
"""
from __future__ import annotations

import json
import time as wallclock
from pathlib import Path

import numpy as np

from .layout import CLIMBER, X_DOFS
from .physics.vectors import cross
from .result import SERIES


class Hook:
    """Base class of hooks: override the events you need (module doc)."""

    def start(self, sim):
        pass

    def step(self, sim):
        pass

    def output(self, sim, frame):
        pass

    def remesh(self, sim, event):
        pass

    def after_step(self, sim):
        pass

    def finish(self, sim, result):
        pass


class OutputFunction(Hook):
    """A callable ``f(sim, frame)`` run at output times."""

    def __init__(self, function):
        self.function = function

    def output(self, sim, frame):
        self.function(sim, frame)


def as_hook(hook) -> Hook:
    if isinstance(hook, Hook):
        return hook
    if callable(hook):
        return OutputFunction(hook)
    raise TypeError(f"hooks: {hook!r} is neither a Hook nor a callable f(sim, frame)")


class SolverStatistics(Hook):
    """Counters of the run state (steps, Newton and linear iterations) and the per-step records
    of ``/solver`` (time, dt, iterations, converged reason, wall time), kept until taken."""

    FIELDS = ("time", "dt", "newton_iterations", "linear_iterations", "converged_reason", "wall_time")

    def __init__(self):
        self.records = {k: [] for k in self.FIELDS}
        self._start = wallclock.perf_counter()

    def start(self, sim):
        self._start = wallclock.perf_counter()

    def step(self, sim):
        snes = sim.ts.getSNES()
        newton, linear = snes.getIterationNumber(), snes.getLinearSolveIterations()
        state = sim.state
        state.steps += 1
        state.newton_iterations += newton
        state.linear_iterations += linear
        r = self.records
        r["time"].append(state.time)
        r["dt"].append(sim.last_dt)
        r["newton_iterations"].append(newton)
        r["linear_iterations"].append(linear)
        r["converged_reason"].append(int(snes.getConvergedReason()))
        r["wall_time"].append(wallclock.perf_counter() - self._start)

    def take(self) -> dict:
        """The records since the last call (and forget them)."""
        taken = {k: list(v) for k, v in self.records.items()}
        for v in self.records.values():
            v.clear()
        return taken


class DriveWork(Hook):
    """Integrates the climbers' drive power sum_j lambda_j w_j over each (sub-)step into
    ``sim.state.drive_work``: the right-hand side of the energy balance dE/dt = sum_j lambda_j w_j.

    Trapezoid, except around a speed jump of a climber (a constant-speed profile starting after a
    delay, or arriving).  The step from t0 to t1 = t0 + h that holds a jump at tj carries its
    impulse J, spread over the step (:func:`tts_petsc.physics.profiles.impulse_acceleration`), so
    its end force is lambda_{n+1} = J / h + F^+ (the regular drive force after the jump).  An
    impulsive constraint does the work J (w^- + w^+) / 2 (the jump of the kinetic energy
    (1/2) (v^+ - v^-) . M (v^+ + v^-), with M (v^+ - v^-) the impulse), and the regular force
    F^- (p(tj) - p(t0)) + F^+ (p(t1) - p(tj)) over the step.  With F^- ~ lambda_n and
    F^+ ~ lambda_{n+2} (the next step's end force, the first regular value after the jump):

        W = h (lambda_{n+1} - lambda_{n+2}) (w^- + w^+) / 2 + lambda_n (p(tj) - p(t0))
            + lambda_{n+2} (p(t1) - p(tj)),

    counted in two parts: what is known when the step is taken, and the lambda_{n+2} terms with
    the next step, which counts its own work as lambda_{n+2} times the path's displacement (its
    left end lambda_{n+1} is no point value of the force: the trapezoid there would count
    h lambda_{n+1} w^+ / 2 = J w^+ / 2 once more, which is zero at an arrival but the whole
    impulse's work at a delayed start, 450 J of 12 kJ at 10 m/s at every dt).  Each step's error
    is O(h) in the force, so the balance closes at first order in dt whatever the jump's place in
    the step.  A step retried in shorter sub-steps is integrated sub-step by sub-step."""

    def __init__(self):
        self._jumps = self._climbers = None

    def start(self, sim):
        from .physics.profiles import velocity_jumps
        self._climbers = sim.scene.climbers
        self._jumps = [velocity_jumps(c) for c in self._climbers]
        self._all_jumps = [(tj, side) for jumps in self._jumps for tj, _, side in jumps]

    def step(self, sim):
        state = sim.state
        if not self._jumps:
            return
        for t0, t1, right in sim.substeps:
            state.drive_work += self._work(state, t0, t1, right)

    def _work(self, state, t0, t1, right):
        """The work (J) of the sub-step from t0 to t1 (s) whose end drive is ``right`` (q, 2: N,
        m/s); sets ``state.drive_left`` to what the next sub-step starts from (a NaN force after a
        jump) and ``state.drive_pending`` to the displacements (m) whose work waits for it."""
        from .physics.profiles import climber_path, jump_in_step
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


class Progress(Hook):
    """One line every ``seconds`` of wall time (rank 0)."""

    def __init__(self, seconds=10.0):
        self.seconds = seconds
        self._start = self._last = wallclock.perf_counter()

    def start(self, sim):
        self._start = self._last = wallclock.perf_counter()

    def step(self, sim):
        now = wallclock.perf_counter()
        if now - self._last <= self.seconds:
            return
        self._last = now
        s, end = sim.state, sim.scene.time.end
        step = f" (dt {sim.last_dt:.3g} s, {s.step_rejections} rejected)" if sim.adaptive else ""
        sim.print(f"  t = {s.time:10.2f} s / {end:g} s ({100 * s.time / end:5.1f} %), step {s.steps}{step}, "
                  f"{s.nodes.count - 1} elements, {len(s.remesh_events)} remesh events, "
                  f"{now - self._start:7.1f} s wall")


class RemeshPlanner(Hook):
    """After each step, asks :func:`tts_petsc.remesh.plan` whether the mesh must be divided or
    merged next to a climber; the loop applies the action before the next step."""

    def __init__(self):
        self._rows_for = self._rows = None      # the node list, and the rows the plan reads

    def step(self, sim):
        from . import remesh
        if sim.at_end():
            return
        # Lengths, w and kink distances are rotation-invariant: rotating-frame positions do; and
        # the plan reads the climbers' neighbourhoods only: those rows are gathered, not the tether.
        nodes = sim.state.nodes
        if self._rows_for is None or self._rows_for[0] is not nodes or self._rows_for[1] is not sim.mesh:
            # a new mesh: a new node list, new owners
            self._rows_for, self._rows = (nodes, sim.mesh), remesh.plan_rows(nodes)
            self._positions = remesh.NodeRows.positions(self._rows)
            self._owned = sim.mesh.owned_rows(self._rows)
        rows = sim.mesh.gather_rows(sim.U, self._rows, self._owned)
        rows[:, X_DOFS] += sim.reference[self._rows]
        sim.pending_remesh = remesh.plan(nodes, remesh.NodeRows(self._rows, rows, self._positions),
                                         sim.scene.remesh, sim.scene.climbers)


def visible_energy(sim, frame, strain_initial):
    """The energy a run's user sees move at an output, J: the largest of the drive work |W|, the
    kinetic energy relative to the orbiting frame (``sim.diagnostics.kinetic_orbiting``, of the
    frame: :meth:`tts_petsc.diagnostics.Diagnostics.orbiting_kinetic_energy`; the climbers',
    the tether's and the satellites' motion about the centre of mass, with the rigid turning at
    the orbital rate left out; under uniform gravity the kinetic energy in the inertial frame) and
    the change of the strain energy since ``strain_initial`` (J).

    The scale the energy balance residual is judged on (:class:`EnergyBalance`,
    :class:`AccuracyWatch`).  Not the inertial kinetic and gravity energies: in orbit they swing
    by ~1e6-1e7 J a run (the centre of mass's orbit, the whole system turning with it), energy
    the integrator carries in the reference motion of the rotating frame almost exactly, and
    which hid residuals of the size of all the drive work.  The libration's gravity-gradient
    energy and the pendulum's potential energy under uniform gravity are exchanged with this
    kinetic energy, so they are of its size."""
    return max(abs(float(frame["energy/drive_work"])), float(sim.diagnostics.kinetic_orbiting),
               abs(float(frame["energy/strain"]) - strain_initial))


class EnergyBalance(Hook):
    """Tracks the energy balance total - total(0) = drive_work at output times (rank 0) and
    reports its largest residual among the run's figures (``energy_residual_max``, J, and the
    energy scale it is measured against, ``energy_scale``, J: the largest :func:`visible_energy`
    of the run).  Not meaningful with a prescribed (``fixed``) body that moves (on its orbit),
    whose constraint does work: the figure is then NaN (a body fixed under uniform gravity does
    no work)."""

    def __init__(self):
        self.residual_max = 0.0
        self.scale = 0.0
        self._strain_initial = None

    def output(self, sim, frame):
        if frame is None:
            return
        state = sim.state
        if state.energy_initial is None:
            state.energy_initial = float(frame["energy/total"])
        if self._strain_initial is None:
            self._strain_initial = float(frame["energy/strain"])
        residual = frame["energy/total"] - state.energy_initial - frame["energy/drive_work"]
        self.residual_max = max(self.residual_max, abs(float(residual)))
        self.scale = max(self.scale, visible_energy(sim, frame, self._strain_initial))

    def finish(self, sim, result):
        result.figures["energy_residual_max"] = float("nan") if sim.prescribed_body_moves() else self.residual_max
        result.figures["drive_work"] = float(sim.state.drive_work)
        result.figures["energy_scale"] = self.scale


class AccuracyWatch(Hook):
    """Warns (one line each, printed once and kept in ``result.warnings`` and ``result.h5``'s
    ``warnings`` attribute) when the run's own figures say its answer is poor:

    * ``time.dt`` above 1/50 of the libration period (in orbit 2 pi / (sqrt(3) omega), the
      in-plane pitch of a gravity-gradient-stabilised tether; under uniform gravity the pendulum
      2 pi sqrt(L / g)): implicit steps damp and slow the libration (Case 2 at dt = 100 s keeps
      half its amplitude);
    * ``time.dt`` above half the transverse period 2 l / c of the shortest taut segment
      (c = sqrt(T / rho A), the wave speed of NOTES): its oscillation is not resolved, and the
      implicit step damps it;
    * a climber whirling about the satellite its path ends next to (:meth:`_whirl`): the
      segment between them is reeled in while the centripetal force of the climber's motion
      about the satellite carries most of its tension, so their relative angular momentum h is
      kept (a central force) and reeling to the path's end r_e spins the climber up to h / r_e,
      with tension m h^2 / r_e^3 and a revolution in 2 pi r_e^2 / h; warned when that period is
      under 2 ``time.dt`` (no step the run could take follows it);
    * at the end of the run, the largest energy balance residual |E - E0 - W| above
      :attr:`ENERGY_FRACTION` of the energy the user sees move (:func:`visible_energy`: the
      largest drive work |W|, kinetic energy relative to the orbiting frame and change of the
      strain energy, J; not |E - E0|, which is the residual itself when nothing drives the
      tether, nor the orbital swing of the inertial kinetic and gravity energies), and above the
      round-off of the total energy (1e-12 of it); not with a prescribed body that moves (in
      orbit), whose constraint does work.  Judged on the whole run: a start-up transient (BDF2's
      first steps damp what the initial state excites) is small against what a long run
      exchanges, a dissipating integrator's residual grows with it.  A restarted run measures
      the changes from its first output and counts the residual it starts with as exchanged (it
      was judged before);
    * at the start, fixed steps of a theta method with theta < :attr:`THETA_DAMPED` (implicit
      midpoint, Crank-Nicolson) in a run that holds a climber's speed jump (the constant
      profile's delayed start or arrival): the impulse leaves an error in the algebraic
      variables (the material rates w, the drive forces) that the method multiplies by
      -(1 - theta) / theta at each step, so it never decays at theta = 0.5 (the paper's Case 2
      past its arrival gains 5.3 kJ, and its drive work reads -4.5 kJ, at every dt);
    * a step that ``-snes_type ksponly`` did not solve (:meth:`tts_petsc.driver.Simulation.
      unsolved`): its one linear solve left a residual above
      :data:`tts_petsc.driver.UNSOLVED_FACTOR` times the SNES tolerance and above
      :data:`tts_petsc.driver.UNSOLVED_FRACTION` of the residual it started from.

    The step is ``time.dt`` with fixed steps (checked at the start), and with error-controlled
    steps (``time.tolerance``) the steps taken: each one for the libration, the longest since the
    last output for the transverse period and the whirl."""

    LIBRATION_STEPS = 50
    ENERGY_FRACTION = 0.01
    #: theta methods below this damp the error a speed jump leaves by less than half a step
    THETA_DAMPED = 2.0 / 3.0

    def __init__(self):
        self.warnings = []
        self._said = set()
        self._scale = 0.0
        self._strain_initial = None     # strain energy at the first output, J
        self._residual = (0.0, 0.0, 0.0)  # largest balance residual, J: (residual, time s, round-off floor J)
        self._period = self._what = None
        self._longest = 0.0            # the longest step since the last output, s (adaptive)
        self._time_start = 0.0         # the run's (or restarted segment's) first time, s

    def warn(self, sim, kind, text):
        if kind in self._said:
            return
        self._said.add(kind)
        self.warnings.append(text)
        sim.print(f"tts-petsc: warning: {text}")

    def start(self, sim):
        scene = sim.scene
        self._time_start = sim.state.time
        if sim.gravity.orbiting:
            self._period = 2.0 * np.pi / (np.sqrt(3.0) * sim.state.omega)
            self._what = "the in-plane libration period 2 pi / (sqrt(3) omega)"
        else:
            self._period = 2.0 * np.pi * np.sqrt(scene.tether.length / max(scene.gravity.g, 1e-30))
            self._what = "the pendulum period 2 pi sqrt(L / g)"
        limit = self._period / self.LIBRATION_STEPS
        if not sim.adaptive and scene.time.dt > limit:
            self.warn(sim, "libration", f"time.dt = {scene.time.dt:g} s is above 1/{self.LIBRATION_STEPS} of "
                      f"{self._what} = {self._period:.4g} s: the implicit steps damp and slow the libration; "
                      f"time.dt <= {limit:.3g} s resolves it")
        self._undamped_jump(sim)

    def _undamped_jump(self, sim):
        """The theta-method warning (class doc)."""
        from .physics.profiles import jump_in_step, velocity_jumps
        ts = sim.ts
        if sim.adaptive or ts.getType() not in ("theta", "cn"):
            return
        theta = float(ts.getTheta())
        if theta >= self.THETA_DAMPED:
            return
        t, end = sim.state.time, sim.scene.time.end
        for j, climber in enumerate(sim.scene.climbers):
            for tj, dv, side in velocity_jumps(climber):
                if jump_in_step(tj, side, t, end):
                    what = "starts" if side == "right" else "stops"
                    method = "implicit midpoint" if ts.getType() == "theta" and not ts.getThetaEndpoint() \
                        else "the theta method" if ts.getType() == "theta" else "Crank-Nicolson"
                    self.warn(sim, "jump", f"climber {j} {what} abruptly at t = {tj:g} s ({abs(dv):g} m/s, the "
                              f"constant profile) and {method} (theta = {theta:g}) does not damp what the "
                              f"jump leaves in the material rates and drive forces: the energy balance and "
                              f"the drive work after it are wrong at every time.dt; use BDF2 (-ts_type bdf "
                              f"-ts_bdf_order 2, which takes the jump's step by backward Euler), "
                              f"error-controlled steps (time.tolerance, e.g. 1e-3), or the start-stop profile")
                    return

    def step(self, sim):
        unsolved = sim.unsolved
        if unsolved is not None and "unsolved" not in self._said:
            t, residual, start, tolerance = unsolved
            self.warn(sim, "unsolved", f"-snes_type ksponly: the step ending at t = {t:g} s is not solved: the "
                      f"residual after its one linear solve is {residual:.3g}, {residual / start:.2g} times the "
                      f"{start:.3g} it started from and {residual / tolerance:.2g} times the tolerance "
                      f"max(snes_atol, snes_rtol |F0|) = {tolerance:.3g} (the equations are far from linear "
                      f"over the step: a speed jump, a slack or taut change); the answer is not the model's: "
                      f"use Newton (-snes_type newtonls, the default), which iterates to the tolerance")
        if not sim.adaptive:
            return
        self._longest = max(self._longest, sim.last_dt)
        limit = self._period / self.LIBRATION_STEPS
        if sim.last_dt > limit:
            self.warn(sim, "libration", f"at t = {sim.state.time:g} s a step of {sim.last_dt:.4g} s is above "
                      f"1/{self.LIBRATION_STEPS} of {self._what} = {self._period:.4g} s: the implicit steps "
                      f"damp and slow the libration; time.dt_max <= {limit:.3g} s resolves it")

    def output(self, sim, frame):
        if sim.adaptive:
            step, self._longest = self._longest, 0.0
        else:
            step = sim.scene.time.dt
        if frame is None:
            return
        self._whirl(sim, frame, step)
        tension = frame["tether/element_tension"]
        lengths = np.diff(frame["tether/material_coordinate"])
        taut = tension > 0.0
        if taut.any():
            mu_l = sim.scene.tether.linear_density
            periods = 2.0 * lengths[taut] * np.sqrt(mu_l / tension[taut])
            k = int(np.argmin(periods))
            if step > 0.5 * periods[k]:
                what = f"2 time.dt = {2 * step:g} s" if not sim.adaptive else \
                    f"twice the longest step since the last output, {2 * step:.3g} s"
                why = "" if not sim.adaptive else \
                    " (the error estimate found its amplitude within time.tolerance; a smaller one follows it)"
                self.warn(sim, "transverse", f"at t = {sim.state.time:g} s the shortest taut segment "
                          f"({lengths[taut][k]:.4g} m at {tension[taut][k]:.4g} N) oscillates with a period of "
                          f"{periods[k]:.3g} s, under {what}: the implicit "
                          f"steps damp that oscillation instead of following it{why}")
        if sim.prescribed_body_moves() or sim.state.energy_initial is None:
            return
        residual = abs(frame["energy/total"] - sim.state.energy_initial - frame["energy/drive_work"])
        if self._strain_initial is None:
            self._strain_initial = float(frame["energy/strain"])
            if sim.state.outputs > 0:                    # a restart: judged before it
                self._scale = residual / self.ENERGY_FRACTION
        self._scale = max(self._scale, visible_energy(sim, frame, self._strain_initial))
        if residual > self._residual[0]:
            self._residual = (residual, sim.state.time, 1e-12 * abs(frame["energy/total"]))

    def _fixed_step_hint(self, sim):
        """What to do about a fixed-step run's energy balance: the speed jumps the run crossed (an
        abrupt start or stop excites oscillations of the short segments that a step of time.dt
        damps instead of following), error-controlled steps, a smaller time.dt, BDF2."""
        from .physics.profiles import velocity_jumps
        start, end = self._time_start, sim.state.time
        jumps = sorted(tj for c in sim.scene.climbers for tj, _, _ in velocity_jumps(c) if start <= tj < end)
        where = ""
        if jumps:
            listed = ", ".join(f"{tj:g}" for tj in jumps[:3]) + (" ..." if len(jumps) > 3 else "")
            where = (f" (the abrupt speed change at t = {listed} s excites oscillations that steps of "
                     f"time.dt = {sim.scene.time.dt:g} s damp instead of following)")
        remedies = ["error-controlled steps (time.tolerance, e.g. 1e-3)", "a smaller time.dt"]
        if sim.ts.getType() != "bdf":
            remedies.append("-ts_type bdf -ts_bdf_order 2")
        return (f"the integrator dissipates or the steps are too long{where}; "
                f"{', '.join(remedies[:-1])} or {remedies[-1]} reduce it")

    def _whirl(self, sim, frame, step):
        """The whirl warning (class doc), for each moving climber whose node ahead is a satellite,
        against steps of ``step`` s.  h = |d x v| with d, v the climber's inertial position and
        velocity relative to the satellite; m the reduced mass (the climber's own with a ``fixed``
        satellite)."""
        from .physics.profiles import climber_path
        if "whirl" in self._said:
            return
        nodes, scene, t = sim.state.nodes, sim.scene, sim.state.time
        X, V = frame["tether/position_inertial"], frame["tether/velocity_inertial"]
        tension = frame["tether/element_tension"]
        mass = sim.problem.node_mass
        last = nodes.count - 1
        for i in np.flatnonzero(nodes.kind == CLIMBER):
            climber = scene.climbers[nodes.climber[i]]
            s = i - 1 if climber.sign < 0 else i + 1
            if s not in (0, last) or climber_path(climber, t)[1] == 0.0:
                continue
            body = scene.main if s == 0 else scene.sub
            m = mass[i] if body.fixed else mass[i] * mass[s] / (mass[i] + mass[s])
            d, v = X[i] - X[s], V[i] - V[s]
            r = float(np.linalg.norm(d))
            h = float(np.linalg.norm(cross(d, v)))
            T = float(tension[min(i, s)])
            centripetal = m * (h / r) ** 2 / r
            r_end = abs(climber.end - nodes.material[s])
            period = 2.0 * np.pi * r_end ** 2 / max(h, 1e-300)
            if T > 0.0 and centripetal > 0.5 * T and period < 2.0 * step:
                which = "main" if s == 0 else "sub"
                self.warn(sim, "whirl", f"at t = {t:g} s climber {nodes.climber[i]} whirls about the {which} "
                          f"satellite, {r:.4g} m from it at {h / r:.3g} m/s across the line (centripetal force "
                          f"{centripetal:.3g} N of the {T:.3g} N tension): reeled in to its path's end "
                          f"{r_end:.3g} m from it with its angular momentum about it (h = {h:.4g} m^2/s, kept by a "
                          f"central force) it would turn at {h / r_end:.3g} m/s under {m * h ** 2 / r_end ** 3:.3g} N, "
                          f"a revolution in {period:.3g} s, which no time.dt follows; end the path farther from "
                          f"the satellite or move the climber slower")
                return

    def finish(self, sim, result):
        residual, time, floor = self._residual
        if residual > max(self.ENERGY_FRACTION * self._scale, floor):
            hint = ("the unresolved whirl warned about above; a smaller time.dt makes the drive work larger, "
                    "not the balance better") if "whirl" in self._said else (
                    "the theta method's undamped speed jump warned about above" if "jump" in self._said else
                    "the unsolved steps warned about above" if "unsolved" in self._said else
                    "the integrator dissipates or the steps are too long; a smaller time.tolerance reduces it"
                    if sim.adaptive else
                    self._fixed_step_hint(sim))
            self.warn(sim, "energy", f"the energy balance is off by up to {residual:.3g} J (at t = {time:g} s), "
                      f"over {100 * self.ENERGY_FRACTION:g} % of the energy that moves ({self._scale:.3g} J: "
                      f"the largest drive work, kinetic energy relative to the orbiting frame and strain "
                      f"energy change): {hint}")
        result.warnings = list(self.warnings)


class Series(Hook):
    """Stacks the per-output quantities (:data:`tts_petsc.result.SERIES`) into the result, and
    the run's summary figures from them (rank 0); with ``keep_frames`` every frame too."""

    def __init__(self, keep_frames=False):
        self.keep_frames = keep_frames
        self.times = []
        self.rows = {name: [] for name in SERIES}
        self.frames = []
        self.tension_min, self.tension_max = np.inf, -np.inf

    def output(self, sim, frame):
        if frame is None:
            return
        self.times.append(sim.state.time)
        for name in SERIES:
            self.rows[name].append(np.asarray(frame[name]))
        tension = frame["tether/element_tension"]
        self.tension_min = min(self.tension_min, float(tension.min()))
        self.tension_max = max(self.tension_max, float(tension.max()))
        if self.keep_frames:
            self.frames.append(frame)

    def finish(self, sim, result):
        result.times = np.asarray(self.times)
        if self.times:
            result.series = {name: np.stack(rows) for name, rows in self.rows.items()}
            alpha, beta = result.series["libration/alpha"], result.series["libration/beta"]
            result.figures.update({
                "max_abs_alpha_deg": np.degrees(np.abs(alpha).max(axis=0)).tolist(),
                "max_abs_beta_deg": np.degrees(np.abs(beta).max(axis=0)).tolist(),
                "tension_min": self.tension_min, "tension_max": self.tension_max,
            })
            force = result.series["climbers/drive_force"]
            if force.size:
                result.figures["max_abs_drive_force"] = np.abs(force).max(axis=0).tolist()
        result.frames = self.frames


class OutputFiles(Hook):
    """``result.h5`` and ``tether.h5`` + its two indexes in ``directory`` (rank 0): one output
    per output time, the per-step solver records of ``statistics``, remesh events and the final
    status; the provenance attributes on both HDF5 files (README "Outputs")."""

    def __init__(self, directory, statistics: SolverStatistics, resume=False):
        self.directory = Path(directory)
        self.statistics = statistics
        self.resume = resume
        self.writer = self.xdmf = None
        self._failure = None            # an error of a write between collective points (rank 0)
        self.checkpoints = None         #: the run's Checkpoints, whose last one precedes the status
        self.last_output = (None, None)  #: (time s, total energy J) of the last output (rank 0)

    def _on_rank0(self, sim, action):
        """Run ``action`` on rank 0 and share its failure: a file that cannot be written ends
        every rank with the same OutputError, not rank 0 alone (the others would wait for it in
        the next collective)."""
        from .io.results import OutputError
        from .io.swmr import FileBusyError
        message = self._failure
        if sim.comm.rank == 0 and message is None:
            try:
                action()
            except (OSError, RuntimeError) as error:     # OutputError, or an I/O error from h5py
                message = str(error) if isinstance(error, (OutputError, FileBusyError)) else \
                    f"{self.directory}: cannot write the outputs ({error})"
        if sim.comm.size > 1:
            message = sim.comm.tompi4py().bcast(message, root=0)
        if message is not None:
            self._failure = message
            raise OutputError(message)

    def start(self, sim):
        self._on_rank0(sim, lambda: self._open(sim))

    def _open(self, sim):
        from .io.results import ResultWriter, recover_result
        from .io.xdmf import TetherXdmfWriter
        provenance = run_provenance(sim)
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / "result.h5"
        if self.resume:
            from .io.xdmf import recover
            s = sim.state
            recover_result(path)
            recover(self.directory)
            self.writer = ResultWriter(path, provenance, resume=(s.outputs, s.steps, len(s.remesh_events)))
            resume_steps = s.outputs
        else:
            self.writer = ResultWriter(path, provenance)
            resume_steps = None
        # tether.h5 is committed in batches with result.h5 (and at least as often).
        self.xdmf = TetherXdmfWriter(self.directory, attributes=provenance, resume_steps=resume_steps,
                                     flush_every=self.writer.flush_every, flush_seconds=self.writer.flush_seconds)

    def flush(self, sim):
        """Commit everything queued (before a checkpoint records the output cursor); collective."""
        def commit():
            if self.writer is not None:
                self.xdmf.flush()
                self.writer.write_steps(self.statistics.take())
                self.writer.flush()
        self._on_rank0(sim, commit)

    def step(self, sim):
        # The heartbeat flush is rank 0's alone: a failure waits for the next collective point.
        if self.writer is not None and self._failure is None:
            try:
                if self.writer.flush_due():
                    self.xdmf.flush()
                self.writer.heartbeat(sim.state.time)
            except OSError as error:
                self._failure = str(error)

    def remesh(self, sim, event):
        if self.writer is not None:
            self.writer.write_remesh(sim.state.remesh_events)

    def output(self, sim, frame):
        if frame is not None:
            self.last_output = (float(sim.state.time), float(frame["energy/total"]))

        def write():
            # Each file checks the free space before it commits a batch; the last output commits
            # both files here, where a failure is reported (finish only sets the status).
            self.writer.write_output(sim.state.time, frame)
            self.xdmf.write(sim.state.time, frame["tether/position_orbital"],
                            {"material_coordinate": frame["tether/material_coordinate"],
                             "velocity": frame["tether/velocity_inertial"],
                             "node_kind": sim.state.nodes.kind.astype(np.int32)},
                            {"tension": frame["tether/element_tension"], "strain": frame["tether/element_strain"]})
            self.writer.write_steps(self.statistics.take())
            if sim.at_end():
                self.xdmf.flush()
                self.writer.flush()
        self._on_rank0(sim, write)

    def finish(self, sim, result):
        if self.checkpoints is not None:
            # The last checkpoint before the status: a run killed between the two is finished
            # by --restart (collective).
            self.checkpoints.finish(sim, result)
        if self.writer is None:
            return
        state = sim.state
        writer, self.writer = self.writer, None
        try:
            attributes = dict(status=result.status, wall_time=result.wall_time, steps=state.steps,
                              remesh_events=len(state.remesh_events), reason=result.reason)
            if self._failure is None:
                self.xdmf.flush()
                writer.write_steps(self.statistics.take())
                writer.write_remesh(state.remesh_events)
                writer.set(**attributes, warnings=json.dumps(result.warnings))
            else:                    # no new rows after a failed write: only the status, if it fits
                from .io.results import check_free_space
                # (a margin, not the attributes' few kB: another process, a sweep's other member,
                # may be writing to the same disk; HDF5 that meets a full disk may crash on close)
                check_free_space(writer.path, 0, "")
                if writer.file is not None:
                    for key, value in attributes.items():
                        writer.file.attrs[key] = value
                    writer.file.flush()
        except (OSError, RuntimeError):   # h5py reports some I/O failures as RuntimeError
            pass          # the disk is full or failing: what was committed stays, and was said
        finally:
            try:
                if writer.file is not None:
                    writer.file.close()
            except Exception:
                pass
            try:
                self.xdmf.close(commit=self._failure is None)     # nothing new after a failed write
            except (OSError, RuntimeError):
                pass


class Checkpoints(Hook):
    """Writes the run state to ``directory/checkpoint.h5`` after the first step (so that a run
    that meets a full disk or a kill at any later time can be continued), every ``seconds`` of
    wall time (after the step's outputs, with ``files`` flushed first so that ``result.h5`` holds
    every output the checkpoint counts), at the end of a completed run (before ``result.h5``'s
    status is set: a run killed in between is finished by ``--restart``), and when the run is
    interrupted between steps.  Not after a failed step: the last checkpoint before it stays."""

    def __init__(self, directory, files: OutputFiles, seconds=60.0):
        self.directory = Path(directory)
        self.files = files
        self.seconds = seconds
        self._last = wallclock.perf_counter()
        self._written = False
        self._finished = False
        files.checkpoints = self

    def start(self, sim):
        self._last = wallclock.perf_counter()

    def after_step(self, sim):
        if not self._written or wallclock.perf_counter() - self._last > self.seconds:
            self.write(sim)

    def write(self, sim):
        from .io.checkpoint import write_checkpoint
        self.files.flush(sim)
        state = sim.run_state()                       # collective: every rank gathers

        def write():
            attributes = run_provenance(sim)
            attributes["energy"] = float(sum(sim.diagnostics.energies(state.state)))
            attributes["last_output_time"], attributes["last_output_energy"] = self.files.last_output
            write_checkpoint(self.directory, state, attributes)
        self.files._on_rank0(sim, write)
        self._last = wallclock.perf_counter()
        self._written = True

    def finish(self, sim, result):
        if self._finished:
            return
        self._finished = True
        if self.files._failure is None and (
                result.status == "completed" or (result.status == "interrupted" and not sim.in_step)):
            self.write(sim)


def run_provenance(sim) -> dict:
    """:func:`provenance` of a run with its identity: ``run_id`` (a new one for a new run, the
    checkpoint's for a restart) and ``command_options``, the PETSc options of the command line
    and of the Python call (``options=``), which a restart applies again (JSON)."""
    import uuid
    if getattr(sim, "run_id", None) is None:
        sim.run_id = uuid.uuid4().hex
    if getattr(sim, "command_options", None) is None:
        # Between set-ups the database holds the command line's options only (the scene's and
        # the defaults are inserted for a set-up and removed after it).
        from .options import command_line
        options = command_line()        # not other runs' prefixed options (tts<N>_*)
        options.update({k.lstrip("-"): ("" if v is True else str(v)) for k, v in sim.run_options.items()})
        if "tts_kernels" in sim.options:
            options.setdefault("tts_kernels", sim.options["tts_kernels"])
        sim.command_options = options
    out = sim.provenance()
    out["run_id"] = sim.run_id
    out["command_options"] = json.dumps(sim.command_options, sort_keys=True)
    return out


def provenance(scene, options, version, git_revision, mpi_size) -> dict:
    """Root attributes shared by ``result.h5`` and ``tether.h5``."""
    # (a file name that is not UTF-8 reaches Python with surrogates, which HDF5 cannot store)
    source = str(scene.source).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    return {"scene": json.dumps(scene.to_dict()), "petsc_options": json.dumps(options),
            "version": version, "git_revision": git_revision, "mpi_size": mpi_size,
            "source": source}
