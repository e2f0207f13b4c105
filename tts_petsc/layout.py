"""The shared vocabulary of the discretisation, without PETSc: node kinds, the dof layout of a
node, the node list and the element view of a node-ordered state.

A node carries 9 dofs (README "Outputs", paper Eq. 22): position X (3, m), velocity V (3, m/s),
material coordinate p (m), its rate w = dp/dt (m/s) and the Lagrange multiplier lambda (N) of the
node's material-coordinate constraint (C1 of Eq. 20 for a climber's moving node, C2 of Eq. 21 for
a normal node).  A *node-ordered state* is an (n_nodes, 9) array in tether order (p increasing
from the main satellite).  An element joins nodes k and k+1; its coordinates are
``q = (X_a, X_b, p_a, p_b)`` and velocities ``v = (V_a, V_b, w_a, w_b)`` (local order of
:mod:`tts_petsc.physics.element`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .physics.element import XB

DOFS_PER_NODE = 9
#: Named places of a node's dofs inside its 9-dof block.
X_DOFS = slice(0, 3)      #: position, m
V_DOFS = slice(3, 6)      #: velocity, m/s
P_DOF = 6                 #: material coordinate p, m
W_DOF = 7                 #: material rate w = dp/dt, m/s
LAMBDA_DOF = 8            #: multiplier lambda, N
STATE_DOFS = 8            #: dofs of the field ``state`` (X, V, p, w); ``multiplier`` is the 9th

MAIN, SUB, NORMAL, CLIMBER = 0, 1, 2, 3


@dataclass(frozen=True)
class NodeList:
    """Global description of the nodes in tether order (p increasing from the main satellite)."""
    material: np.ndarray      #: (n+1,) material coordinates at creation, m
    kind: np.ndarray          #: (n+1,) MAIN, SUB, NORMAL or CLIMBER
    climber: np.ndarray       #: (n+1,) climber index at CLIMBER nodes, -1 elsewhere

    @property
    def count(self) -> int:
        return len(self.material)

    def climber_nodes(self) -> np.ndarray:
        """Node index of each climber, indexed by climber number."""
        nodes = np.flatnonzero(self.kind == CLIMBER)
        return nodes[np.argsort(self.climber[nodes])]

    def to_arrays(self) -> dict:
        """Plain arrays (for checkpoints): ``NodeList.from_arrays(nodes.to_arrays()) == nodes``."""
        return {"material": np.asarray(self.material, float), "kind": np.asarray(self.kind, np.int64),
                "climber": np.asarray(self.climber, np.int64)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> NodeList:
        return cls(material=np.asarray(arrays["material"], float), kind=np.asarray(arrays["kind"], np.int64),
                   climber=np.asarray(arrays["climber"], np.int64))


def element_arrays(state):
    """Element coordinates q (ne, 8) and velocities v (ne, 8) of a node-ordered state (n, 9)."""
    a, b = state[:-1], state[1:]
    q = np.concatenate([a[:, X_DOFS], b[:, X_DOFS], a[:, P_DOF:P_DOF + 1], b[:, P_DOF:P_DOF + 1]], axis=1)
    v = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, W_DOF:W_DOF + 1], b[:, W_DOF:W_DOF + 1]], axis=1)
    return q, v


def precise_element_coordinates(displaced, reference):
    """Element coordinates q with the position difference formed as (O_b - O_a) + (x_b - x_a)
    from node displacements x (the X dofs of ``displaced``) and reference positions O (n, 3), m:
    the strain of a short element is then resolved from small numbers, and X_a is the
    displacement of node a (element coordinates relative to O_a)."""
    q, _ = element_arrays(displaced)
    q[:, XB] += reference[1:] - reference[:-1]
    return q
