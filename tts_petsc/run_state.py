"""The state of a run: everything needed to continue it, as plain arrays and numbers (no PETSc).

A :class:`RunState` is what a checkpoint stores and what a sweep or a user hook reads while a run
goes on.  The solver keeps its live copy of the tether state in a distributed PETSc vector;
``RunState.nodal_state`` is the node-ordered absolute (inertial) state gathered from it at the
moments it is asked for (:meth:`tts_petsc.driver.Simulation.run_state`), while the scalars (time,
drive work, counters, output cursor) are kept current after every step by the driver.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .layout import NodeList

#: Fields of a remesh event record (README "Outputs", ``/remesh``).
REMESH_FIELDS = ("time", "kind", "material_coordinate", "energy_before", "energy_after", "nodes_after")


def output_due(time, next_output, dt):
    """Is an output due after a step that ended at ``time`` (s)?  At the step that reaches the
    next output time ``next_output`` = k ``time.output`` (a product, not an accumulated sum), to
    1 % of a step ``dt``.  The driver's steps end on that time exactly (fixed steps on the grid
    k dt, computed as products; error-controlled steps cut onto it); the slack keeps a time
    that carries the round-off of a sum of steps (1e-10 s after 1e4 steps of 0.1 s) on its
    output."""
    return time >= next_output - 0.01 * dt


@dataclass
class RunState:
    """Everything needed to continue a run.

    Attributes
    ----------
    time : float
        Simulated time, s.
    nodes : NodeList
        The current mesh (material coordinates at creation, kinds, climber numbers).
    nodal_state : (n_nodes, 9) array or None
        Node-ordered absolute state (inertial X, V; p, w, lambda) at ``time``, m, m/s, N; None
        until gathered (the dataset ``state`` of a checkpoint).
    omega : float
        Rate of the rotating reference frame (the orbital rate of the initial relative
        equilibrium), rad/s; 0 without an orbit.
    prescribed_start : dict
        ``"main"`` / ``"sub"`` -> inertial position (3,) at t = 0 of a body on a prescribed
        circular path (``fixed = true``), m.
    drive_work : float
        Work of the climbers' drive forces since t = 0, sum_j int lambda_j w_j dt, J.
    drive_left : (q, 2) array or None
        Drive force (N) and material rate (m/s) of each climber at the end of the last step (the
        left end of the next step's work), None right after the start or a rebuild of the mesh; a
        NaN force after a step that held that climber's speed jump (its end value was the
        impulse, not a force: :class:`tts_petsc.drive_work.DriveWork`).
    drive_pending : (q,) array or None
        Per climber, the displacement (m) whose work by the regular drive force waits for the
        force of the step after a speed jump (:class:`tts_petsc.drive_work.DriveWork`); None when
        nothing waits.
    steps, newton_iterations, linear_iterations : int
        Counters since t = 0.
    step_retries : int
        Sub-steps rejected (a failed Newton solve) and retried at half the length.
    step_rejections : int
        Adaptive steps (``time.tolerance``) that PETSc rejected and retried shorter: an error
        estimate above the tolerance or a failed Newton solve (``newton_failures`` of them).
    next_dt : float
        Adaptive steps: the length proposed for the next step, s (0: ``time.dt``).
    next_output : float
        Time of the next output, s (the output cursor: the next point k ``time.output`` of the
        output grid); ``outputs`` written so far.  Fixed steps need no step index here: a step
        time is on the grid k ``time.dt``, so k = round(time / dt).
    energy_initial : float or None
        Total energy at t = 0, J (the reference of the energy balance).
    remesh_events : list of dict
        Each divide / merge / forced-merge so far (keys :data:`REMESH_FIELDS`).
    """

    time: float
    nodes: NodeList
    nodal_state: np.ndarray | None
    omega: float
    prescribed_start: dict = field(default_factory=dict)
    drive_work: float = 0.0
    drive_left: np.ndarray | None = None
    drive_pending: np.ndarray | None = None
    steps: int = 0
    newton_iterations: int = 0
    linear_iterations: int = 0
    step_retries: int = 0
    step_rejections: int = 0
    newton_failures: int = 0
    next_dt: float = 0.0
    next_output: float = 0.0
    outputs: int = 0
    energy_initial: float | None = None
    remesh_events: list = field(default_factory=list)

    _SCALARS = ("time", "omega", "drive_work", "steps", "newton_iterations", "linear_iterations",
                "step_retries", "step_rejections", "newton_failures", "next_dt", "next_output", "outputs")

    def snapshot(self, nodal_state) -> RunState:
        """A copy that shares nothing writable with this state, with ``nodal_state`` (the state
        gathered now): its arrays read-only, its lists and dicts copies (what a hook is given)."""
        def frozen(array):
            if array is None:
                return None
            array = np.array(array, float)
            array.flags.writeable = False
            return array
        nodes = NodeList(material=np.array(self.nodes.material), kind=np.array(self.nodes.kind),
                         climber=np.array(self.nodes.climber))
        for array in (nodes.material, nodes.kind, nodes.climber):
            array.flags.writeable = False
        return replace(self, nodes=nodes, nodal_state=frozen(nodal_state), drive_left=frozen(self.drive_left),
                       drive_pending=frozen(self.drive_pending),
                       prescribed_start={k: frozen(v) for k, v in self.prescribed_start.items()},
                       remesh_events=[dict(e) for e in self.remesh_events])

    def to_arrays(self) -> dict:
        """A flat dict of numpy arrays and numbers (an HDF5 group holds it as datasets);
        ``RunState.from_arrays(s.to_arrays())`` equals ``s``.  None is stored as NaN."""
        out = {name: getattr(self, name) for name in self._SCALARS}
        if self.drive_left is not None:
            out["drive_left"] = np.asarray(self.drive_left, float)
        if self.drive_pending is not None:
            out["drive_pending"] = np.asarray(self.drive_pending, float)
        out["energy_initial"] = np.nan if self.energy_initial is None else self.energy_initial
        out.update({f"nodes/{k}": v for k, v in self.nodes.to_arrays().items()})
        if self.nodal_state is not None:
            out["state"] = np.asarray(self.nodal_state, float)
        for body, X0 in self.prescribed_start.items():
            out[f"prescribed_start/{body}"] = np.asarray(X0, float)
        for key in REMESH_FIELDS:
            values = [e[key] for e in self.remesh_events]
            out[f"remesh/{key}"] = np.array(values, dtype=str if key == "kind" else float)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict) -> RunState:
        def optional(x):
            x = float(x)
            return None if np.isnan(x) else x
        nodes = NodeList.from_arrays({k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("nodes/")})
        kinds = [str(k) for k in np.asarray(arrays.get("remesh/kind", []))]
        columns = {key: np.asarray(arrays.get(f"remesh/{key}", []), float) for key in REMESH_FIELDS if key != "kind"}
        events = []
        for i, kind in enumerate(kinds):
            event = {key: float(columns[key][i]) for key in columns}
            event["kind"] = kind
            event["nodes_after"] = int(event["nodes_after"])
            events.append(event)
        return cls(
            time=float(arrays["time"]), nodes=nodes,
            nodal_state=None if "state" not in arrays else np.asarray(arrays["state"], float),
            omega=float(arrays["omega"]),
            prescribed_start={k.split("/", 1)[1]: np.asarray(v, float) for k, v in arrays.items()
                              if k.startswith("prescribed_start/")},
            drive_work=float(arrays["drive_work"]),
            drive_left=None if "drive_left" not in arrays else np.asarray(arrays["drive_left"], float),
            drive_pending=None if "drive_pending" not in arrays else np.asarray(arrays["drive_pending"], float),
            steps=int(arrays["steps"]), newton_iterations=int(arrays["newton_iterations"]),
            linear_iterations=int(arrays["linear_iterations"]),
            step_retries=int(arrays.get("step_retries", 0)),
            step_rejections=int(arrays.get("step_rejections", 0)),
            newton_failures=int(arrays.get("newton_failures", 0)), next_dt=float(arrays.get("next_dt", 0.0)),
            next_output=float(arrays["next_output"]),
            outputs=int(arrays["outputs"]), energy_initial=optional(arrays["energy_initial"]),
            remesh_events=events)
