r"""The rigid level as a :class:`~tts_petsc.driver.Simulation`: the same time loop, stepper, hooks
and files, on the bodies-only state of :class:`~tts_petsc.rigid.problem.RigidProblem`.

What the run's machinery sees is unchanged: :meth:`RigidSimulation.rotating_state` returns the
node-ordered (N, 9) state of the bodies (X, V; p, w its path; lambda its drive force), so the
diagnostics, energies, libration lines, climber outputs, drive work, checkpoints and files are
those of the elastic level, on a "mesh" of N - 1 pieces.  The pieces' tensions (their
constraint multipliers) replace the elastic law's in ``tether/element_tension`` and
``climbers/tension_adjacent``; the strain energy is zero.

A piece whose tension turns compressive is a slack tether, which the model cannot represent: the
run stops there with status ``failed`` and a reason naming the piece, the time and the tension
(:meth:`RigidSimulation.step`).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from petsc4py import PETSc

from ..diagnostics import Diagnostics
from ..driver import Simulation
from ..initial import initial_state, node_masses
from ..layout import CLIMBER, LAMBDA_DOF, MAIN, P_DOF, SUB, V_DOFS, W_DOF, X_DOFS, DOFS_PER_NODE, NodeList
from ..options import effective_options, remove_options
from ..physics.gravity import model_for
from ..physics.kernels.element import element_params
from ..run_state import RunState
from ..scene import SceneError
from ..solver import create_ts, read_back
from ..stepping import SolverError
from .problem import NODE_DOFS, RigidProblem

#: A piece is slack when its tension is below -SLACK_FRACTION of the largest |tension| (and below
#: -1e-9 N): round-off of a taut piece's multiplier stays far inside it.
SLACK_FRACTION = 1e-9



def body_nodes(scene):
    """The bodies in tether order: main satellite, the climbers by starting material coordinate,
    sub satellite."""
    starts = np.array([c.start for c in scene.climbers], float)
    order = np.argsort(starts, kind="stable")
    L = scene.tether.length
    material = np.concatenate([[0.0], starts[order], [L]])
    kind = np.concatenate([[MAIN], np.full(len(order), CLIMBER), [SUB]])
    climber = np.concatenate([[-1], order, [-1]]).astype(np.int64)
    return NodeList(material=material, kind=kind, climber=climber)


def rigid_initial_state(scene, nodes, mu):
    """(N, 9) inertial initial state of the straight pieces at their unstretched lengths (the
    rigid tether's relative equilibrium, tilted by ``initial.pitch_deg`` / ``roll_deg``), and
    omega.  A free main satellite in orbit: the CM on ``orbit.radius`` and omega^2 =
    int mu_E / r^2 dm / int r dm (the radial balance of the whole rigid line), not the Kepler
    rate of the CM."""
    straight = dataclasses.replace(scene, initial=dataclasses.replace(scene.initial, state="unstretched"))
    state, mass, prescribed, omega, _ = initial_state(straight, nodes)
    if model_for(scene.gravity.model).orbiting and not scene.main.fixed:
        R = scene.orbit.radius
        M = mass.sum() + mu * scene.tether.length
        top = R + (mass @ nodes.material + mu * scene.tether.length ** 2 / 2) / M
        r = top - nodes.material
        xi, w = np.polynomial.legendre.leggauss(8)
        lengths = np.diff(nodes.material)
        rq = r[:-1, None] - lengths[:, None] * 0.5 * (1 + xi)[None, :]
        dm = mu * lengths[:, None] * 0.5 * w[None, :]
        new = np.sqrt(scene.orbit.mu * ((mass / r ** 2).sum() + (dm / rq ** 2).sum())
                      / ((mass * r).sum() + (dm * rq).sum()))
        state[:, V_DOFS] *= new / omega if omega else 1.0
        for i in np.flatnonzero(nodes.kind == CLIMBER):         # the climbers' own speed along the line
            t = (state[i + 1, X_DOFS] - state[i - 1, X_DOFS]) / (nodes.material[i + 1] - nodes.material[i - 1])
            state[i, V_DOFS] += state[i, W_DOF] * t * (1.0 - new / omega)
        omega = new
    return state, omega


class RigidDiagnostics(Diagnostics):
    """:class:`~tts_petsc.diagnostics.Diagnostics` of straight inextensible pieces: the pieces'
    mass (zero for massless ones) and no strain energy (their elastic law is not used)."""

    def __init__(self, scene, nodes, node_mass, field, prescribed, mu):
        super().__init__(scene, nodes, node_mass, field, prescribed)
        self.mu_l, self.EA = mu, 0.0
        self._params = element_params(mu, 0.0, 0.0, scene.gravity.quadrature, field.params)


class _Layout:
    """The rigid state's "mesh" for :func:`tts_petsc.solver.create_ts`: a DMShell of one vector,
    the constraint block (the tensions) as the ``multiplier`` field."""

    def __init__(self, size, n_state, comm):
        self.comm = comm
        self._template = PETSc.Vec().createSeq(size, comm=comm)
        self.dm = PETSc.DMShell().create(comm=comm)
        self.dm.setGlobalVector(self._template)
        self._split = (n_state, size)

    def create_global_vector(self):
        return self._template.duplicate()

    def field_index_sets(self):
        n, size = self._split
        return (PETSc.IS().createStride(n, 0, 1, comm=self.comm),
                PETSc.IS().createStride(size - n, n, 1, comm=self.comm))


class RigidSimulation(Simulation):
    """A :class:`~tts_petsc.driver.Simulation` of the rigid level (module docstring)."""

    def __init__(self, scene, comm=None, options=None, run_state=None, prefix=None):
        comm = PETSc.COMM_WORLD if comm is None else comm
        if comm.size > 1:
            raise SceneError(f"tether.model = {scene.tether.model!r} runs on one rank ({comm.size} given): its "
                             f"system has {7 * (len(scene.climbers) + 2) - 1} unknowns; run it without mpiexec",
                             key="tether.model")
        self.mu = 0.0 if scene.tether.model == "rigid_massless" else scene.tether.linear_density
        if run_state is None:
            nodes = body_nodes(scene)
            full, omega = rigid_initial_state(scene, nodes, self.mu)
            prescribed = {name: full[k, X_DOFS].copy() for name, k, body in
                          (("main", 0, scene.main), ("sub", nodes.count - 1, scene.sub)) if body.fixed}
            run_state = RunState(time=0.0, nodes=nodes, nodal_state=full, omega=omega, prescribed_start=prescribed)
        self._drive_cache = (None, None)
        super().__init__(scene, comm, options, run_state, prefix)

    def _check_memory(self, elements):
        """Nothing to check: the state is 7 numbers a body."""

    def _build(self, nodes, full, t):
        """Problem, diagnostics, state vector and TS for the bodies' absolute state (N, 9) at t."""
        scene, comm = self.scene, self.comm
        nodes = NodeList(material=full[:, P_DOF].copy(), kind=nodes.kind, climber=nodes.climber)
        self.state.nodes = nodes
        mass = node_masses(scene, nodes)
        prescribed = self._prescribed(nodes)
        rotating = self.rotating_frame.from_inertial(t, full)
        self.reference = rotating[:, X_DOFS].copy()
        self.problem = RigidProblem(scene, NodeList(material=nodes.material, kind=nodes.kind, climber=nodes.climber),
                                    self.field, mass, prescribed, self.rotating_frame, self.reference, self.mu)
        self.diagnostics = RigidDiagnostics(scene, nodes, mass, self.field, prescribed, self.mu)
        n6 = NODE_DOFS * nodes.count
        self.mesh = _Layout(self.problem.size, n6, PETSc.COMM_SELF)
        self.U = self.mesh.create_global_vector()
        u = np.zeros(self.problem.size)
        block = u[:n6].reshape(nodes.count, NODE_DOFS)
        block[:, 3:] = rotating[:, V_DOFS]
        u[n6:] = self.problem.accelerations(t, u)[1]
        self.U.setArray(u)
        self.options, inserted = effective_options(scene.petsc_options(), comm, self.run_options,
                                                   None, self.options_prefix)
        self.options["tts_kernels"] = self.kernels
        try:
            self.ts = create_ts(self.problem, self.mesh, scene, PETSc.COMM_SELF, self.problem.create_jacobian())
        finally:
            remove_options(inserted)
        self.options.update(read_back(self.ts, scene))
        self.ts.setTime(t)
        self.ts.setSolution(self.U)
        self.ts.setErrorIfStepFails(False)
        self.stepper.attach(self.ts, self.U, self.options, None)
        self._climber_nodes = nodes.climber_nodes()

    # -- views of the state ----------------------------------------------------------------------
    def _drive(self):
        """(lambda (N,), T (P,)) now (cached per time and state), from the acceleration-level solve;
        a speed jump in the step just taken is in lambda as its impulse over the step, as the
        elastic level's (:class:`~tts_petsc.drive_work.DriveWork`)."""
        t = self.state.time if not self.in_step else self.ts.getTime()
        u = self.U.getArray(readonly=True)
        key = (t, u.tobytes())
        if self._drive_cache[0] != key:
            t0 = self.ts.getPrevTime()
            h = t - t0 if 0.0 < t - t0 <= self.scene.time.dt * (1 + 1e-9) else 0.0    # the step just taken
            self._drive_cache = (key, tuple(a.copy() for a in self.problem.drive_forces(t, u, t0, h)))
        return self._drive_cache[1]

    def rotating_state(self):
        """Node-ordered (N, 9) state: positions relative to the frame's origin (rotating axes),
        velocities relative to the frame, p and w of the path, lambda the drive force."""
        t = self.ts.getTime()
        x, u, _ = self.problem.split(self.U.getArray(readonly=True))
        p, pd, _ = self.problem.paths(t)
        out = np.zeros((self.problem.N, DOFS_PER_NODE))
        out[:, X_DOFS] = x + self.reference
        out[:, V_DOFS] = u
        out[:, P_DOF], out[:, W_DOF] = p, pd
        out[:, LAMBDA_DOF] = self._drive()[0]
        return out

    def climber_drive(self):
        """(q, 2): drive force (N) and material rate (m/s) of each climber, by climber number."""
        lam = self._drive()[0]
        pd = self.problem.paths(self.ts.getTime())[1]
        k = self._climber_nodes
        return np.stack([lam[k], pd[k]], axis=1)

    def tensions(self):
        """(P,) tension of each piece now, N (the constraint multipliers)."""
        return self._drive()[1]

    def output_rows(self):
        t = self.state.time
        rotating = self.rotating_state()
        full = self.rotating_frame.to_inertial(t, rotating)
        displaced = rotating.copy()
        displaced[:, X_DOFS] -= self.reference
        rows = self.diagnostics.output_rows(full, displaced, self.reference)
        T = self.tensions()
        cn = self._climber_nodes
        rows["tether/element_tension"] = T.copy()
        rows["climbers/tension_adjacent"] = np.stack([T[cn - 1], T[cn]], axis=-1) if len(cn) else np.zeros((0, 2))
        rows["energy/strain"] = 0.0
        rows["energy/total"] = rows["energy/kinetic"] + rows["energy/gravity"]
        rows["energy/drive_work"] = self.state.drive_work
        return rows

    def step(self):
        """One step (:meth:`Simulation.step`); a piece gone slack (a compressive tension) ends
        the run with a :class:`SolverError` naming it."""
        action = super().step()
        T = self.tensions()
        floor = max(SLACK_FRACTION * np.abs(T).max(), 1e-9)
        slack = np.flatnonzero(T < -floor)
        if len(slack):
            i = int(slack[0])
            raise SolverError(f"piece {i} ({self._body_name(i)} - {self._body_name(i + 1)}) went slack at "
                              f"t = {self.state.time:g} s: its tension is {T[i]:.4g} N (compressive); the rigid "
                              f"model (tether.model = {self.scene.tether.model!r}) cannot represent a slack "
                              f"tether; run this scene with tether.model = \"elastic\"")
        return action

    def _body_name(self, k):
        nodes = self.state.nodes
        if nodes.kind[k] == MAIN:
            return "main"
        if nodes.kind[k] == SUB:
            return "sub"
        return f"climber {int(nodes.climber[k])}"
