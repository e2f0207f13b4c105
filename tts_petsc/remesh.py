"""Dividing and merging elements next to climbers (paper Sec. II.D): criteria and state transfer.

Pure functions on a node list and a node-ordered absolute state (n_nodes, 9), and the
:class:`Planner` the driver asks after each step; the driver rebuilds the DMPlex, vectors,
matrices and TS from their result.

* Divide: the element behind a climber (growing) is longer than L_max: a normal node is inserted
  at distance L_s from its far node, with the state of the material point there: position by
  linear interpolation, velocity = the material velocity (1 - s) U_a + s U_b with
  U = V - w X' (the convective term of NOTES; interpolating nodal velocities would miss it).
  Exact: strain and kinetic energy are unchanged (a straight element split at a material point).
* Merge: the element ahead of a climber (shrinking) is shorter than L_min and its far node is a
  normal node within delta_e of the line through its neighbours: that node is removed.  The
  velocity of the node before it is then corrected so that the tether's linear momentum is
  unchanged: otherwise the removed node's (transverse) velocity defect dv changes the kinetic
  energy at first order, V_orbit . rho A l dv (tens of joules at 7.8 km/s for dv ~ 1 mm/s), and
  the change would depend on the frame.  What remains is the energy the removed kink and its
  velocity defect held: of order (E A / l) delta_e^2 + rho A l dv^2.  If the
  element becomes shorter than a quarter of L_min before the kink is small enough, the node is
  removed anyway (a "forced" merge): the element length must not reach zero.

No chatter: a new element after a divide has length L_max - L_s > L_min, and after a merge
L_s + L_min < L_max (with the paper's ratios), so the same node is never divided and merged back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .layout import CLIMBER, NORMAL, P_DOF, V_DOFS, W_DOF, X_DOFS, NodeList, element_arrays
from .physics import element as el


@dataclass(frozen=True)
class Action:
    kind: str                 #: "divide", "merge" or "forced-merge"
    element: int              #: divide: element index to split; merge: node index to remove
    material: float           #: material coordinate of the inserted or removed node, m


#: Nodes on either side of a climber that :func:`plan` reads.
PLAN_REACH = 2


def plan_rows(nodes: NodeList) -> np.ndarray:
    """Sorted indices of the nodes :func:`plan` reads: each climber's node and :data:`PLAN_REACH`
    nodes on either side (so that a run gathers these rows only, not the whole tether)."""
    climbers = np.flatnonzero(nodes.kind == CLIMBER)
    near = (climbers[:, None] + np.arange(-PLAN_REACH, PLAN_REACH + 1)).ravel()
    return np.unique(near[(near >= 0) & (near < nodes.count)])


class NodeRows:
    """Some rows of a node-ordered state: ``rows[k]`` is node ``index[k]``'s (``index`` sorted);
    ``self[i, dofs]`` reads node i's dofs as the whole (n, 9) array would, and a node that is
    not held raises KeyError."""

    def __init__(self, index, rows, position=None):
        self.index = np.asarray(index)
        self.rows = rows
        #: row of each node held (pass :meth:`positions` of the same index to reuse it)
        self.position = self.positions(self.index) if position is None else position

    @staticmethod
    def positions(index) -> dict:
        """{node: row} for the sorted node indices ``index``."""
        return {int(node): k for k, node in enumerate(index)}

    def __getitem__(self, key):
        node, dofs = key
        try:
            return self.rows[self.position[node], dofs]
        except KeyError:
            raise KeyError(f"node {node} is not among the rows held ({self.index.tolist()})") from None


def plan(nodes: NodeList, state, remesh, climbers):
    """The first divide or merge the current state calls for, or None.

    ``state``: the node-ordered (n, 9) state, or a :class:`NodeRows` holding at least the rows
    of :func:`plan_rows` (positions in any frame: lengths, w and kink distances are invariant)."""
    for i in np.flatnonzero(nodes.kind == CLIMBER):
        sign = climbers[nodes.climber[i]].sign
        moving = state[i, W_DOF] != 0.0
        behind, ahead = (i + 1, i - 1) if sign < 0 else (i - 1, i + 1)
        p_i = state[i, P_DOF]
        # Divide the growing element behind the climber.
        length_behind = abs(state[behind, P_DOF] - p_i)
        if moving and length_behind > remesh.max_length:
            p_new = state[behind, P_DOF] + sign * remesh.standard_length
            return Action("divide", min(i, behind), float(p_new))
        # Merge the shrinking element ahead into the next one.
        length_ahead = abs(state[ahead, P_DOF] - p_i)
        far = ahead + (ahead - i)
        if moving and nodes.kind[ahead] == NORMAL and 0 <= far < nodes.count and length_ahead < remesh.min_length:
            if kink_distance(state[far, X_DOFS], state[ahead, X_DOFS], state[i, X_DOFS]) <= remesh.tolerance:
                return Action("merge", int(ahead), float(state[ahead, P_DOF]))
            if length_ahead < 0.25 * remesh.min_length:
                return Action("forced-merge", int(ahead), float(state[ahead, P_DOF]))
    return None


class Planner:
    """Asks :func:`plan` after each step whether the mesh must be divided or merged next to a
    climber (the driver applies the action before the next step), gathering only the rows the
    plan reads (:func:`plan_rows`), in the rotating frame: lengths, w and kink distances are
    rotation-invariant.  ``remesh``: the scene's ``[remesh]``; ``climbers``: its climbers."""

    def __init__(self, remesh, climbers):
        self.remesh, self.climbers = remesh, climbers
        self._rows_for = None           # (node list, mesh) the rows below are for

    def action(self, nodes: NodeList, mesh, U, reference):
        """The :class:`Action` the state in the global vector ``U`` of ``mesh`` (displacements
        from ``reference``, the (n, 3) rotating-frame positions) calls for, or None
        (collective)."""
        if self._rows_for is None or self._rows_for[0] is not nodes or self._rows_for[1] is not mesh:
            # a new mesh: a new node list, new owners
            self._rows_for, self._rows = (nodes, mesh), plan_rows(nodes)
            self._positions = NodeRows.positions(self._rows)
            self._owned = mesh.owned_rows(self._rows)
        rows = mesh.gather_rows(U, self._rows, self._owned)
        rows[:, X_DOFS] += reference[self._rows]
        return plan(nodes, NodeRows(self._rows, rows, self._positions), self.remesh, self.climbers)


def kink_distance(X_prev, X_node, X_next):
    """Distance of X_node from the straight line through X_prev and X_next, m."""
    (d0, d1, d2), (r0, r1, r2) = (X_next - X_prev).tolist(), (X_node - X_prev).tolist()
    c0, c1, c2 = d1 * r2 - d2 * r1, d2 * r0 - d0 * r2, d0 * r1 - d1 * r0     # d x r, on floats
    return math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) / math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


def divide(nodes: NodeList, state, element: int, p_new: float):
    """Insert a normal node at material coordinate p_new inside ``element`` (module doc)."""
    a, b = element, element + 1
    pa, pb = state[a, P_DOF], state[b, P_DOF]
    s = (p_new - pa) / (pb - pa)
    if not 0.0 < s < 1.0:
        raise ValueError(f"divide at p = {p_new} outside element [{pa}, {pb}]")
    e = (state[b, X_DOFS] - state[a, X_DOFS]) / (pb - pa)
    Ua = state[a, V_DOFS] - state[a, W_DOF] * e
    Ub = state[b, V_DOFS] - state[b, W_DOF] * e
    row = np.zeros(state.shape[1])
    row[X_DOFS] = (1 - s) * state[a, X_DOFS] + s * state[b, X_DOFS]
    row[V_DOFS] = (1 - s) * Ua + s * Ub
    row[P_DOF] = p_new
    new_state = np.insert(state, b, row, axis=0)
    new_nodes = NodeList(material=np.insert(nodes.material, b, p_new),
                         kind=np.insert(nodes.kind, b, NORMAL),
                         climber=np.insert(nodes.climber, b, -1))
    return new_nodes, new_state


def total_momentum(mu_l, node_mass, state):
    """Linear momentum of the tether material and the lumped masses, kg m/s."""
    q, v = element_arrays(state)
    return el.momentum(mu_l, q, v).sum(0) + (node_mass[:, None] * state[:, V_DOFS]).sum(0)


def merge(nodes: NodeList, state, node: int, mu_l, node_mass, toward: int):
    """Remove the normal node ``node``; correct the velocity of its neighbour on the far side
    (``toward`` = -1 or +1: the side away from the climber) so that momentum is conserved."""
    if nodes.kind[node] != NORMAL:
        raise ValueError(f"only normal nodes are merged away, not node {node}")
    keep = np.ones(nodes.count, dtype=bool)
    keep[node] = False
    P_before = total_momentum(mu_l, node_mass, state)
    new_state = state[keep].copy()
    new_mass = node_mass[keep]
    k = node + toward if toward < 0 else node      # index of the far neighbour after removal
    P_after = total_momentum(mu_l, new_mass, new_state)
    p = new_state[:, P_DOF]
    weight = new_mass[k] + 0.5 * mu_l * ((p[k] - p[k - 1]) if k > 0 else 0.0) \
        + 0.5 * mu_l * ((p[k + 1] - p[k]) if k + 1 < len(p) else 0.0)
    new_state[k, V_DOFS] += (P_before - P_after) / weight
    return (NodeList(material=nodes.material[keep], kind=nodes.kind[keep], climber=nodes.climber[keep]),
            new_state)


def apply(action: Action, nodes: NodeList, state, mu_l, node_mass):
    if action.kind == "divide":
        return divide(nodes, state, action.element, action.material)
    i = action.element
    climber_side = +1 if i + 1 < nodes.count and nodes.kind[i + 1] == CLIMBER else -1
    return merge(nodes, state, i, mu_l, node_mass, -climber_side)
