r"""The lumped-mass level in the program: :class:`ExplicitSimulation`, the elastic
:class:`~tts_petsc.driver.Simulation` (mesh, state vector, outputs, hooks, checkpoints, files)
whose TS is PETSc's ``python`` type stepping the :class:`~tts_petsc.explicit.chain.LumpedChain`
(:class:`LumpedTS`), driven by :class:`ExplicitStepper`.

A driver step is one ``time.dt`` on the step grid; the TS's step takes it in n equal explicit
sub-steps at the stable step inside one compiled call (:meth:`LumpedChain.advance`), so ``time.dt``
may be any length: above the stable step it is sub-stepped, and every output stays exactly on its
time.  The state vector keeps its layout: X and V of every node are the chain's; p, w and lambda
of a climber's node are its path and its drive force (:mod:`.ale`), normal nodes keep theirs.
The steps are kick-drift-kick (symplectic); ``-ts_type rk`` (or ``ts_type = "rk"`` in
``[petsc]``) takes classical RK4 steps instead (:mod:`.rk4`, for comparison; other ``ts_type``
values, e.g. a consistent scene's ``"bdf"``, leave the default).

A divide or merge (``[remesh]``, the driver's :class:`tts_petsc.remesh.Planner` between steps)
rebuilds the chain from the new state (:meth:`ExplicitStepper.attach`).  The state transfer of
:mod:`tts_petsc.remesh` keeps the lumped momentum exactly as it keeps the consistent one: both
are int rho A U dp of a velocity field linear on each element (the trapezoid rule is exact for
it), the divide's new node takes the material velocity at its point, and the merge's correction
restores that integral; the total mass is rho A L plus the point masses on any mesh.

On several MPI ranks each rank steps its own nodes with a ghost layer (:mod:`.ranks`), the
kick-drift-kick steps with or without climbers.

Refused for now (one-line scene errors, :func:`tts_petsc.scene.limits.check_mass`, and
:class:`ExplicitStepper` on several ranks): error-controlled steps, the rigid levels, inclined
orbits; on several ranks ``-ts_type rk``, and climbers with fewer than 3 nodes a rank.
"""
from __future__ import annotations

import math
import weakref

import numpy as np
from petsc4py import PETSc

from ..driver import Simulation
from ..initial import node_masses
from ..layout import CLIMBER, DOFS_PER_NODE, LAMBDA_DOF, P_DOF, V_DOFS, W_DOF, X_DOFS
from ..physics.profiles import JUMP_CLIMBER, climber_table, jump_table
from ..physics.kernels.element import params_for
from ..scene import SceneError
from ..stepping import FixedStepper, SolverError, Substep
from .ale import inertial_energies
from .chain import LumpedChain, StableStepError

#: A run needing more explicit steps than this is told that implicit steps suit it better (a note).
NOTE_STEPS = 10 ** 6
#: A run needing more explicit steps than this is refused (:class:`StableStepError`).
MAX_STEPS = 10 ** 9


class LumpedTS:
    """The Python context of a TS of type ``python``: its ``step`` advances the solution vector by
    the TS's time step with the chain's explicit sub-steps (one compiled call) and sets the time."""

    def __init__(self, chain, rows, reference):
        self.chain = chain
        self.rows = rows                  # the vector's row of each node (node order)
        self.reference = reference        # (n, 3) each node's reference position in the frame, m
        self.climber_rows = None if rows is None else rows[chain.cnode]

    def load(self, U):
        arr = U.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)[self.rows]
        self.chain.x[:] = arr[:, X_DOFS] + self.reference
        self.chain.u[:] = arr[:, V_DOFS]

    def step(self, ts):
        t, h = ts.getTime(), ts.getTimeStep()
        U = ts.getSolution()
        self.load(U)
        self.advance(h)
        self.store(U.getArray().reshape(-1, DOFS_PER_NODE))
        ts.setTime(t + h)

    def advance(self, h):
        """The chain's explicit sub-steps over h (s)."""
        self.chain.advance(h)

    def store(self, arr):
        """The chain's state into the (rows, 9) array of the solution vector."""
        arr[self.rows, X_DOFS] = self.chain.x - self.reference
        arr[self.rows, V_DOFS] = self.chain.u
        self.store_climbers(arr)

    def store_climbers(self, arr):
        """p, w and the drive force lambda of the climbers' nodes into the (rows, 9) array."""
        chain, rows = self.chain, self.climber_rows
        arr[rows, P_DOF] = chain.p[chain.cnode]
        arr[rows, W_DOF] = chain.rate[chain.cnode]
        arr[rows, LAMBDA_DOF] = chain.drive

    def energies(self, U, rotating=False):
        """(kinetic, strain, gravity) of the lumped model at U, J (:meth:`chain_energies`)."""
        self.load(U)
        return self.chain_energies(rotating)

    def chain_energies(self, rotating):
        """(kinetic, strain, gravity) of the chain's state, J: in a frame at rest
        :meth:`LumpedChain.energies` with the fixed nodes' gravity, in an orbiting one
        (``rotating``) the inertial energies of :func:`.ale.inertial_energies`."""
        chain = self.chain
        if rotating:
            return inertial_energies(chain.x, chain.u, chain.cells, chain.l0, chain.mass, chain.rate,
                                     chain.params, chain.moving_cells)
        kinetic, strain, gravity, _ = chain.energies()
        return kinetic, strain, gravity + chain.fixed_gravity_energy()


class ExplicitStepper(FixedStepper):
    """Steps of ``time.dt`` on the grid (:meth:`FixedStepper.step_end`), each one TSStep of the
    ``python`` TS (:class:`LumpedTS`); nothing to retry (an explicit step has no solve)."""

    def __init__(self, scene, state, climber_drive, simulation):
        super().__init__(scene, state, climber_drive)
        self.simulation = simulation
        self.context = None

    def attach(self, ts, U, options, error_weights=None):
        super().attach(ts, U, options, error_weights)
        self._snes = ts.getSNES()       # the step records' counters (no Newton checks to set up)
        sim = self.simulation
        nodes = sim.state.nodes
        arr = U.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)
        rows = np.empty(nodes.count, dtype=np.int64)
        rows[sim.mesh.owned_nodes] = np.arange(len(arr))
        if sim.comm.size > 1:       # the whole chain on every rank; each steps its part (.ranks)
            arr, rows = sim.mesh.gather(U), np.arange(nodes.count)
        material = arr[rows, P_DOF]
        n = nodes.count
        fixed = np.zeros(n, bool)
        fixed[list(sim._prescribed(nodes))] = True
        cells = np.c_[np.arange(n - 1), np.arange(1, n)]
        cnode = np.flatnonzero(nodes.kind == CLIMBER)
        climbers = None
        if len(cnode):
            jumps = jump_table(self.scene.climbers)
            row = np.full(len(self.scene.climbers), -1)
            row[nodes.climber[cnode]] = np.arange(len(cnode))
            jumps[:, JUMP_CLIMBER] = row[jumps[:, JUMP_CLIMBER].astype(int)]
            climbers = (cnode, climber_table(self.scene.climbers)[nodes.climber[cnode]], jumps)
        scheme = "rk4" if ts.getType() == PETSc.TS.Type.RK else "verlet"      # -ts_type rk: RK4 (comparison)
        chain = LumpedChain(arr[rows][:, X_DOFS] + sim.reference, arr[rows][:, V_DOFS], cells, np.diff(material),
                            node_masses(self.scene, nodes), fixed, params_for(self.scene, sim.rotating_frame),
                            max_steps=MAX_STEPS, p=material, climbers=climbers, t=sim.state.time, scheme=scheme)
        time = self.scene.time
        try:
            chain.check_budget(time.end, time.dt)
        except StableStepError as error:
            raise SceneError(f"tether.mass = \"lumped\": {error}", key="tether.mass") from None
        if sim.comm.size > 1:
            if scheme == "rk4":
                raise SceneError(f"-ts_type rk with tether.mass = \"lumped\" on {sim.comm.size} MPI ranks: the RK4 "
                                 f"steps run on one rank; leave -ts_type out (kick-drift-kick) or run without mpiexec",
                                 key="tether.mass")
            from .ranks import RankLumpedTS
            if isinstance(self.context, RankLumpedTS):
                self.context.window.free()            # the previous mesh's exchange types
            try:
                self.context = RankLumpedTS(chain, sim.mesh, sim.reference)
            except ValueError as error:               # the same on every rank (the partition is known to all)
                raise SceneError(f"tether.mass = \"lumped\": {error}", key="tether.mass") from None
        else:
            self.context = LumpedTS(chain, rows, sim.reference)
        self.context.store_climbers(U.getArray().reshape(-1, DOFS_PER_NODE))    # the lumped drive force at the start
        ts.setType(PETSc.TS.Type.PYTHON)
        ts.setPythonContext(self.context)
        ts.setUp()
        # A python TS left to PETSc's finalisation calls into a Python already torn down (SEGV at
        # exit): destroy it with the stepper, or at exit before that.
        weakref.finalize(self, ts.destroy)
        n_sub, h = chain.substeps(time.dt)
        total = n_sub * math.ceil(round((time.end - sim.state.time) / time.dt, 9))
        name = "RK4" if scheme == "rk4" else "kick-drift-kick"
        self.note = (f"explicit lumped-mass {name} steps of {h:.3g} s (stable step {chain.stable_step() / chain.safety:.3g} s "
                     f"x {chain.safety:g}), {n_sub} a time.dt, {total:.3g} in all")
        if total > NOTE_STEPS:
            PETSc.Sys.Print(f"tts-petsc: note: {self.note}; a scene whose time.dt is this far above the stable "
                            f"step is usually cheaper with tether.mass = \"consistent\" (implicit steps of time.dt)")

    def step(self):
        ts = self.ts
        t0 = ts.getTime()
        target = self.step_end(t0)
        self.in_step = True
        ts.setTimeStep(target - t0)
        try:
            self._solve(t0)
        except FloatingPointError as error:       # a blow-up (on several ranks: every rank's, .ranks)
            raise SolverError(str(error)) from None
        ts.setTime(target)                    # on the grid to the last bit
        self.in_step = False
        self._check_finite(t0, "time.dt")
        record = self._record(t0, target, [Substep(t0, target, self._drive())])
        ts.monitor(ts.getStepNumber(), target, self.U)
        return record


class ChainDriveWork:
    """Books the drive work the chain integrated over its sub-steps (:func:`.ale.book_work`: the
    trapezoid of lambda w at every explicit step, the impulses of speed jumps) into the run state,
    in place of :class:`tts_petsc.drive_work.DriveWork`'s trapezoid over ``time.dt``, which would
    alias the axial oscillation the drive force carries (periods below ``time.dt``)."""

    def __init__(self, simulation):
        self.simulation = simulation

    def add(self, state, substeps):
        chain = self.simulation.stepper.context.chain
        state.drive_work += chain.work
        chain.work = 0.0


class ExplicitSimulation(Simulation):
    """The elastic level's simulation with lumped masses and explicit steps (module docstring)."""

    def __init__(self, scene, comm=None, *args, **kwargs):
        self._explicit = None
        super().__init__(scene, comm, *args, **kwargs)
        self._drive_work = ChainDriveWork(self)

    def output_rows(self):
        """The outputs of README "Outputs" with the energies the lumped model's own, the ones its
        steps keep and whose change the drive work balances: in a frame at rest (uniform
        gravity) :meth:`LumpedChain.energies` (lumped kinetic energy, nodal gravity), in an
        orbiting one the inertial kinetic energy (:mod:`.ale` L1), the strain energy and the
        nodal gravity (:func:`.ale.inertial_energies`)."""
        rows = super().output_rows()
        energies = self.stepper.context.energies(self.U, self.rotating_frame.omega != 0.0)   # collective on ranks
        if rows is None or energies is None:
            return rows
        kinetic, strain, gravity = energies
        rows.update({"energy/kinetic": kinetic, "energy/strain": strain, "energy/gravity": gravity,
                     "energy/total": kinetic + strain + gravity})
        return rows

    def output_energy(self):
        """``energy/total`` of :meth:`output_rows` now, J, on every rank (collective)."""
        energies = self.stepper.context.energies(self.U, self.rotating_frame.omega != 0.0)
        total = None if energies is None else float(sum(energies))
        return self.comm.tompi4py().bcast(total) if self.comm.size > 1 else total

    def _build(self, nodes, full, t):
        if not isinstance(self.stepper, ExplicitStepper):
            self.stepper = ExplicitStepper(self.scene, self.state, self.climber_drive, self)
        super()._build(nodes, full, t)
