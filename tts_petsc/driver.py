"""The time loop: build the discretisation, step it with PETSc TS, call the hooks, remesh
between steps, and return a :class:`~tts_petsc.result.Result` with a status.

:meth:`Simulation.run` reads as the algorithm::

    start hooks, first output
    until the end time:
        one time step                     (TS, SNES Newton, KSP)
        step hooks                        (solver statistics, drive work, progress, remesh plan)
        output hooks if an output is due  (series, energy balance, files, user hooks)
        divide or merge if one is planned (rebuild mesh, problem and TS from the run state)
    finish hooks

Everything the loop carries from one step to the next is in :attr:`Simulation.state`, a
:class:`~tts_petsc.run_state.RunState`; the discretisation (mesh, problem, vectors, TS) is
rebuilt from it after a remesh.
"""
from __future__ import annotations

import json
import math
import subprocess
import time as wallclock
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from . import __version__
from . import monitors
from .assembly import TetherProblem
from .adaptive import StepPlanner, dt_max_of, local_tolerance
from .diagnostics import Diagnostics
from .io.results import OutputError
from .initial import CircularMotion, build_nodes, initial_state, node_masses
from .layout import CLIMBER, LAMBDA_DOF, P_DOF, W_DOF, X_DOFS, NodeList
from .mesh import TetherMesh
from .physics.frame import RotatingFrame
from .physics.gravity import field_for, model_for
from .result import Result
from .run_state import RunState, output_due
from .scene import SceneError
from .solver import (adaptive_defaults, bdf_order, create_ts, effective_options, error_tolerance_vector,
                     remove_options, set_always_accept, set_bdf_order)


#: Halvings of a time step whose Newton solve fails before the run gives up (dt / 1024).
MAX_HALVINGS = 10

#: A nonlinear solve left its residual unsolved when it is above UNSOLVED_FACTOR times the
#: SNES's tolerance max(snes_atol, snes_rtol |F0|) (|F0| the residual it started from) and above
#: UNSOLVED_FRACTION of |F0| (less than 90 % of it removed): a Newton solve "converged" by step
#: size so is a failed step, a -snes_type ksponly step so is warned about.  Measured: Newton's
#: legitimate step-size convergences stop within 40,000 times the tolerance (a snapping tether,
#: at its residual's floor) having removed all but 2.4e-5 of |F0|; a preconditioner that does
#: not solve (-pc_type mg -ksp_type gmres) leaves |F0| whole, ksponly across a jump or a snap
#: up to 11 |F0|.
UNSOLVED_FACTOR = 1e3
UNSOLVED_FRACTION = 0.1
#: Preconditioners that solve the Newton system directly (with -ksp_type preonly; also through
#: -pc_type redundant, the parallel default, with -redundant_pc_type one of them): a Newton solve
#: through them that stops by step size is at its floor (a climber whirling 1 m from a satellite
#: stops at 0.73 of its starting residual), not stalled by the linear solver; it is accepted, as
#: before, and the energy balance judges the run.
DIRECT_PCS = ("lu", "cholesky")


class SolverError(RuntimeError):
    """A nonlinear or time-step solve failed; the message gives the time, the reasons, a hint."""


def git_revision():
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _reason_name(enum, value):
    names = [k for k, v in vars(enum).items() if not k.startswith("_") and v == value and k != "ITERATING"]
    return names[0] if names else str(value)


def element_kernels(requested=None):
    """The element kernels: the compiled (numba) ones, the only kind; ``-tts_kernels compiled``
    is accepted (the provenance records it), anything else is refused.  Under
    ``NUMBA_DISABLE_JIT`` the same functions run as Python (correct, far slower), with a
    note; numba's cache note (:data:`tts_petsc.physics.kernels.jit.CACHE_NOTE`) is printed once,
    on rank 0."""
    from .solver import OptionsError
    name = requested or PETSc.Options().getString("tts_kernels", "compiled")
    if name != "compiled":
        raise OptionsError(f"-tts_kernels {name}: the only element kernels are 'compiled' (numba); the numpy "
                           f"version is the tests' oracle (tests/oracle), not a run mode: drop the option",
                           key="tts_kernels")
    import numba
    if numba.config.DISABLE_JIT:
        _note_once("disable_jit", "tts-petsc: note: NUMBA_DISABLE_JIT is set: the compiled kernels run as Python "
                                  "(correct, far slower: for debugging)")
    from . import compiled_assembly  # noqa: F401  (the kernel modules find their cache now)
    from .physics.kernels import jit
    if jit.CACHE_NOTE:
        _note_once("cache", jit.CACHE_NOTE)
    return name


_NOTES_PRINTED = set()


def _note_once(key, text):
    """Print a note on rank 0, once in a process (a sweep or a remesh builds several problems)."""
    if key not in _NOTES_PRINTED:
        _NOTES_PRINTED.add(key)
        PETSc.Sys.Print(text)


class Simulation:
    """One scene: set-up, stepping, hooks; the discretisation is rebuilt when the mesh is
    divided or merged (``[remesh]``).

    Parameters
    ----------
    scene : Scene
    comm : PETSc communicator (default ``PETSc.COMM_WORLD``)
    options : dict, optional
        PETSc options (names without the dash) for this run only: they win over the scene's
        ``[petsc]`` table and the command line while this run's solvers are configured.
    run_state : RunState, optional
        Continue from this state (a checkpoint) instead of the scene's initial state.
    """

    #: The DAE's callbacks (the tests' oracle substitutes its own numpy class).
    problem_class = TetherProblem

    def __init__(self, scene, comm=None, options=None, run_state=None):
        self.scene = scene
        self.comm = PETSc.COMM_WORLD if comm is None else comm
        self.run_options = dict(options or {})
        self.gravity = model_for(scene.gravity.model)
        self.field = field_for(scene.gravity, scene.orbit)
        self.kernels = element_kernels(self.run_options.pop("tts_kernels", None))
        self._check_memory(scene.tether.elements if run_state is None else run_state.nodes.count - 1)
        if run_state is None:
            nodes = build_nodes(scene)
            full, _, prescribed, omega, _ = initial_state(scene, nodes)
            names = {0: "main", nodes.count - 1: "sub"}
            run_state = RunState(time=0.0, nodes=nodes, state=full, omega=omega,
                                 prescribed_start={names[k]: m.X0 for k, m in prescribed.items()})
        self.state = run_state
        self.frame = RotatingFrame(self.gravity.frame_origin(scene.orbit), run_state.omega)
        self.pending_remesh = None
        self.last_dt = 0.0
        #: the accepted sub-steps of the last step: (start s, end s, :meth:`climber_drive` at the
        #: end), one unless a failed Newton solve made the step retry shorter
        self.substeps = []
        from .physics.profiles import velocity_jumps
        #: (time s, side) of every climber's speed jump (constant-speed starts and arrivals)
        self._speed_jumps = [(tj, side) for c in scene.climbers for tj, _, side in velocity_jumps(c)]
        self.in_step = False            #: a step is being computed (the state is not consistent)
        self.stop_requested = False     #: set (e.g. by a signal handler) to stop after this step
        self.ts = None
        self._build(run_state.nodes, run_state.state, run_state.time)
        self.adaptive = scene.time.tolerance is not None     #: error-controlled steps
        self.planner = None
        if self.adaptive:
            self.planner = StepPlanner(scene, dt_max_of(self.options, scene))

    def _check_memory(self, elements):
        """Refuse (SceneError, on every rank) a run that will not fit under the memory limits
        of any rank (the machine's, the cgroup's, the process's ``ulimit``), before anything is
        allocated (:mod:`tts_petsc.memory`)."""
        from . import memory
        mpi = self.comm.tompi4py()
        on_node = memory.ranks_on_this_node(mpi)
        try:
            available = memory.environment_override()
        except ValueError as error:
            reason = str(error)
        else:
            reason = memory.refusal(elements, self.kernels, self.comm.size, on_node, available)
        if self.comm.size > 1:
            # Each rank has its own resource limits (and maybe its own machine): the first
            # rank's refusal, in rank order, is everyone's.
            reason = next((r for r in mpi.allgather(reason) if r is not None), None)
        if reason is not None:
            raise SceneError(reason)

    # -- the discretisation --------------------------------------------------------------------
    def _prescribed(self, nodes):
        """Prescribed motions by node id (a body's node id changes when nodes are inserted)."""
        motions = {}
        for name, X0 in self.state.prescribed_start.items():
            motions[0 if name == "main" else nodes.count - 1] = CircularMotion(X0, self.state.omega)
        return motions

    def _build(self, nodes, full, t):
        """Mesh, problem, diagnostics, state vectors and TS for a node list and an absolute state
        (n_nodes, 9) at time t."""
        scene, comm = self.scene, self.comm
        nodes = NodeList(material=full[:, P_DOF].copy(), kind=nodes.kind, climber=nodes.climber)
        self.state.nodes = nodes
        mass = node_masses(scene, nodes)
        prescribed = self._prescribed(nodes)
        # Each node's reference position is its rotating-frame position now; the state holds the
        # (small) displacement from it (see TetherProblem).
        rotating = self.frame.from_inertial(t, full)
        self.reference = rotating[:, X_DOFS].copy()
        rotating[:, X_DOFS] = 0.0
        self.mesh = TetherMesh(nodes, comm)
        self.problem = self.problem_class(scene, self.mesh, self.field, mass, prescribed, self.frame, self.reference)
        self.diagnostics = Diagnostics(scene, nodes, mass, self.field, prescribed)
        self.U = self.mesh.create_global_vector()
        self.mesh.scatter(rotating, self.U)
        # Consistent multipliers in U (one linear solve); the TS computes its own rates.
        self.problem.consistent_initial_rates(t, self.U).destroy()
        self.options, inserted = effective_options(scene.petsc_options(), comm, self.run_options,
                                                   adaptive_defaults(scene.time))
        self.options["tts_kernels"] = self.kernels          # provenance: which kernels ran
        try:
            self.ts = create_ts(self.problem, self.mesh, scene, comm)
        finally:
            remove_options(inserted)
        if scene.time.tolerance is not None:
            self._atol = error_tolerance_vector(self.ts, self.mesh, prescribed)
            self._atol_unit = self._atol.getArray(readonly=True).copy()
        self.ts.setTime(t)
        self.ts.setSolution(self.U)
        self.ts.setErrorIfStepFails(False)
        self._last_good = self.U.duplicate()
        owned = self.mesh.owned_nodes
        self._owned_climber_rows = np.flatnonzero(nodes.kind[owned] == CLIMBER)
        self._owned_climber_numbers = nodes.climber[owned][self._owned_climber_rows]

    # -- views of the state ----------------------------------------------------------------------
    def rotating_state(self):
        """Node-ordered state on every rank, positions relative to the frame's origin (rotating
        axes), velocities relative to the rotating frame."""
        out = self.mesh.gather(self.U)
        out[:, X_DOFS] += self.reference
        return out

    def absolute_state(self):
        """Node-ordered absolute (inertial) state on every rank (collective)."""
        return self.frame.to_inertial(self.state.time, self.rotating_state())

    def run_state(self) -> RunState:
        """The run state with its ``state`` array gathered now (collective)."""
        self.state.state = self.absolute_state()
        return self.state

    def climber_drive(self):
        """(q, 2) array: drive force lambda_j (N) and material rate w_j (m/s) of each climber,
        by climber number, on every rank."""
        out = np.zeros((len(self.scene.climbers), 2))
        arr = self.U.getArray(readonly=True).reshape(-1, 9)[self._owned_climber_rows]
        out[self._owned_climber_numbers] = arr[:, [LAMBDA_DOF, W_DOF]]
        if self.comm.size > 1:
            from mpi4py import MPI
            self.comm.tompi4py().Allreduce(MPI.IN_PLACE, out)
        return out

    def output_frame(self):
        """The diagnostics of README "Outputs" now, on rank 0 (None on other ranks)."""
        displaced = self.mesh.gather(self.U, root_only=True)
        if self.comm.rank != 0:
            return None
        t = self.state.time
        rotating = displaced.copy()
        rotating[:, X_DOFS] += self.reference
        full = self.frame.to_inertial(t, rotating)
        frame = self.diagnostics.frame(full, displaced, self.reference)
        frame["energy/drive_work"] = self.state.drive_work
        return frame

    def provenance(self) -> dict:
        return monitors.provenance(self.scene, self.options, __version__, git_revision(), self.comm.size)

    def prescribed_body_moves(self):
        """A ``fixed`` body on a circular orbit: its constraint does work (energy balance moot)."""
        return bool(self.state.prescribed_start) and self.gravity.orbiting

    def print(self, text):
        PETSc.Sys.Print(text, comm=self.comm)

    # -- the algorithm ---------------------------------------------------------------------------------
    def at_end(self) -> bool:
        return self.state.time >= self.scene.time.end - 1e-9 * self.scene.time.dt

    def output_due(self) -> bool:
        # Adaptive steps end on the output times to the last bit, and may be far shorter than dt.
        slack = 1e-7 * self.scene.time.dt if self.adaptive else self.scene.time.dt
        return output_due(self.state.time, self.state.next_output, slack) or self.at_end()

    def step(self):
        """One time step: of ``time.dt`` (:meth:`fixed_step`), or error-controlled with
        ``time.tolerance`` (:meth:`adaptive_step`); raises :class:`SolverError` if it fails."""
        if self.adaptive:
            self.adaptive_step()
        else:
            self.fixed_step()

    def fixed_step(self):
        """One time step of ``time.dt`` (shorter only before ``time.end``); raises
        :class:`SolverError` if it fails.

        A sub-step whose Newton solve fails is rejected and retried at half the length, up to
        :data:`MAX_HALVINGS` times, until the step is complete (slack/snap events, where the
        tension law's kink defeats Newton); the next step starts again at ``time.dt``.  A multistep
        method (BDF2) restarts its history at a rejected sub-step (one first-order step)."""
        ts = self.ts
        self._prepare_checks()
        t0 = ts.getTime()
        dt = self.scene.time.dt
        target = self.step_end(t0)
        self.U.copy(self._last_good)
        t, halvings = t0, 0
        self.substeps = []
        one_step = self._multistep_across_jump(t0, target)
        if one_step:
            ts.setType("beuler")
        self.in_step = True
        while t < target - 1e-9 * dt:
            h = min(dt / 2 ** halvings, target - t)
            if target - (t + h) < 1e-9 * dt:
                h = target - t                     # land on the step grid exactly
            ts.setTimeStep(h)
            try:
                ts.step()
            except PETSc.Error as error:
                raise SolverError(f"PETSc error at t = {t:.6g} s: {error}") from error
            stalled = self._stalled()
            if ts.getConvergedReason() < 0 or stalled:
                snes = ts.getSNES()
                if halvings == MAX_HALVINGS:
                    raise self._step_failure(t, h, f" after {snes.getIterationNumber()} Newton iterations, "
                                                   f"also at dt = {h:.3g} s ({MAX_HALVINGS} halvings); try a "
                                                   f"smaller time.dt, -snes_max_it 50, or -snes_monitor to see "
                                                   f"the residuals")
                ts.setConvergedReason(PETSc.TS.ConvergedReason.ITERATING)
                self._last_good.copy(self.U)           # reject: back to the last accepted state
                ts.setTime(t)
                ts.restartStep()                       # a multistep history may hold the failed try
                halvings += 1
                self.state.step_retries += 1
                continue
            self._check_ksponly()
            start, t = t, ts.getTime()
            if t >= target - 1e-9 * dt and t != target:
                t = target                         # t + h may miss the grid by an ulp
                ts.setTime(t)
            self.substeps.append((start, t, self.climber_drive() if self.scene.climbers else None))
            self.U.copy(self._last_good)
        self.in_step = False
        if one_step:
            ts.setType(one_step)            # a fresh history: the next step restarts after the jump
        ts.setTimeStep(dt)
        norm = self.U.norm()
        if not np.isfinite(norm):
            # A solver that does not test its own convergence (-snes_type ksponly) can accept a
            # step whose state is NaN; no output may carry it.
            raise SolverError(f"time step from t = {t0:.6g} s gave a state that is not finite (norm {norm}); "
                              f"the step diverged without the solver noticing: use Newton "
                              f"(-snes_type newtonls, the default) or a smaller time.dt")
        self.state.time = ts.getTime()
        self.last_dt = self.state.time - t0
        ts.monitor(ts.getStepNumber(), self.state.time, self.U)

    def step_end(self, t0):
        """Where a fixed step from t0 (s) ends: the next point k dt of the step grid, a product
        of integers and dt (a sum of steps would drift: 196,000 steps of 0.05 s add up to
        9799.999999997637 s), on the output time k' ``time.output`` to the last bit when it is
        that one, and on ``time.end`` at the last step (shorter when time.end is not a multiple
        of dt; a remainder below 1e-6 dt joins the step before instead of making a sliver step).
        t0 is on the grid (a time this method returned, or 0): its index is round(t0 / dt), so a
        run continued from a checkpoint goes on on the same grid."""
        time = self.scene.time
        dt = time.dt
        target = (round(t0 / dt) + 1) * dt
        if abs(target - self.state.next_output) <= 1e-9 * dt:
            target = self.state.next_output
        if target >= time.end - 1e-6 * dt:
            target = time.end
        return target

    def on_stop(self, t, slack):
        """t (s), or the output time or time.end it is within ``slack`` s of (an adaptive step
        lands on its stop to an ulp or so, on either side: the output is written at the stop's
        time exactly)."""
        for stop in (self.state.next_output, self.scene.time.end):
            if abs(t - stop) <= slack:
                return stop
        return t

    def _step_failure(self, t, h, detail) -> SolverError:
        """The error of a step from t (s) that cannot be completed: the TS and SNES reasons by
        name, then ``detail`` (what was tried, and a hint); for a Newton solve that stalled
        (:meth:`_stalled`) what it left at the last try (a step of h s), and what to change."""
        ts = self.ts
        snes = ts.getSNES()
        if self._stall is not None:
            residual, start, tolerance = self._stall
            ksp = snes.getKSP()
            return SolverError(
                f"time step from t = {t:.6g} s failed: Newton stopped by step size (SNES CONVERGED_SNORM_RELATIVE, "
                f"its updates below -snes_stol) with the residual at {residual:.3g}, {residual / start:.2g} times "
                f"the {start:.3g} it started from and {residual / tolerance:.2g} times its tolerance "
                f"max(snes_atol, snes_rtol |F0|) = {tolerance:.3g}, also at dt = {h:.3g} s "
                f"({MAX_HALVINGS} halvings): the linear solves (KSP {ksp.getType()}, PC {ksp.getPC().getType()}) "
                f"do not solve the Newton systems; use the default direct solve (no -ksp_type / -pc_type), "
                f"or see -ksp_converged_reason -snes_monitor")
        return SolverError(f"time step from t = {t:.6g} s failed: TS "
                           f"{_reason_name(PETSc.TS.ConvergedReason, ts.getConvergedReason())}, SNES "
                           f"{_reason_name(PETSc.SNES.ConvergedReason, snes.getConvergedReason())}{detail}")

    #: the first step that -snes_type ksponly did not solve: (end time s, residual, residual it
    #: started from, SNES tolerance), or None (warned by monitors.AccuracyWatch)
    unsolved = None
    _stall = None           # (residual, starting residual, tolerance) of the last stalled Newton solve
    _checks_for = None      # the TS the checks below are set up on

    def _prepare_checks(self):
        """Set the SNES of a new TS up for :meth:`_stalled` (its residual history, kept by
        PETSc at each iteration) and, with ``-snes_type ksponly``, :meth:`_check_ksponly` (a
        monitor: PETSc's ksponly then computes the residual after its linear solve, the one
        function evaluation a step this check costs)."""
        ts = self.ts
        if self._checks_for is ts:
            return
        self._checks_for = ts
        snes = ts.getSNES()
        snes.setConvergenceHistory(length=snes.getTolerances()[3] + 2, reset=True)
        self._ksponly = snes.getType() == PETSc.SNES.Type.KSPONLY
        if self._ksponly:
            self._ksponly_norms = [0.0, 0.0]

            def monitor(snes, iteration, norm):
                self._ksponly_norms[min(iteration, 1)] = norm
            snes.setMonitor(monitor)

    def _unsolved(self, residual, start):
        """The SNES tolerance if ``residual`` after a solve that started from ``start`` counts
        as unsolved (:data:`UNSOLVED_FACTOR`, :data:`UNSOLVED_FRACTION`), else None."""
        rtol, atol = self.ts.getSNES().getTolerances()[:2]
        tolerance = max(atol, rtol * start)
        if residual > UNSOLVED_FACTOR * tolerance and residual > UNSOLVED_FRACTION * start:
            return tolerance
        return None

    def _stalled(self) -> bool:
        """Did the last step's Newton solve "converge" by step size with its residual unsolved
        (:data:`UNSOLVED_FACTOR`)?  PETSc tests the residual (atol, rtol) before the step size
        (stol), so such a solve never met the residual tolerance; one whose updates are zero
        (a preconditioner that does not solve) ends with the residual it started from.  Such a
        step is failed: rejected and retried shorter, as when Newton diverges.  Not with a direct
        solve (:data:`DIRECT_PCS`).  Costs one reason query a step (the norms are PETSc's own)."""
        snes = self.ts.getSNES()
        self._stall = None
        if snes.getConvergedReason() != PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE:
            return False
        ksp = snes.getKSP()
        pc = ksp.getPC().getType()
        if pc == "redundant":          # the parallel default: LU of the whole matrix on every rank
            pc = str(self.options.get("redundant_pc_type", "lu"))
        if ksp.getType() == PETSc.KSP.Type.PREONLY and pc in DIRECT_PCS:
            return False               # a direct solve: Newton at its floor on an ill-conditioned step
        history = snes.getConvergenceHistory()[0]
        if len(history) == 0:
            return False
        residual, start = snes.getFunctionNorm(), float(history[0])
        tolerance = self._unsolved(residual, start)
        if tolerance is None:
            return False
        self._stall = (residual, start, tolerance)
        return True

    def _check_ksponly(self):
        """With -snes_type ksponly: record the first step whose one linear solve left the residual
        unsolved (:attr:`unsolved`)."""
        if not self._ksponly or self.unsolved is not None:
            return
        start, residual = self._ksponly_norms
        tolerance = self._unsolved(residual, start)
        if tolerance is not None:
            self.unsolved = (self.ts.getTime(), residual, start, tolerance)

    def _multistep_across_jump(self, t0, t1):
        """The TS type to return to ("bdf") if the step from t0 to t1 holds a climber's speed jump
        and the integrator is BDF2, else None.  BDF2 differentiates across the jump (its history
        holds the state before it): the energy right after the jump is off by a fixed fraction of
        the impulse's work, decaying by ~3x a step, at any dt.  That step is taken by backward
        Euler (one step: the impulse's work closes to O(h)) and BDF2 restarts after it."""
        if not self._speed_jumps:
            return None
        if self.ts.getType() != "bdf" or str(self.options.get("ts_bdf_order", "2")) == "1":
            return None
        from .physics.profiles import jump_in_step
        if any(jump_in_step(tj, side, t0, t1) for tj, side in self._speed_jumps):
            return "bdf"
        return None

    def local_tolerance(self, h):
        """The local error a step of length h (s) may make in a node position, m
        (:func:`tts_petsc.adaptive.local_tolerance`)."""
        return local_tolerance(self.scene.time, h)

    def adaptive_step(self):
        """One error-controlled step (``time.tolerance``): PETSc's TSAdapt chooses its length
        from TSBDF's local error estimate of the node positions, accepting or rejecting it inside
        ``TSStep`` (a failed Newton solve is a rejection too); the :class:`~tts_petsc.adaptive.
        StepPlanner` cuts it to end on the next output time, climber breakpoint or ``time.end``,
        and makes a speed jump's step backward Euler, accepted whatever its estimate, with the BDF
        history restarted after it.  A step that PETSc rejects -ts_max_reject times is retried
        from its start at half the length, up to :data:`MAX_HALVINGS` times; raises
        :class:`SolverError` then."""
        ts, state = self.ts, self.state
        self._prepare_checks()
        t0 = ts.getTime()
        proposal = state.next_dt or self.scene.time.dt
        h = self.planner.length(t0, proposal, state.next_output)
        self.U.copy(self._last_good)
        rejections, failures = ts.getStepRejections(), ts.getSNESFailures()
        self.in_step = True
        for halvings in range(MAX_HALVINGS + 1):
            jump = self.planner.jump_inside(t0, h)
            if jump:
                order = bdf_order(ts)
                set_bdf_order(ts, 1)
                set_always_accept(ts, True)
            ts.setTimeStep(h)
            self._atol.setArray(self._atol_unit * self.local_tolerance(h))
            try:
                ts.step()
            except PETSc.Error as error:
                raise SolverError(f"PETSc error at t = {t0:.6g} s: {error}") from error
            finally:
                if jump:
                    set_bdf_order(ts, order)
                    set_always_accept(ts, False)
            stalled = self._stalled()
            if ts.getConvergedReason() >= 0 and not stalled:
                self._check_ksponly()
                break
            if halvings == MAX_HALVINGS:
                raise self._step_failure(t0, h, f", also from dt = {h:.3g} s ({MAX_HALVINGS} halvings); try a larger "
                                             f"time.tolerance, -ts_max_reject 50, or -ts_adapt_monitor "
                                             f"-snes_monitor to see the steps and residuals")
            ts.setConvergedReason(PETSc.TS.ConvergedReason.ITERATING)
            self._last_good.copy(self.U)               # reject: back to the step's start
            ts.setTime(t0)
            ts.restartStep()
            h *= 0.5
            state.step_retries += 1
        self.in_step = False
        t = self.on_stop(ts.getTime(), 1e-7 * self.scene.time.dt)
        if t != ts.getTime():
            ts.setTime(t)
        norm = self.U.norm()
        if not np.isfinite(norm):
            raise SolverError(f"time step from t = {t0:.6g} s gave a state that is not finite (norm {norm}); "
                              f"the step diverged without the solver noticing: use Newton "
                              f"(-snes_type newtonls, the default) or a smaller time.tolerance")
        rejected = ts.getStepRejections() - rejections
        state.step_rejections += rejected
        state.newton_failures += ts.getSNESFailures() - failures
        taken = t - t0
        following = ts.getTimeStep()                   # the adaptor's proposal for the next step
        wanted = min(proposal, self.planner.dt_max)
        if jump:
            ts.restartStep()                           # the next estimate must not span the jump
            following = wanted
        elif taken < wanted and not rejected:
            # A step cut to end on a stop has a smaller estimate, and the adaptor grows a step by
            # at most its clip factor: go on from the proposal before the cut (PETSc's own rule
            # at its span times).
            following = max(following, wanted)
        state.next_dt = min(following, self.planner.dt_max)
        state.time = t
        self.last_dt = taken
        self.substeps = [(t0, t, self.climber_drive() if self.scene.climbers else None)]
        ts.monitor(ts.getStepNumber(), t, self.U)

    def _stop_agreed(self):
        """Did any rank get a stop request?  (Signals reach the ranks at different steps: every
        rank must stop after the same one, or one would wait for the other in a collective.)"""
        if self.comm.size == 1:
            return self.stop_requested
        return bool(self.comm.tompi4py().allreduce(int(self.stop_requested)))

    def _output(self, hooks):
        frame = self.output_frame()
        for hook in hooks:
            hook.output(self, frame)
        self.state.outputs += 1
        # The next point of the output grid k time.output after this one (a product, no
        # accumulated sums; an output at a time.end off the grid is not a grid point).
        output = self.scene.time.output
        self.state.next_output = (math.floor(self.state.time / output + 1e-9) + 1) * output

    def remesh(self, action):
        """Apply a divide or merge now and rebuild the discretisation; returns the event."""
        from . import remesh
        t = self.state.time
        full = self.absolute_state()
        before = sum(self.diagnostics.energies(full))
        nodes, new_full = remesh.apply(action, self.state.nodes, full, self.scene.tether.linear_density,
                                       self.problem.node_mass)
        self.ts.destroy()
        self._build(nodes, new_full, t)
        after = sum(self.diagnostics.energies(new_full))
        event = {"time": t, "kind": action.kind, "material_coordinate": action.material,
                 "energy_before": before, "energy_after": after, "nodes_after": nodes.count}
        self.state.remesh_events.append(event)
        self.state.drive_left = None
        return event

    def default_hooks(self, output_dir=None, progress=True, keep_frames=False, checkpoint_seconds=60.0,
                      resume=False):
        """The run's own hooks, only those the scene and the call need."""
        statistics = monitors.SolverStatistics()
        hooks = [statistics, monitors.DriveWork()]
        if progress:
            hooks.append(monitors.Progress())
        if self.scene.remesh is not None:
            hooks.append(monitors.RemeshPlanner())
        hooks += [monitors.Series(keep_frames), monitors.EnergyBalance(), monitors.AccuracyWatch()]
        if output_dir is not None:
            files = monitors.OutputFiles(output_dir, statistics, resume=resume)
            hooks.append(files)
            if checkpoint_seconds is not None:
                hooks.append(monitors.Checkpoints(output_dir, files, checkpoint_seconds))
        return hooks

    def run(self, output_dir=None, progress=True, keep_frames=False, hooks=(), raise_on_failure=True,
            checkpoint_seconds=60.0, resume=False):
        """Integrate to ``time.end``; write outputs to ``output_dir`` if given.

        ``hooks``: user hooks (:class:`tts_petsc.monitors.Hook` or callables ``f(sim, frame)``),
        called after the built-in ones.  A solver failure raises :class:`SolverError` or, with
        ``raise_on_failure=False``, returns a result with status ``"failed"`` and its reason.
        Ctrl-C (KeyboardInterrupt, or :attr:`stop_requested` set by a signal handler) propagates
        after the finish hooks have run.  With ``output_dir``, a checkpoint is written every
        ``checkpoint_seconds`` of wall time (None: never); ``resume`` appends to the files of a
        run continued from its checkpoint.
        """
        hooks = self.default_hooks(output_dir, progress, keep_frames, checkpoint_seconds, resume) + \
            [monitors.as_hook(h) for h in hooks]
        result = Result(status="running", output_dir=None if output_dir is None else Path(output_dir))
        start = wallclock.perf_counter()
        try:
            for hook in hooks:
                hook.start(self)
            self.ts.monitor(self.ts.getStepNumber(), self.state.time, self.U)
            if self.state.outputs == 0:
                self._output(hooks)
            while not self.at_end():
                self.step()
                for hook in hooks:
                    hook.step(self)
                if self.output_due():
                    self._output(hooks)
                if self.pending_remesh is not None:
                    action, self.pending_remesh = self.pending_remesh, None
                    event = self.remesh(action)
                    for hook in hooks:
                        hook.remesh(self, event)
                for hook in hooks:
                    hook.after_step(self)
                if self._stop_agreed():
                    raise KeyboardInterrupt("stop requested")
            result.status = "completed"
            self.ts.viewFromOptions("-ts_view")      # what TSSolve would do at its end
        except KeyboardInterrupt:
            result.status = "interrupted"
            raise
        except (SolverError, OutputError) as error:
            result.status = "failed"
            result.reason = str(error).splitlines()[0]
            if raise_on_failure:
                raise
        finally:
            self._finish(result, hooks, start)
        return result

    def _finish(self, result, hooks, start):
        state = self.state
        result.wall_time = wallclock.perf_counter() - start
        result.steps, result.newton_iterations = state.steps, state.newton_iterations
        result.linear_iterations = state.linear_iterations
        result.remesh_events = list(state.remesh_events)
        result.figures.update(wall_time=result.wall_time, steps=state.steps,
                              newton_iterations=state.newton_iterations,
                              remesh_events=len(state.remesh_events), step_retries=state.step_retries)
        if self.adaptive:
            result.figures.update(step_rejections=state.step_rejections, newton_failures=state.newton_failures)
        for hook in hooks:
            hook.finish(self, result)


def restart(directory, end_time=None, comm=None, options=None) -> Simulation:
    """A :class:`Simulation` continued from ``directory/checkpoint.h5`` (io/checkpoint.py): the
    checkpoint's scene, with ``time.end`` replaced by ``end_time`` if given (to extend a run),
    and the run's own PETSc options (its command line's and ``options=``).
    Run it with ``sim.run(directory, resume=True)`` to append to the same files.

    Everything is checked before anything is changed, and refused with a
    :class:`~tts_petsc.io.checkpoint.CheckpointError` naming the file and the reason: the
    checkpoint's checksums and digest (a damaged or edited checkpoint), ``result.h5`` and
    ``tether.h5`` present, readable, of the same run (``run_id``) and holding every output the
    checkpoint counts with the last output's time and energy it recorded, the restored state's
    energy against the one recorded with it, a PETSc option of the restart's own (the command
    line's, or ``options``) that differs from the run's (except monitors and views), and a run
    that is already completed.  A checkpoint at ``time.end`` of a run whose ``result.h5`` does
    not say completed (killed after its last step) gives a simulation with no step left: running
    it finishes the files' bookkeeping."""
    from .io.checkpoint import CheckpointError, check_restart_files, read_checkpoint, restart_options
    from .io.ownership import shown
    from .scene import scene_from_dict
    state, attrs = read_checkpoint(directory)
    status = check_restart_files(directory, state, attrs)
    data = json.loads(attrs["scene"])
    extended = end_time is not None
    if extended:
        try:
            data["time"]["end"] = end_time
        except (KeyError, TypeError):
            raise CheckpointError(f"--restart {shown(directory)}: the checkpoint's scene has no time table") from None
    try:
        scene = scene_from_dict(data, source=str(attrs.get("source", "")))
    except SceneError as error:
        raise CheckpointError(f"--restart {shown(directory)}: the checkpoint's scene is refused: "
                              f"{' '.join(str(error).split())}") from None
    at_end = state.time >= scene.time.end - 1e-9 * scene.time.dt
    if state.time > scene.time.end + 1e-9 * scene.time.dt:
        raise CheckpointError(f"--restart {shown(directory)}: the checkpoint is at t = {state.time:g} s, after "
                              f"time.end = {scene.time.end:g} s; give a later time.end to extend the run")
    if at_end and status == "completed":
        raise CheckpointError(f"--restart {shown(directory)}: the run is completed (t = {state.time:g} s, time.end = "
                              f"{scene.time.end:g} s); give a later time.end to extend it")
    if status == "completed" and not extended:
        raise CheckpointError(f"--restart {shown(directory)}: result.h5 says the run is completed, its checkpoint "
                              f"is at t = {state.time:g} s; give a later time.end to extend it")
    if len(scene.climbers) != int(np.sum(state.nodes.kind == CLIMBER)) or \
            not np.all(np.isin(state.nodes.climber[state.nodes.kind == CLIMBER], np.arange(len(scene.climbers)))):
        raise CheckpointError(f"--restart {shown(directory)}: the checkpoint's state has "
                              f"{int(np.sum(state.nodes.kind == CLIMBER))} climber nodes for {len(scene.climbers)} climbers")
    original = json.loads(attrs.get("command_options", "{}"))
    given = dict(PETSc.Options().getAll())
    given.update({k.lstrip("-"): v for k, v in (options or {}).items()})
    run_options = restart_options(original, given, directory)
    sim = Simulation(scene, comm, run_options, run_state=state)
    sim.run_id, sim.command_options = attrs["run_id"], original
    restored = float(sum(sim.diagnostics.energies(sim.absolute_state())))
    recorded = float(attrs.get("energy", np.nan))
    # The state goes through the rotating frame and back: round-off of the positions (~1e-16 of
    # the orbit radius) in the energies, which the total's magnitude bounds.
    if not abs(restored - recorded) <= 1e-11 * max(abs(recorded), 1.0):          # measured 4e-16
        raise CheckpointError(f"--restart {shown(directory)}: the restored state's energy {restored:.12g} J differs "
                              f"from the {recorded:.12g} J recorded with it; the checkpoint cannot be trusted")
    last_time, last_energy = attrs.get("last_output_time"), attrs.get("last_output_energy")
    if last_time is not None and float(last_time) == state.time and \
            not abs(restored - float(last_energy)) <= 1e-11 * max(abs(float(last_energy)), 1.0):
        raise CheckpointError(f"--restart {shown(directory)}: the restored state's energy {restored:.12g} J differs "
                              f"from the {float(last_energy):.12g} J of result.h5's output at the same time, "
                              f"t = {state.time:g} s; the checkpoint and result.h5 do not agree")
    return sim


def simulate(scene, output_dir=None, hooks=(), options=None, comm=None, progress=False, keep_frames=False,
             raise_on_failure=True, checkpoint_seconds=60.0) -> Result:
    """Run a scene and return its :class:`~tts_petsc.result.Result`.

    Parameters
    ----------
    scene : Scene
        From :func:`tts_petsc.load_scene` or :func:`tts_petsc.scene_from_dict`.
    output_dir : path, optional
        Write ``result.h5``, ``tether.h5`` and its indexes ``tether.xdmf`` and
        ``tether_xdmf2.xdmf`` there (README "Outputs"); the caller decides about existing
        files (the command line refuses to overwrite).
    hooks : sequence
        :class:`tts_petsc.Hook` objects or callables ``f(sim, frame)`` called at output times.
    options : dict, optional
        PETSc options for this run only (``{"ts_type": "bdf", "ts_bdf_order": 2}``), names
        without the dash; they win over the scene's ``[petsc]`` and the command line.
    comm : PETSc communicator, optional
        Default ``PETSc.COMM_WORLD``.
    progress : bool
        A progress line every 10 s of wall time.
    keep_frames : bool
        Keep every output's full diagnostics in ``Result.frames``.
    raise_on_failure : bool
        If False, a solver failure returns a result with ``status == "failed"`` and ``reason``
        instead of raising :class:`SolverError`.
    checkpoint_seconds : float or None
        With ``output_dir``: a checkpoint every so many seconds of wall time, at the end and when
        interrupted (None: none).  Continue one with :func:`restart`.
    """
    sim = Simulation(scene, comm, options)
    return sim.run(output_dir, progress=progress, keep_frames=keep_frames, hooks=hooks,
                   raise_on_failure=raise_on_failure, checkpoint_seconds=checkpoint_seconds)
