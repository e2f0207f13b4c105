"""What a hook sees of a run: :class:`RunView`, a narrow read-only view of the
:class:`~tts_petsc.driver.Simulation` (no PETSc objects, nothing to assign).

Arrays come out read-only (numpy views with ``flags.writeable = False``: no copies on the step
path); assigning an attribute raises AttributeError.  Nothing a hook does through the view
changes the run; the one request a hook can make is :meth:`RunView.request_stop` (end the run
after this step, as a signal does: the numbers up to there are the same).
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np


def readonly(array):
    """A view of ``array`` that cannot be written to (free: no copy); None stays None."""
    if array is None:
        return None
    view = np.asarray(array).view()
    view.flags.writeable = False
    return view


def readonly_rows(rows: dict):
    """An output's diagnostics as a read-only mapping of read-only arrays (the arrays are not
    copied)."""
    for value in rows.values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return MappingProxyType(rows)


@dataclass(frozen=True)
class Integrator:
    """The time integrator in force: ``name`` the TS type (``bdf``, ``theta``, ``cn``,
    ``beuler``, ...), ``theta`` its theta (theta methods and Crank-Nicolson; None otherwise),
    ``endpoint`` the theta method's endpoint variant."""
    name: str
    theta: float | None = None
    endpoint: bool = False


class RunView:
    """The read-only view of a run handed to hooks (:mod:`tts_petsc.hooks`).

    Attributes (read-only)
    ----------------------
    scene : Scene
        The run's scene (frozen).
    time : float
        Simulated time now, s.
    step : StepRecord or None
        The last step (:class:`tts_petsc.stepping.StepRecord`: start, end, substeps, Newton and
        linear iterations, converged reason, retries, rejections); None before the first.
    steps, outputs, step_rejections : int
        Steps taken, outputs written (before the one being written), error-controlled tries
        rejected, since t = 0.
    remesh_events : tuple of mappings
        Each divide / merge so far (README "Outputs", ``/remesh``).
    drive_work : float
        Work of the drive forces since t = 0, J.
    energy_initial : float or None
        Total energy at t = 0, J (rank 0, after the first output).
    kinetic_orbiting : float
        Kinetic energy relative to the orbiting frame at the last output, J (rank 0).
    nodes : NodeList
        The current mesh (read-only arrays).
    node_mass : (n_nodes,) array
        Lumped point masses of the nodes (satellites, climbers), kg (read-only).
    error_controlled : bool
        Steps controlled by ``time.tolerance``.
    integrator : Integrator
        The TS type and its theta.
    orbiting, omega :
        Gravity of an orbit (not uniform); the rotating frame's rate, rad/s.
    prescribed_body_moves : bool
        A ``fixed`` body on an orbit (its constraint does work: the energy balance is moot).
    comm, rank, size :
        The run's PETSc communicator (for the collective writes of the file hooks), this rank,
        the number of ranks.
    in_step, at_end : bool
        A step is being computed (a signal arrived mid-step); the run is at ``time.end``.

    Methods: :meth:`print`, :meth:`provenance`, :meth:`nodal_state`, :meth:`run_state`,
    :meth:`total_energy` (the last three collective: call them on every rank), :meth:`request_stop`.
    """

    __slots__ = ("_sim", "_nodes_of")

    def __init__(self, sim):
        object.__setattr__(self, "_sim", sim)
        object.__setattr__(self, "_nodes_of", (None, None))

    def __setattr__(self, name, value):
        raise AttributeError(f"RunView.{name} cannot be assigned: hooks observe the run and do not change "
                             f"it (keep what a hook needs on the hook itself)")

    def __delattr__(self, name):
        raise AttributeError(f"RunView.{name} cannot be deleted: hooks observe the run and do not change it")

    # -- the run now -----------------------------------------------------------------------------
    scene = property(lambda self: self._sim.scene)
    time = property(lambda self: self._sim.state.time)
    step = property(lambda self: self._sim.last_step)
    steps = property(lambda self: self._sim.state.steps)
    outputs = property(lambda self: self._sim.state.outputs)
    step_rejections = property(lambda self: self._sim.state.step_rejections)
    drive_work = property(lambda self: self._sim.state.drive_work)
    energy_initial = property(lambda self: self._sim.state.energy_initial)
    error_controlled = property(lambda self: self._sim.adaptive)
    orbiting = property(lambda self: self._sim.gravity.orbiting)
    omega = property(lambda self: self._sim.state.omega)
    comm = property(lambda self: self._sim.comm)
    rank = property(lambda self: self._sim.comm.rank)
    size = property(lambda self: self._sim.comm.size)
    in_step = property(lambda self: self._sim.in_step)
    at_end = property(lambda self: self._sim.at_end())
    prescribed_body_moves = property(lambda self: self._sim.prescribed_body_moves())

    @property
    def remesh_events(self):
        return tuple(MappingProxyType(event) for event in self._sim.state.remesh_events)

    @property
    def kinetic_orbiting(self) -> float:
        return float(getattr(self._sim.diagnostics, "kinetic_orbiting", np.nan))

    @property
    def nodes(self):
        live = self._sim.state.nodes
        of, view = self._nodes_of
        if of is not live:              # a new mesh: new read-only views (once per mesh)
            view = type(live)(material=readonly(live.material), kind=readonly(live.kind),
                              climber=readonly(live.climber))
            object.__setattr__(self, "_nodes_of", (live, view))
        return view

    @property
    def node_mass(self):
        return readonly(self._sim.problem.node_mass)

    @property
    def integrator(self) -> Integrator:
        ts = self._sim.ts
        name = ts.getType()
        if name in ("theta", "cn"):
            return Integrator(name, float(ts.getTheta()), bool(ts.getThetaEndpoint()))
        return Integrator(name)

    # -- what a hook may ask for -----------------------------------------------------------------
    def print(self, text):
        """Print a line on rank 0."""
        self._sim.print(text)

    def provenance(self) -> dict:
        """The root attributes of the run's files (scene, options, version, run id, ...)."""
        return dict(self._sim.provenance())

    def nodal_state(self):
        """The node-ordered absolute (inertial) state (n_nodes, 9) on every rank, read-only
        (collective: a gather)."""
        return readonly(self._sim.absolute_state())

    def run_state(self):
        """A copy of the run state with its ``nodal_state`` gathered now (collective), read-only
        arrays: what a checkpoint stores."""
        return self._sim.state.snapshot(self._sim.absolute_state())

    def total_energy(self, nodal_state) -> float:
        """Kinetic + strain + gravitational energy of a node-ordered absolute state, J."""
        return float(sum(self._sim.diagnostics.energies(nodal_state)))

    def request_stop(self):
        """End the run after this step, as SIGTERM does (outputs flushed, a checkpoint; the run
        returns "interrupted")."""
        self._sim.stop_requested = True
