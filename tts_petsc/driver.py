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
from .initial import build_nodes, initial_state
from .io.results import ResultWriter
from .mesh import CLIMBER, LAMBDA_DOF, TetherMesh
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


def git_revision():
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class Simulation:
    """One scene on one (possibly distributed) mesh: set-up, stepping, outputs."""

    def __init__(self, scene, comm=PETSc.COMM_WORLD):
        self.scene = scene
        self.comm = comm
        self.nodes = build_nodes(scene)
        full, mass, prescribed, self.omega, field_ = initial_state(scene, self.nodes)
        origin = np.array([scene.orbit.radius, 0.0, 0.0]) if scene.gravity.model == "central" else np.zeros(3)
        self.frame = RotatingFrame(origin, self.omega)
        self.mesh = TetherMesh(self.nodes, comm)
        self.problem = TetherProblem(scene, self.mesh, field_, mass, prescribed, self.frame)
        self.diagnostics = Diagnostics(scene, self.nodes, mass, field_, prescribed)
        self.U = self.mesh.create_global_vector()
        self.mesh.scatter(self.frame.from_inertial(0.0, full), self.U)
        self.Udot0 = self.problem.consistent_initial_rates(0.0, self.U)
        self.options, inserted = effective_options(scene.petsc_options(), comm)
        try:
            self.ts = create_ts(self.problem, self.mesh, scene, comm)
        finally:
            remove_options(inserted)
        owned = self.mesh.owned_nodes
        self._owned_climber_rows = np.flatnonzero(self.nodes.kind[owned] == CLIMBER)

    def drive_power(self, U):
        """sum_j lambda_j w_j over the climbers (W), reduced over ranks."""
        arr = U.getArray(readonly=True).reshape(-1, 9)[self._owned_climber_rows]
        local = float((arr[:, LAMBDA_DOF] * arr[:, 7]).sum())
        return self.comm.tompi4py().allreduce(local)

    def run(self, output_dir=None, progress=True, keep_frames=False):
        scene, ts, comm = self.scene, self.ts, self.comm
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
                 "t_prev": 0.0}
        start = wallclock.perf_counter()
        snes = ts.getSNES()

        def output(t, U):
            relative = self.mesh.gather(U, root_only=True)
            if rank0:
                full = self.frame.to_inertial(t, relative)
                frame = self.diagnostics.frame(full, relative)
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
            if step == 0:
                output(t, U)
                return
            dt = t - state["t_prev"]
            state["t_prev"] = t
            power = self.drive_power(U)
            left = state["power"] if state["power"] is not None else power
            state["work"] += 0.5 * dt * (left + power)     # trapezoid; step 1 uses the right value
            state["power"] = power
            steps["time"].append(t)
            steps["dt"].append(dt)
            steps["newton_iterations"].append(snes.getIterationNumber())
            steps["linear_iterations"].append(snes.getLinearSolveIterations())
            steps["converged_reason"].append(int(snes.getConvergedReason()))
            steps["wall_time"].append(wallclock.perf_counter() - start)
            result.steps = step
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
                                f"step {step}, {now - start:7.1f} s wall", comm=comm)

        ts.setMonitor(monitor)
        ts.setSolution(self.U)
        try:
            ts.solve(self.U)
            reason = ts.getConvergedReason()
            if reason < 0:
                t = ts.getTime()
                raise SolverError(
                    f"time step failed at t = {t:.6g} s: TS reason {reason}, SNES reason "
                    f"{snes.getConvergedReason()} after {snes.getIterationNumber()} Newton iterations; "
                    f"try a smaller time.dt, -snes_max_it 20, or -snes_monitor to see the residuals")
            result.status = "completed"
        except KeyboardInterrupt:
            result.status = "interrupted"
            raise
        except PETSc.Error as error:
            result.status = "failed"
            raise SolverError(f"PETSc error at t = {ts.getTime():.6g} s: {error}") from error
        except SolverError:
            result.status = "failed"
            raise
        finally:
            result.wall_time = wallclock.perf_counter() - start
            if writer:
                writer.write_steps(steps)
                writer.set(status=result.status, wall_time=result.wall_time, steps=result.steps)
                writer.close()
                xdmf.close()
        return result


def simulate(scene, output_dir=None, comm=PETSc.COMM_WORLD, progress=False, keep_frames=False):
    """Run a scene; write outputs to ``output_dir`` if given; return a :class:`Result`."""
    sim = Simulation(scene, comm)
    return sim.run(output_dir, progress=progress, keep_frames=keep_frames)
