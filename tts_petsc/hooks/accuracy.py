"""The run's own judgement of its answer: :class:`AccuracyWatch` warns when its figures say the
answer is poor (steps too long for the libration or a taut segment, an unresolved whirl, an
undamped speed jump, unsolved steps, the energy balance)."""
from __future__ import annotations

import numpy as np

from ..layout import CLIMBER
from ..physics.profiles import climber_path, jump_in_step, velocity_jumps
from ..physics.vectors import cross
from .base import Hook
from .energy import visible_energy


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
    * a step that ``-snes_type ksponly`` did not solve (its record's ``unsolved``,
      :class:`tts_petsc.stepping.StepRecord`): its one linear solve left a residual above
      :data:`tts_petsc.stepping.UNSOLVED_FACTOR` times the SNES tolerance and above
      :data:`tts_petsc.stepping.UNSOLVED_FRACTION` of the residual it started from.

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

    def warn(self, view, kind, text):
        if kind in self._said:
            return
        self._said.add(kind)
        self.warnings.append(text)
        view.print(f"tts-petsc: warning: {text}")

    def start(self, view):
        scene = view.scene
        self._time_start = view.time
        if view.orbiting:
            self._period = 2.0 * np.pi / (np.sqrt(3.0) * view.omega)
            self._what = "the in-plane libration period 2 pi / (sqrt(3) omega)"
        else:
            self._period = 2.0 * np.pi * np.sqrt(scene.tether.length / max(scene.gravity.g, 1e-30))
            self._what = "the pendulum period 2 pi sqrt(L / g)"
        limit = self._period / self.LIBRATION_STEPS
        if not view.error_controlled and scene.time.dt > limit:
            self.warn(view, "libration", f"time.dt = {scene.time.dt:g} s is above 1/{self.LIBRATION_STEPS} of "
                      f"{self._what} = {self._period:.4g} s: the implicit steps damp and slow the libration; "
                      f"time.dt <= {limit:.3g} s resolves it")
        self._undamped_jump(view)

    def _undamped_jump(self, view):
        """The theta-method warning (class doc)."""
        integrator = view.integrator
        if view.error_controlled or integrator.name not in ("theta", "cn"):
            return
        theta = integrator.theta
        if theta >= self.THETA_DAMPED:
            return
        t, end = view.time, view.scene.time.end
        for j, climber in enumerate(view.scene.climbers):
            for tj, dv, side in velocity_jumps(climber):
                if jump_in_step(tj, side, t, end):
                    what = "starts" if side == "right" else "stops"
                    method = "implicit midpoint" if integrator.name == "theta" and not integrator.endpoint \
                        else "the theta method" if integrator.name == "theta" else "Crank-Nicolson"
                    self.warn(view, "jump", f"climber {j} {what} abruptly at t = {tj:g} s ({abs(dv):g} m/s, the "
                              f"constant profile) and {method} (theta = {theta:g}) does not damp what the "
                              f"jump leaves in the material rates and drive forces: the energy balance and "
                              f"the drive work after it are wrong at every time.dt; use BDF2 (-ts_type bdf "
                              f"-ts_bdf_order 2, which takes the jump's step by backward Euler), "
                              f"error-controlled steps (time.tolerance, e.g. 1e-3), or the start-stop profile")
                    return

    def step(self, view):
        unsolved = view.step.unsolved
        if unsolved is not None and "unsolved" not in self._said:
            t, residual, start, tolerance = unsolved
            self.warn(view, "unsolved", f"-snes_type ksponly: the step ending at t = {t:g} s is not solved: the "
                      f"residual after its one linear solve is {residual:.3g}, {residual / start:.2g} times the "
                      f"{start:.3g} it started from and {residual / tolerance:.2g} times the tolerance "
                      f"max(snes_atol, snes_rtol |F0|) = {tolerance:.3g} (the equations are far from linear "
                      f"over the step: a speed jump, a slack or taut change); the answer is not the model's: "
                      f"use Newton (-snes_type newtonls, the default), which iterates to the tolerance")
        if not view.error_controlled:
            return
        self._longest = max(self._longest, view.step.length)
        limit = self._period / self.LIBRATION_STEPS
        if view.step.length > limit:
            self.warn(view, "libration", f"at t = {view.time:g} s a step of {view.step.length:.4g} s is above "
                      f"1/{self.LIBRATION_STEPS} of {self._what} = {self._period:.4g} s: the implicit steps "
                      f"damp and slow the libration; time.dt_max <= {limit:.3g} s resolves it")

    def output(self, view, rows):
        if view.error_controlled:
            step, self._longest = self._longest, 0.0
        else:
            step = view.scene.time.dt
        if rows is None:
            return
        self._whirl(view, rows, step)
        tension = rows["tether/element_tension"]
        taut = tension > 0.0
        # (rigid pieces have no waves; explicit steps follow them)
        if view.scene.tether.model == "elastic" and view.scene.tether.mass_model == "consistent" and taut.any():
            lengths = np.diff(rows["tether/material_coordinate"])
            mu_l = view.scene.tether.linear_density
            periods = 2.0 * lengths[taut] * np.sqrt(mu_l / tension[taut])
            k = int(np.argmin(periods))
            if step > 0.5 * periods[k]:
                what = f"2 time.dt = {2 * step:g} s" if not view.error_controlled else \
                    f"twice the longest step since the last output, {2 * step:.3g} s"
                why = "" if not view.error_controlled else \
                    " (the error estimate found its amplitude within time.tolerance; a smaller one follows it)"
                self.warn(view, "transverse", f"at t = {view.time:g} s the shortest taut segment "
                          f"({lengths[taut][k]:.4g} m at {tension[taut][k]:.4g} N) oscillates with a period of "
                          f"{periods[k]:.3g} s, under {what}: the implicit "
                          f"steps damp that oscillation instead of following it{why}")
        if view.prescribed_body_moves or view.energy_initial is None:
            return
        residual = abs(rows["energy/total"] - view.energy_initial - rows["energy/drive_work"])
        if self._strain_initial is None:
            self._strain_initial = float(rows["energy/strain"])
            if view.outputs > 0:                    # a restart: judged before it
                self._scale = residual / self.ENERGY_FRACTION
        self._scale = max(self._scale, visible_energy(view, rows, self._strain_initial))
        if residual > self._residual[0]:
            self._residual = (residual, view.time, 1e-12 * abs(rows["energy/total"]))

    def _fixed_step_hint(self, view):
        """What to do about a fixed-step run's energy balance: the speed jumps the run crossed (an
        abrupt start or stop excites oscillations of the short segments that a step of time.dt
        damps instead of following), error-controlled steps, a smaller time.dt, BDF2."""
        start, end = self._time_start, view.time
        jumps = sorted(tj for c in view.scene.climbers for tj, _, _ in velocity_jumps(c) if start <= tj < end)
        where = ""
        if jumps:
            listed = ", ".join(f"{tj:g}" for tj in jumps[:3]) + (" ..." if len(jumps) > 3 else "")
            where = (f" (the abrupt speed change at t = {listed} s excites oscillations that steps of "
                     f"time.dt = {view.scene.time.dt:g} s damp instead of following)")
        remedies = ["error-controlled steps (time.tolerance, e.g. 1e-3)", "a smaller time.dt"]
        if view.integrator.name != "bdf":
            remedies.append("-ts_type bdf -ts_bdf_order 2")
        return (f"the integrator dissipates or the steps are too long{where}; "
                f"{', '.join(remedies[:-1])} or {remedies[-1]} reduce it")

    def _whirl(self, view, rows, step):
        """The whirl warning (class doc), for each moving climber whose node ahead is a satellite,
        against steps of ``step`` s.  h = |d x v| with d, v the climber's inertial position and
        velocity relative to the satellite; m the reduced mass (the climber's own with a ``fixed``
        satellite)."""
        if "whirl" in self._said or not view.scene.climbers:
            return
        nodes, scene, t = view.nodes, view.scene, view.time
        X, V = rows["tether/position_inertial"], rows["tether/velocity_inertial"]
        tension = rows["tether/element_tension"]
        mass = view.node_mass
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
                self.warn(view, "whirl", f"at t = {t:g} s climber {nodes.climber[i]} whirls about the {which} "
                          f"satellite, {r:.4g} m from it at {h / r:.3g} m/s across the line (centripetal force "
                          f"{centripetal:.3g} N of the {T:.3g} N tension): reeled in to its path's end "
                          f"{r_end:.3g} m from it with its angular momentum about it (h = {h:.4g} m^2/s, kept by a "
                          f"central force) it would turn at {h / r_end:.3g} m/s under {m * h ** 2 / r_end ** 3:.3g} N, "
                          f"a revolution in {period:.3g} s, which no time.dt follows; end the path farther from "
                          f"the satellite or move the climber slower")
                return

    def finish(self, view, result):
        residual, time, floor = self._residual
        if residual > max(self.ENERGY_FRACTION * self._scale, floor):
            hint = ("the unresolved whirl warned about above; a smaller time.dt makes the drive work larger, "
                    "not the balance better") if "whirl" in self._said else (
                    "the theta method's undamped speed jump warned about above" if "jump" in self._said else
                    "the unsolved steps warned about above" if "unsolved" in self._said else
                    "the integrator dissipates or the steps are too long; a smaller time.tolerance reduces it"
                    if view.error_controlled else
                    self._fixed_step_hint(view))
            self.warn(view, "energy", f"the energy balance is off by up to {residual:.3g} J (at t = {time:g} s), "
                      f"over {100 * self.ENERGY_FRACTION:g} % of the energy that moves ({self._scale:.3g} J: "
                      f"the largest drive work, kinetic energy relative to the orbiting frame and strain "
                      f"energy change): {hint}")
        result.warnings = list(self.warnings)

