r"""The lumped-mass chain and its explicit stepping: the state (x, u; with climbers the material
coordinates p and rates of the nodes, the drive forces), the stable step the program owns, and
the advance from one output time to the next in one compiled call.

Stable step (velocity Verlet is stable for h omega_max < 2).  The lumped system's largest
frequency is bounded by the block Gershgorin bound

    omega_max^2 <= max_i (2 / m_i) sum_{e at i} k_e,      k_e = the element's axial tangent stiffness,

k_e = E A / l0 (engineering) or E A (1 + 3 eps) / l0 (Green, at the largest strain met; the
transverse stiffness T / |d| is below it).  On a uniform chain it is the wave-speed limit
l0 / c, c = sqrt(E A / rho A); a node with an end mass m_i >> rho A l0 gets the larger limit it
allows.  Kelvin-Voigt damping (C = eta K) lowers it to (2 / omega)(sqrt(1 + zeta^2) - zeta),
zeta = eta omega / 2.  The step used is ``safety`` (default :data:`SAFETY`) times that.

``time.dt`` is the output interval: each is taken in n = ceil(dt / h_stable) equal sub-steps
inside one compiled call, so every output is exactly on the grid k dt.  An interval starts from
the forces of its state alone (with damping or climbers the last kick's forces were taken at the
half-step velocity), so a restart, which has only the state, continues as the run does.  With
climbers the limit is the smaller of those at the interval's start and end (the lengths and
masses next to a climber change monotonically in between), and the run's budget is checked at 65
times along it (those before a climber would reach its next node: the mesh is remeshed first).  The Green law's limit
depends on the strain: an interval whose largest strain exceeds the one its step assumed (by
more than the safety margin covers) is taken again from its start with the new limit.  A run
that would need more than ``max_steps`` steps is refused, naming the count (explicit steps suit
wave-resolving scenes, not hours of libration at a 10 ms limit: there, the implicit model).
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.kernels.element import EA, ETA, GREEN, MU_L, STRAIN
from . import ale, rk4
from .kernels import advance, drift_constants, energies, lumped_masses

#: The fraction of the stable limit the steps use by default (``safety``): h omega_max <= 0.5.
#: Measured (N = 20, 60 s, engineering law, no damping; largest |E - E0| over the run):
#:
#: ============  ==========================  ===========================================
#: safety        swinging tether (~8e4 J)     slack snap, 6 snaps (22 kJ released a snap)
#: ============  ==========================  ===========================================
#: 0.9           blown up at t ~ 25 s         --
#: 0.5           151 J                        3.4e4 J (~3e3 J a snap)
#: 0.25          4.5 J                        2.8e3 J (~570 J a snap)
#: 0.125         0.84 J                       76 J
#: ============  ==========================  ===========================================
#:
#: Velocity Verlet has a nonlinear resonance at h omega = sqrt(2) (0.71 of the limit); the
#: tension-only law's kink at eps = 0 spoils its shadow energy, so each snap adds an energy error
#: that falls like h^3 but does not cancel (no blow-up: it grows by the snap, not by the step).
SAFETY = 0.25

#: The time-stepping schemes of the chain (:class:`LumpedChain`'s ``scheme``).
SCHEMES = ("verlet", "rk4")


class StableStepError(ValueError):
    """A run would need more explicit steps than its cap (the message names the count)."""


def stable_step(cells, l0, mass, fixed, params, eps_max=0.0):
    """The stable step of velocity Verlet on the chain (module docstring), s, without the safety
    factor.  eps_max: the largest strain the step must hold (Green law; unused for engineering)."""
    EA_, eta = float(params[EA]), float(params[ETA])
    stiff = EA_ / np.asarray(l0, dtype=float)
    if int(params[STRAIN]) == GREEN:
        stiff = stiff * (1.0 + 3.0 * max(float(eps_max), 0.0))
    row = np.zeros(len(mass))
    np.add.at(row, cells[:, 0], stiff)
    np.add.at(row, cells[:, 1], stiff)
    free = np.asarray(fixed) == 0
    omega2 = np.max(2.0 * row[free] / np.asarray(mass)[free]) if free.any() else 0.0
    if omega2 <= 0.0:
        return math.inf
    omega = math.sqrt(omega2)
    zeta = 0.5 * eta * omega
    return (2.0 / omega) * (math.sqrt(1.0 + zeta * zeta) - zeta)


class LumpedChain:
    """A lumped-mass tether (module docstring of :mod:`.kernels`) and its explicit steps.

    Parameters
    ----------
    x, u : (n, 3) arrays
        Node positions relative to the frame origin (m) and velocities relative to the frame (m/s).
    cells : (nc, 2) int array
        The nodes of each element.
    l0 : (nc,) array
        Material lengths, m.
    point_mass : (n,) array
        Point masses at the nodes (satellites, end masses), kg.
    fixed : (n,) bool array
        Nodes that do not move (a prescribed body at rest in the frame).
    params : array
        :func:`tts_petsc.physics.kernels.element.element_params` of the scene.
    max_steps : int
        The most steps a run may take (:class:`StableStepError` beyond).
    safety : float
        The fraction of the stable limit the steps use (:data:`SAFETY`), in (0, 1).
    p : (n,) array, optional
        Material coordinates of the nodes, m (default: the cumulative l0 from 0).
    climbers : (cnode, ctable[, jumps]), optional
        The node of each climber (q,) and its row of
        :func:`tts_petsc.physics.profiles.climber_table` (q, ROW): those nodes move along the
        tether on their paths (:mod:`.ale`), :attr:`drive` holds their drive forces and
        :attr:`work` the drive work; ``jumps``, the speed jumps' table (its climber column the
        row in ``cnode``), books the impulses' work.
    t : float
        The time of the state, s.
    scheme : str
        ``"verlet"`` (kick-drift-kick, symplectic: the default) or ``"rk4"`` (classical
        Runge-Kutta, :mod:`.rk4`, for comparison), both at the same stable step.
    """

    def __init__(self, x, u, cells, l0, point_mass, fixed, params, max_steps=10 ** 8, safety=SAFETY, p=None,
                 climbers=None, t=0.0, scheme="verlet"):
        if not 0.0 < safety < 1.0:
            raise ValueError(f"safety = {safety!r}: the fraction of the stable step must lie in (0, 1)")
        self.safety = float(safety)
        if scheme not in SCHEMES:
            raise ValueError(f"scheme = {scheme!r}: one of {', '.join(SCHEMES)}")
        self.scheme = scheme
        self.x = np.ascontiguousarray(x, dtype=float).copy()
        self.u = np.ascontiguousarray(u, dtype=float).copy()
        self.cells = np.ascontiguousarray(cells, dtype=np.int64)
        self.l0 = np.ascontiguousarray(l0, dtype=float)
        self.fixed = np.ascontiguousarray(fixed, dtype=np.int8)
        self.params = np.ascontiguousarray(params, dtype=float)
        n = len(self.x)
        self.point_mass = np.ascontiguousarray(point_mass, dtype=float).copy()
        self.mass = np.empty(n)
        lumped_masses(n, self.cells, self.l0, float(self.params[MU_L]), self.point_mass, self.mass)
        self.p = np.r_[0.0, np.cumsum(self.l0)] if p is None else np.ascontiguousarray(p, dtype=float).copy()
        self.rate = np.zeros(n)             # dp/dt of each node (0 at normal nodes), m/s
        self.t = float(t)
        if climbers is None or len(climbers[0]) == 0:
            self.cnode = np.zeros(0, dtype=np.int64)
            self.ctable = np.zeros((0, 8))
        else:
            self.cnode = np.ascontiguousarray(climbers[0], dtype=np.int64)
            self.ctable = np.ascontiguousarray(climbers[1], dtype=float)
            self.l0 = self.l0.copy()
        c = self.cnode
        self.near = np.unique(np.r_[c - 1, c, c + 1]).astype(np.int64)      # masses or b that move
        self.moving_cells = np.unique(np.r_[c - 1, c]).astype(np.int64)     # elements with a moving node
        self.drive = np.zeros(len(c))       #: drive force lambda of each climber (:mod:`.ale` L5), N
        #: the climbers' speed jumps (:func:`tts_petsc.physics.profiles.jump_table`, climber column the
        #: row in ``cnode``)
        self.jumps = np.zeros((0, 4)) if climbers is None or len(climbers) < 3 else np.asarray(climbers[2], float)
        self.work = 0.0                     #: the drive work of the steps taken, sum_j int lambda_j w_j dt, J
        self.acc = np.zeros_like(self.x)
        if len(c):
            self._set_paths(self.t)
        self.eps_max = self._forces()
        self._drive_forces()
        self.steps = 0
        self.max_steps = int(max_steps)
        self._constants = {}
        self._stable_step = None            # (l0, mass, step) of a chain whose step is constant

    @property
    def climbers(self) -> bool:
        return len(self.cnode) > 0

    def _set_paths(self, t, l0=None, mass=None):
        ale.set_paths(float(t), self.ctable, self.cnode, self.p, self.rate, self.l0 if l0 is None else l0,
                      self.mass if mass is None else mass, self.point_mass, float(self.params[MU_L]))

    def _forces(self):
        return ale.forces(self.x, self.u, self.acc, self.cells, self.l0, self.mass, self.rate, self.fixed,
                          self.params, self.moving_cells)

    @property
    def velocity_forces(self) -> bool:
        """Whether the stored forces depend on the velocities (damping, or a climber's mass flow)."""
        return self.climbers or float(self.params[ETA]) > 0.0

    def state_forces(self):
        """The stored forces and drive forces of the state alone (x, u at t): the kicks' forces are
        taken at the half-step velocity, so an interval starts from them anew and a restart or
        a rebuilt chain continues as the run itself does (nothing to do without velocity forces)."""
        if self.velocity_forces:
            self._forces()
            self._drive_forces()

    def _drive_forces(self):
        if self.climbers:
            ale.drive_forces(self.t, self.x, self.u, self.acc, self.cells, self.l0, self.mass, self.rate,
                             self.params, self.ctable, self.cnode, self.drive)

    def stable_step(self, eps_max=None, times=()):
        """The step the chain is advanced with, s: ``safety`` times :func:`stable_step`, the
        smallest over now and the climbers' places at ``times`` (s).  Without climbers and with
        the engineering law it depends on nothing that changes (the lengths, masses and fixed
        nodes are the chain's for its life: a divide or merge builds a new chain), so it is
        computed once."""
        eps = self.eps_max if eps_max is None else eps_max
        constant = not self.climbers and int(self.params[STRAIN]) != GREEN
        cached = self._stable_step
        if constant and cached is not None and cached[0] is self.l0 and cached[1] is self.mass:
            return cached[2]
        h = stable_step(self.cells, self.l0, self.mass, self.fixed, self.params, eps)
        if constant:
            self._stable_step = (self.l0, self.mass, self.safety * h)
        if self.climbers:
            p, rate = self.p.copy(), self.rate.copy()
            l0, mass = self.l0.copy(), self.mass.copy()
            for t in times:
                self._set_paths(t, l0, mass)
                if np.all(l0 > 0.0):        # (else past a climber's next node: remeshed before then)
                    h = min(h, stable_step(self.cells, l0, mass, self.fixed, self.params, eps))
            self.p[:], self.rate[:] = p, rate
        return self.safety * h

    def substeps(self, interval, eps_max=None):
        """(n, h): the equal sub-steps of an output interval (s) at the stable step (with
        climbers, the smaller of the limits at its start and its end: their elements' lengths
        are monotonic in between)."""
        limit = self.stable_step(eps_max, (self.t + interval,))
        n = max(1, math.ceil(interval / limit * (1.0 - 1e-9)))   # no extra step of round-off
        return n, interval / n

    def check_budget(self, t_end, dt_out):
        """Refuse (:class:`StableStepError`) a run to t_end (s) in intervals dt_out that needs more
        than ``max_steps`` steps, naming the count and the limit."""
        intervals = math.ceil(round((t_end - self.t) / dt_out, 9))
        h = self.stable_step(times=np.linspace(self.t, t_end, 65) if self.climbers else ())
        n = max(1, math.ceil(dt_out / h * (1.0 - 1e-9)))
        h = dt_out / n
        total = n * intervals
        if total > self.max_steps:
            raise StableStepError(
                f"the explicit stable step is {h:.3g} s (shortest element over the axial wave speed), so "
                f"{t_end - self.t:g} s need {total:.3g} steps, above the cap {self.max_steps:.3g}: use "
                f"tether.mass = \"consistent\" (implicit steps) for this scene")

    def advance(self, interval):
        """Advance by one output interval (s) in n equal stable sub-steps, one compiled call (again
        from the start with a shorter step if the Green strain outgrew the step's assumption).
        Returns n."""
        self.state_forces()
        eps_assumed = self.eps_max
        while True:
            n, h = self.substeps(interval, eps_assumed)
            saved = (self.x.copy(), self.u.copy(), self.acc.copy())
            drive, work = self.drive.copy(), np.zeros(len(self.cnode))
            rot, A, B = self._drift(h)
            if self.scheme == "rk4":
                eps = rk4.advance_rk4(self.x, self.u, self.acc, n, self.t, h, self.cells, self.l0, self.mass,
                                      self.point_mass, self.p, self.rate, self.fixed, self.params, self.ctable,
                                      self.cnode, self.moving_cells, self.jumps, drive, work)
            elif self.climbers:
                eps = ale.advance_ale(self.x, self.u, self.acc, n, self.t, 0, h, self.cells, self.l0, self.mass,
                                      self.point_mass, self.p, self.rate, self.fixed, self.params, rot, A, B,
                                      self.ctable, self.cnode, self.near, self.moving_cells, self.jumps, drive,
                                      work, 0, len(self.cells))
            else:
                eps = advance(self.x, self.u, self.acc, n, h, self.cells, self.l0, self.mass, self.fixed,
                              self.params, rot, A, B)
            if not np.all(np.isfinite(self.x)):
                raise FloatingPointError(f"explicit steps: non-finite state after t = {self.t:g} s (h = {h:.3g} s)")
            if self.substeps(interval, eps)[0] <= n or int(self.params[STRAIN]) != GREEN:
                break
            self.x, self.u, self.acc = saved
            if self.climbers:
                self._set_paths(self.t)
            eps_assumed = eps
        self.eps_max = eps
        self.t += interval
        self.steps += n
        self.drive[:] = drive if self.climbers else 0.0
        self.work += float(work.sum())
        return n

    def momentum(self):
        """The total linear momentum (inertial, in the rotating axes) of :mod:`.ale` (L2), kg m/s."""
        return ale.momentum(self.x, self.u, self.mass, self.rate, self.params)

    def _drift(self, h):
        key = float(h)
        if key not in self._constants:
            if len(self._constants) > 8:
                self._constants.clear()
            self._constants[key] = drift_constants(self.params, h)
        return self._constants[key]

    def energies(self):
        """(kinetic, strain, gravity, centrifugal) in J (:func:`.kernels.energies`; with climbers
        the kinetic energy is (L1) of :mod:`.ale`, from the velocities relative to the frame)."""
        kinetic, strain, gravity, centrifugal = energies(self.x, self.u, self.cells, self.l0, self.mass, self.fixed,
                                                         self.params)
        if self.climbers:
            kinetic += ale.kinetic_correction(self.x, self.u, self.cells, self.l0, self.rate, self.params,
                                              self.moving_cells)
        return kinetic, strain, gravity, centrifugal

    def fixed_gravity_energy(self):
        """sum m_i phi(X_i) over the fixed nodes (constant; :meth:`energies` leaves them out), J."""
        from ..physics.kernels.element import GRAVITY, ORIGIN
        from ..physics.kernels.gravity import gravity_points
        fixed = self.fixed != 0
        if not fixed.any():
            return 0.0
        X = np.ascontiguousarray(self.x[fixed] + self.params[ORIGIN:ORIGIN + 3])
        phi = gravity_points(np.ascontiguousarray(self.params[GRAVITY:ORIGIN]), X, 0)[0]
        return float(np.dot(self.mass[fixed], phi))

    def energy(self):
        """The Jacobi integral the steps keep, J (the total energy in an inertial frame)."""
        return float(sum(self.energies()))
