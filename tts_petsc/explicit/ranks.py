r"""The lumped-mass chain on several MPI ranks: each rank steps the nodes it owns and takes the
state of its neighbours' boundary nodes from them (a ghost layer), so that the explicit steps of
:mod:`.chain` run in parallel and give the one-rank answer to the last bit.

Partition.  The mesh (:class:`tts_petsc.mesh.TetherMesh`, SIMPLE partitioner) gives each rank a
contiguous run [lo, hi) of nodes in tether order (checked).  A rank keeps a *window* of the chain:
its nodes and ``w`` ghost nodes on each side that has a neighbour, with every element between
them.  Node i's force is (0 - f_{i-1}) - f_i (its two elements, in element order) on one rank and
in a window alike, and every other operation of a step is per node: a window steps its nodes
exactly as the whole chain does, as long as the nodes it needs are up to date.

Ghost layer.  A step of node i needs nodes i - 1 and i + 1 after their drift, so after s steps
without news from the neighbours a window is right on all but its outer s nodes: with ``w``
ghosts a side it takes up to ``w`` compiled steps (:func:`advance_window`) between two exchanges,
in which each rank sends the (x, u, acc) of its ``w`` outer owned nodes to each neighbour and
receives its ghosts' (two ``Sendrecv``, MPI subarray types over the window's stacked state, no
copies).  ``w = 1`` is one exchange a step; a wider layer trades 2 w nodes of repeated work a
step for fewer exchanges (:data:`GHOST_WIDTH`, measured there).

Climbers (:mod:`.ale`).  A climber's p and w follow its path, so every rank whose window holds
the climber's node and both its neighbours moves it there itself (the lengths of its two
elements, the masses of its node and neighbours); nothing of it is exchanged.  Near a climber a
step reaches two nodes out (the climber's velocity takes b of (L2) from both neighbours' new
positions, and the forces on its neighbours take the climber's velocity), so with climbers a
window takes (w - 1) // 2 steps between two exchanges, which keeps its owned nodes and its
innermost ghost (the neighbours of an owned climber, for its drive force) right; w >= 3.  The
rank that owns a climber's node books its drive force and drive work; the work is summed over
the ranks each output interval.

Collective per output interval: one ``Allreduce`` of (the largest Green strain over the elements
each rank owns, a non-finite flag), so the sub-step count of the next interval and a blow-up
(:class:`FloatingPointError`) are every rank's, and with climbers one of the drive work; before
the steps, one of the sub-step count, which every rank must share (:meth:`RankWindow._agree_on`).  The step length comes from the whole chain,
which every rank holds (:class:`~.chain.LumpedChain`, built from the gathered state once per
mesh; its stable step, budget and energies are the one-rank ones).
"""
from __future__ import annotations

import numpy as np

from ..layout import DOFS_PER_NODE, LAMBDA_DOF, P_DOF, V_DOFS, W_DOF, X_DOFS
from ..physics.kernels.element import GREEN, MU_L, OMEGA, STRAIN
from ..physics.kernels.jit import jit
from ..physics.profiles import JUMP_CLIMBER
from . import ale
from .kernels import _drift, _kick, force_pass, green_eps_range
from ..stepping import SolverError
from .simulation import LumpedTS

#: Ghost nodes a side (at most; no more than the fewest nodes a rank owns), so compiled steps
#: between two exchanges.  A wider layer repeats 2 w nodes of work a step and exchanges w times
#: less often.  Measured on 2 ranks (python -m tts_petsc.bench.lumped_ranks_probe, a 2-core
#: machine at load 12-15, best of 5 x 400 sub-steps; wall us a sub-step for w = 1 / 8 / 32):
#: N = 100: 84 / 5.5 / 2.9; N = 1000: 166 / 495 / 236; N = 10000: 8048 / 4110 / 1953.  Under
#: load a rank waits a time slice for its neighbour at each exchange, so fewer exchanges win;
#: on an idle machine an exchange is a few us and the 2 w nodes cost ~0.05 us each, which any
#: w from 8 to 32 keeps below 10 % of a step from N ~ 1000.
GHOST_WIDTH = 32


@jit
def advance_window(x, u, acc, steps, h, cells, l0, mass, fixed, params, rot, A, B, e_lo, e_hi):
    """``steps`` kick-drift-kick steps of length h (s) of a window, in place (as
    :func:`.kernels.advance`); returns the largest max(eps, 0) of the Green law over the elements
    [e_lo, e_hi) (those the rank owns; 0 for the engineering law)."""
    wz = params[OMEGA + 2]
    green = params[STRAIN] == GREEN
    eps_max = 0.0
    for _ in range(steps):
        _kick(u, acc, fixed, 0.5 * h)
        _drift(x, u, fixed, h, wz, rot, A, B)
        force_pass(x, u, cells, l0, mass, fixed, params, acc)
        if green:
            eps_max = max(eps_max, green_eps_range(x, cells, l0, e_lo, e_hi))
        _kick(u, acc, fixed, 0.5 * h)
    return eps_max


def owned_range(mesh):
    """(lo, hi, ranges): the run of nodes [lo, hi) this rank owns and every rank's (None for a rank
    without nodes), collective.  Raises ValueError unless they are contiguous runs that tile the
    chain in rank order."""
    owned = np.sort(mesh.owned_nodes)
    mine = None if not len(owned) else (int(owned[0]), int(owned[-1]) + 1)
    contiguous = mine is None or len(owned) == mine[1] - mine[0]
    gathered = mesh.comm.tompi4py().allgather((mine, contiguous))
    ranges = [r for r, _ in gathered]
    runs = [r for r in ranges if r is not None]
    if not all(c for _, c in gathered) or [r[0] for r in runs] != [0] + [r[1] for r in runs[:-1]] \
            or runs[-1][1] != mesh.nodes.count:
        raise ValueError(f"lumped chain on {len(ranges)} ranks: the ranks' nodes are not contiguous runs in "
                         f"tether order ({ranges})")
    return (mine or (0, 0)) + (ranges,)


class RankWindow:
    """One rank's part of a :class:`~.chain.LumpedChain` (module docstring) and its exchanges.

    Parameters
    ----------
    chain : LumpedChain
        The whole chain (the same on every rank); the window copies its part of the state.
    mesh : TetherMesh
        The distributed mesh (its owned nodes and communicator).
    width : int
        Ghost nodes a side at most (:data:`GHOST_WIDTH`).
    """

    def __init__(self, chain, mesh, width=GHOST_WIDTH):
        from mpi4py import MPI
        n = len(chain.x)
        if not np.array_equal(chain.cells, np.c_[np.arange(n - 1), np.arange(1, n)]):
            raise ValueError("lumped chain on several ranks: its elements must join nodes k and k + 1")
        if chain.params[OMEGA] != 0.0 or chain.params[OMEGA + 1] != 0.0:
            raise ValueError("lumped steps: the frame must rotate about z")
        self.chain, self.comm = chain, mesh.comm.tompi4py()
        self.lo, self.hi, ranges = owned_range(mesh)
        me = self.comm.rank
        active = [r for r, span in enumerate(ranges) if span is not None]
        width = max(1, min([int(width)] + [ranges[r][1] - ranges[r][0] for r in active]))
        if chain.climbers and width < 3 and len(active) > 1:
            raise ValueError(f"lumped chain with climbers on {len(ranges)} ranks: a rank owns "
                             f"{width} node(s), and a climber's steps need at least 3 a rank; use fewer ranks")
        at = active.index(me) if me in active else None
        self.left = active[at - 1] if at is not None and at > 0 else MPI.PROC_NULL
        self.right = active[at + 1] if at is not None and at + 1 < len(active) else MPI.PROC_NULL
        self.width = width
        #: steps between two exchanges, the same on every rank (module docstring)
        self.steps_per_exchange = (width - 1) // 2 if chain.climbers else width
        wl = width if self.left != MPI.PROC_NULL else 0
        wr = width if self.right != MPI.PROC_NULL else 0
        self.g0, g1 = self.lo - wl, self.hi + wr            # the window: nodes [g0, g1)
        m = g1 - self.g0
        self.own = slice(wl, wl + self.hi - self.lo)        # the owned nodes in the window
        # x, u, acc stacked: one array, each field a C-contiguous (m, 3) view for the kernels.
        self.state = np.zeros((3, m, 3))
        self.state[0], self.state[1], self.state[2] = chain.x[self.g0:g1], chain.u[self.g0:g1], chain.acc[self.g0:g1]
        self.x, self.u, self.acc = self.state
        self.cells = np.ascontiguousarray(np.c_[np.arange(m - 1), np.arange(1, m)], dtype=np.int64)
        # Copies, not views: a window moves its climbers in its own l0 and mass (its outer ghost's
        # mass short of the element outside it), which must not reach the whole chain's.
        self.l0 = chain.l0[self.g0:max(g1 - 1, self.g0)].copy()
        self.mass = chain.mass[self.g0:g1].copy()
        self.fixed = np.ascontiguousarray(chain.fixed[self.g0:g1])
        self.elements = (wl, wl + min(self.hi, n - 1) - self.lo) if m else (0, 0)   # owned: k in [lo, hi)
        self._climbers(chain, g1)
        self._types = self._exchange_types(MPI, m, wl, wr)
        self._flags = np.zeros(2)
        self._counts = np.zeros(2, dtype=np.int64)

    def _climbers(self, chain, g1):
        """The climbers the window moves itself: those whose node and both neighbours are in it,
        in window numbering, with their rows of the chain's tables; ``owned_climbers`` marks the
        ones whose node this rank owns (it books their drive force and work)."""
        g0 = self.g0
        inside = np.flatnonzero((chain.cnode >= g0 + 1) & (chain.cnode <= g1 - 2))
        self.climber_rows = inside                          # their rows in the chain's cnode
        self.cnode = np.ascontiguousarray(chain.cnode[inside] - g0, dtype=np.int64)
        self.ctable = np.ascontiguousarray(chain.ctable[inside])
        self.owned_climbers = (chain.cnode[inside] >= self.lo) & (chain.cnode[inside] < self.hi)
        self.p = chain.p[g0:g1].copy()
        self.rate = np.zeros(g1 - g0)
        self.rate[self.cnode] = chain.rate[chain.cnode[inside]]
        self.point_mass = np.ascontiguousarray(chain.point_mass[g0:g1])
        c = self.cnode
        self.near = np.unique(np.r_[c - 1, c, c + 1]).astype(np.int64)
        self.moving_cells = np.unique(np.r_[c - 1, c]).astype(np.int64)
        local = np.full(len(chain.cnode) + 1, -1)          # the window's row of each chain row (and of -1)
        local[inside] = np.arange(len(inside))
        rows = local[chain.jumps[:, JUMP_CLIMBER].astype(int)]
        self.jumps = np.ascontiguousarray(chain.jumps[rows >= 0], dtype=float)
        self.jumps[:, JUMP_CLIMBER] = rows[rows >= 0]
        self.drive = np.ascontiguousarray(chain.drive[inside])
        self._work = np.zeros(len(inside))

    def _exchange_types(self, MPI, m, wl, wr):
        """The four regions of the stacked state an exchange moves, as MPI buffer specifications:
        (send left, receive left, send right, receive right)."""
        made = []

        def region(start, count):
            if count == 0 or m == 0:
                return [self.state, 0, MPI.DOUBLE]
            kind = MPI.DOUBLE.Create_subarray([3, m, 3], [3, count, 3], [0, start, 0]).Commit()
            made.append(kind)
            return [self.state, 1, kind]
        own0, own1 = self.own.start, self.own.stop
        types = (region(own0, wl), region(0, wl), region(own1 - wr, wr), region(own1, wr))
        self._committed = made
        return types

    def exchange(self):
        """The ghosts' (x, u, acc) from the neighbours' outer owned nodes (collective with them)."""
        send_left, recv_left, send_right, recv_right = self._types
        self.comm.Sendrecv(send_right, dest=self.right, recvbuf=recv_left, source=self.left)
        self.comm.Sendrecv(send_left, dest=self.left, recvbuf=recv_right, source=self.right)

    def _state_forces(self):
        """The stored forces of the state alone, as :meth:`.chain.LumpedChain.state_forces`: after
        an exchange (the ghosts' x, u right), those of the owned nodes; the ghosts' come with the
        next exchange."""
        chain = self.chain
        if not chain.velocity_forces or not len(self.x):
            return
        self.exchange()
        ale.forces(self.x, self.u, self.acc, self.cells, self.l0, self.mass, self.rate, self.fixed, chain.params,
                   self.moving_cells)
        if len(self.cnode):
            ale.drive_forces(chain.t, self.x, self.u, self.acc, self.cells, self.l0, self.mass, self.rate,
                             chain.params, self.ctable, self.cnode, self.drive)

    def _steps(self, done, steps, h, rot, A, B):
        """``steps`` compiled steps of the window from sub-step ``done``; the largest Green strain
        of its owned elements."""
        chain = self.chain
        if not chain.climbers:
            return advance_window(self.x, self.u, self.acc, steps, h, self.cells, self.l0, self.mass, self.fixed,
                                  chain.params, rot, A, B, *self.elements)
        return ale.advance_ale(self.x, self.u, self.acc, steps, chain.t, done, h, self.cells, self.l0, self.mass,
                               self.point_mass, self.p, self.rate, self.fixed, chain.params, rot, A, B, self.ctable,
                               self.cnode, self.near, self.moving_cells, self.jumps, self.drive, self._work,
                               *self.elements)

    def advance(self, interval):
        """Advance by one output interval (s) in the whole chain's n equal sub-steps, as
        :meth:`.chain.LumpedChain.advance` does on one rank (collective).  Returns n."""
        from mpi4py import MPI
        chain = self.chain
        self._state_forces()
        eps_assumed = chain.eps_max
        saved, drive = self.state.copy(), self.drive.copy()
        while True:
            n, h = chain.substeps(interval, eps_assumed)
            self._agree_on(n)
            rot, A, B = chain._drift(h)
            self._work[:] = 0.0
            done, eps = 0, 0.0
            while done < n and len(self.x):           # (a rank without nodes only joins the reduction)
                self.exchange()
                steps = min(self.steps_per_exchange, n - done)
                eps = max(eps, self._steps(done, steps, h, rot, A, B))
                done += steps
            self._flags[0] = eps
            self._flags[1] = 0.0 if np.all(np.isfinite(self.x[self.own])) else 1.0
            self.comm.Allreduce(MPI.IN_PLACE, self._flags, op=MPI.MAX)
            eps = float(self._flags[0])
            if self._flags[1]:
                raise FloatingPointError(f"explicit steps: non-finite state after t = {chain.t:g} s (h = {h:.3g} s)")
            if chain.substeps(interval, eps)[0] <= n or int(chain.params[STRAIN]) != GREEN:
                break
            self.state[:], self.drive[:] = saved, drive
            self._set_paths(chain.t)
            eps_assumed = eps
        chain.eps_max = eps
        if chain.climbers:
            chain.work += self.comm.allreduce(float(self._work[self.owned_climbers].sum()), op=MPI.SUM)
            end = chain.t + (n - 1) * h + h                # the last step's end, as one rank computes it
            chain._set_paths(end)                          # the whole chain's paths (stable step, energies)
        chain.t += interval
        chain.steps += n
        return n

    def _agree_on(self, n):
        """Check that every rank takes n sub-steps (collective): ranks that did not would wait on
        each other's exchanges for ever or, where their exchange counts happen to agree, step
        their nodes with different steps and write a wrong answer.  A disagreement, which only an
        error in the program can cause (every rank computes n from the same whole chain), ends
        every rank instead."""
        from mpi4py import MPI
        self._counts[0], self._counts[1] = n, -n
        self.comm.Allreduce(MPI.IN_PLACE, self._counts, op=MPI.MAX)
        if self._counts[0] != -self._counts[1]:
            raise SolverError(f"explicit steps on {self.comm.size} ranks: the ranks disagree on the sub-steps of the "
                              f"interval from t = {self.chain.t:g} s ({-int(self._counts[1])} to "
                              f"{int(self._counts[0])}): an error in the program; please report it with the scene")

    def _set_paths(self, t):
        if len(self.cnode):
            ale.set_paths(float(t), self.ctable, self.cnode, self.p, self.rate, self.l0, self.mass, self.point_mass,
                          float(self.chain.params[MU_L]))

    def store_climbers(self, arr, rows):
        """p, w and the drive force of the owned climbers into the (rows, 9) array of the solution
        vector, ``rows`` the vector's row of each owned node in node order."""
        mine = self.cnode[self.owned_climbers]
        at = rows[mine - self.own.start]
        arr[at, P_DOF] = self.p[mine]
        arr[at, W_DOF] = self.rate[mine]
        arr[at, LAMBDA_DOF] = self.drive[self.owned_climbers]

    def free(self):
        """Free the MPI types of the exchange."""
        for kind in self._committed:
            kind.Free()
        self._committed = []


class RankLumpedTS(LumpedTS):
    """:class:`~.simulation.LumpedTS` on several ranks: the TS steps this rank's window
    (:class:`RankWindow`) and writes its owned nodes; ``chain`` is the whole chain, its state
    set only when the energies are asked for."""

    def __init__(self, chain, mesh, reference, width=GHOST_WIDTH):
        super().__init__(chain, None, reference)
        self.mesh = mesh
        self.window = RankWindow(chain, mesh, width)
        w = self.window
        order = np.argsort(mesh.owned_nodes)             # rows of the owned nodes in node order
        self.rows = np.ascontiguousarray(order, dtype=np.int64)
        self.own_reference = np.ascontiguousarray(reference[w.lo:w.hi])

    def load(self, U):
        arr = U.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)[self.rows]
        own = self.window.own
        self.window.x[own] = arr[:, X_DOFS] + self.own_reference
        self.window.u[own] = arr[:, V_DOFS]

    def advance(self, h):
        self.window.advance(h)

    def store(self, arr):
        own = self.window.own
        arr[self.rows, X_DOFS] = self.window.x[own] - self.own_reference
        arr[self.rows, V_DOFS] = self.window.u[own]
        self.store_climbers(arr)

    def store_climbers(self, arr):
        self.window.store_climbers(arr, self.rows)

    def energies(self, U, rotating=False):
        """(kinetic, strain, gravity) of the whole chain in J on rank 0, None elsewhere (collective:
        the state gathered, the sums in the one-rank order)."""
        full = self.mesh.gather(U, root_only=True)
        if full is None:
            return None
        self.chain.x[:] = full[:, X_DOFS] + self.reference
        self.chain.u[:] = full[:, V_DOFS]
        return self.chain_energies(rotating)
