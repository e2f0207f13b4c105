"""The time loop: build the discretisation, integrate with PETSc TS, write outputs at the scene's
cadence, and return a :class:`Result` with a status.
"""
from __future__ import annotations

import json
import subprocess
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from . import __version__
from .assembly import TetherProblem
from . import remesh
from .initial import build_nodes, initial_state, node_masses
from .io.results import ResultWriter
from .mesh import CLIMBER, LAMBDA_DOF, NodeList, TetherMesh
from .monitors import Diagnostics
from .physics.orbital import RotatingFrame
from .solver import create_ts, effective_options, remove_options


class SolverError(RuntimeError):
    """A nonlinear or time-step solve failed; the message gives the time, the reason, a hint."""


@dataclass
class Result:
    status: str
    output_dir: Path | None
    times: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    steps: int = 0
    newton_iterations: int = 0
    wall_time: float = 0.0
    remesh_events: list = field(default_factory=list)


def git_revision():
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class Simulation:
    """One scene: set-up, stepping, outputs; the discretisation is rebuilt when the mesh is
    divided or merged (``[remesh]``)."""

    def __init__(self, scene, comm=PETSc.COMM_WORLD):
        self.scene = scene
        self.comm = comm
        nodes = build_nodes(scene)
        full, _, prescribed, self.omega, self.field = initial_state(scene, nodes)
        # Prescribed bodies by name: their node ids change when nodes are inserted.
        self._motions = {("main" if node == 0 else "sub"): motion for node, motion in prescribed.items()}
        origin = np.array([scene.orbit.radius, 0.0, 0.0]) if scene.gravity.model == "central" else np.zeros(3)
        self.frame = RotatingFrame(origin, self.omega)
        self.remesh_events = []
        self._build(nodes, full, 0.0)

    def _build(self, nodes, full, t):
        """Mesh, problem, diagnostics, state vectors and TS for a node list and an absolute state
        (n_nodes, 9) at time t."""
        scene, comm = self.scene, self.comm
        nodes = NodeList(material=full[:, 6].copy(), kind=nodes.kind, climber=nodes.climber)
        self.nodes = nodes
        mass = node_masses(scene, nodes)
        prescribed = {}
        if "main" in self._motions:
            prescribed[0] = self._motions["main"]
        if "sub" in self._motions:
            prescribed[nodes.count - 1] = self._motions["sub"]
        # Each node's reference position is its rotating-frame position now; the state holds the
        # (small) displacement from it (see TetherProblem).
        rotating = self.frame.from_inertial(t, full)
        self.reference = rotating[:, 0:3].copy()
        rotating[:, 0:3] = 0.0
        self.mesh = TetherMesh(nodes, comm)
        self.problem = TetherProblem(scene, self.mesh, self.field, mass, prescribed, self.frame, self.reference)
        self.diagnostics = Diagnostics(scene, nodes, mass, self.field, prescribed)
        self.U = self.mesh.create_global_vector()
        self.mesh.scatter(rotating, self.U)
        self.Udot0 = self.problem.consistent_initial_rates(t, self.U)
        self.options, inserted = effective_options(scene.petsc_options(), comm)
        try:
            self.ts = create_ts(self.problem, self.mesh, scene, comm)
        finally:
            remove_options(inserted)
        self.ts.setTime(t)
        owned = self.mesh.owned_nodes
        self._owned_climber_rows = np.flatnonzero(self.nodes.kind[owned] == CLIMBER)

    def _rotating(self, displaced):
        """Node-ordered state with displacements -> positions relative to the frame's origin."""
        out = displaced.copy()
        out[:, 0:3] += self.reference
        return out

    def absolute_state(self, t, U):
        """Node-ordered absolute state on every rank."""
        return self.frame.to_inertial(t, self._rotating(self.mesh.gather(U)))

    def drive_power(self, U):
        """sum_j lambda_j w_j over the climbers (W), reduced over ranks."""
        arr = U.getArray(readonly=True).reshape(-1, 9)[self._owned_climber_rows]
        local = float((arr[:, LAMBDA_DOF] * arr[:, 7]).sum())
        return self.comm.tompi4py().allreduce(local)

    def _remesh(self, t, action):
        """Apply a divide or merge at time t and rebuild; returns the event record."""
        full = self.absolute_state(t, self.U)
        parts_before = self.diagnostics.energies(full)
        nodes, new_full = remesh.apply(action, self.nodes, full, self.scene.tether.linear_density,
                                       self.problem.node_mass)
        self.ts.destroy()
        self._build(nodes, new_full, t)
        parts_after = self.diagnostics.energies(new_full)
        before, after = sum(parts_before), sum(parts_after)
        self._last_parts = (parts_before, parts_after)
        event = {"time": t, "kind": action.kind, "material_coordinate": action.material,
                 "energy_before": before, "energy_after": after, "nodes_after": nodes.count}
        self.remesh_events.append(event)
        return event

    def run(self, output_dir=None, progress=True, keep_frames=False):
        scene, comm = self.scene, self.comm
        rank0 = comm.rank == 0
        writer = xdmf = None
        if output_dir is not None and rank0:
            from .io.xdmf import TetherXdmfWriter
            output_dir = Path(output_dir)
            writer = ResultWriter(output_dir / "result.h5", {
                "scene": json.dumps(scene.to_dict()), "petsc_options": json.dumps(self.options),
                "version": __version__, "git_revision": git_revision(), "mpi_size": comm.size,
                "source": scene.source})
            xdmf = TetherXdmfWriter(output_dir)
        result = Result(status="running", output_dir=output_dir)
        steps = {k: [] for k in ("time", "dt", "newton_iterations", "linear_iterations", "converged_reason", "wall_time")}
        out_dt = scene.time.output
        state = {"next_out": 0.0, "work": 0.0, "power": None, "last_print": wallclock.perf_counter(),
                 "t_prev": None, "steps": 0, "pending": None}
        start = wallclock.perf_counter()

        def output(t, U):
            displaced = self.mesh.gather(U, root_only=True)
            if rank0:
                full = self.frame.to_inertial(t, self._rotating(displaced))
                frame = self.diagnostics.frame(full, displaced, self.reference)
                frame["energy/drive_work"] = state["work"]
                if writer:
                    writer.write_output(t, frame)
                    xdmf.write(t, frame["tether/position_orbital"],
                               {"material_coordinate": full[:, 6], "velocity": full[:, 3:6],
                                "node_kind": self.nodes.kind.astype(np.int32)},
                               {"tension": frame["tether/element_tension"], "strain": frame["tether/element_strain"]})
                result.times.append(t)
                if keep_frames:
                    result.frames.append(frame)
            state["next_out"] += out_dt

        def monitor(ts_, step, t, U):
            if state["t_prev"] is None:            # the initial state
                state["t_prev"] = t
                output(t, U)
                return
            if t <= state["t_prev"]:               # a restarted TS reports its first state again
                return
            snes = ts_.getSNES()
            dt = t - state["t_prev"]
            state["t_prev"] = t
            power = self.drive_power(U)
            left = state["power"] if state["power"] is not None else power
            state["work"] += 0.5 * dt * (left + power)     # trapezoid
            state["power"] = power
            state["steps"] += 1
            steps["time"].append(t)
            steps["dt"].append(dt)
            steps["newton_iterations"].append(snes.getIterationNumber())
            steps["linear_iterations"].append(snes.getLinearSolveIterations())
            steps["converged_reason"].append(int(snes.getConvergedReason()))
            steps["wall_time"].append(wallclock.perf_counter() - start)
            result.steps = state["steps"]
            result.newton_iterations += snes.getIterationNumber()
            if t >= state["next_out"] - 1e-9 * dt or t >= scene.time.end - 1e-9 * dt:
                output(t, U)
                if writer:
                    writer.write_steps(steps)
                    for v in steps.values():
                        v.clear()
            now = wallclock.perf_counter()
            if progress and now - state["last_print"] > 10.0:
                state["last_print"] = now
                PETSc.Sys.Print(f"  t = {t:10.2f} s / {scene.time.end:g} s ({100 * t / scene.time.end:5.1f} %), "
                                f"step {state['steps']}, {self.nodes.count - 1} elements, "
                                f"{len(self.remesh_events)} remesh events, {now - start:7.1f} s wall", comm=comm)

        def post_step(ts_):
            """Stop the TS when the mesh must be divided or merged."""
            t = ts_.getTime()
            if t >= scene.time.end - 1e-9 * scene.time.dt:
                return
            # Lengths, w and kink distances are rotation-invariant: rotating-frame positions do.
            rotating = self._rotating(self.mesh.gather(ts_.getSolution()))
            action = remesh.plan(self.nodes, rotating, scene.remesh, scene.climbers)
            if action is not None:
                state["pending"] = action
                ts_.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)

        try:
            while True:
                ts = self.ts
                ts.setMonitor(monitor)
                if scene.remesh is not None:
                    ts.setPostStep(post_step)
                ts.setSolution(self.U)
                try:
                    ts.solve(self.U)
                except PETSc.Error as error:
                    raise SolverError(f"PETSc error at t = {ts.getTime():.6g} s: {error}") from error
                reason = ts.getConvergedReason()
                if reason < 0:
                    snes = ts.getSNES()
                    raise SolverError(
                        f"time step failed at t = {ts.getTime():.6g} s: TS reason {reason}, SNES reason "
                        f"{snes.getConvergedReason()} after {snes.getIterationNumber()} Newton iterations; "
                        f"try a smaller time.dt, -snes_max_it 20, or -snes_monitor to see the residuals")
                if state["pending"] is None:
                    break
                action, state["pending"] = state["pending"], None
                self._remesh(ts.getTime(), action)
                state["power"] = None
            result.status = "completed"
        except KeyboardInterrupt:
            result.status = "interrupted"
            raise
        except SolverError:
            result.status = "failed"
            raise
        finally:
            result.wall_time = wallclock.perf_counter() - start
            result.remesh_events = list(self.remesh_events)
            if writer:
                writer.write_steps(steps)
                writer.write_remesh(self.remesh_events)
                writer.set(status=result.status, wall_time=result.wall_time, steps=result.steps,
                           remesh_events=len(self.remesh_events))
                writer.close()
                xdmf.close()
        return result


def simulate(scene, output_dir=None, comm=PETSc.COMM_WORLD, progress=False, keep_frames=False):
    """Run a scene; write outputs to ``output_dir`` if given; return a :class:`Result`."""
    sim = Simulation(scene, comm)
    return sim.run(output_dir, progress=progress, keep_frames=keep_frames)
