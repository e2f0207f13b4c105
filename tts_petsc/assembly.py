r"""The global DAE F(t, U, dU/dt) = 0 and its Jacobian: the one place where physics meets PETSc.

Rows of node i (dofs as in :mod:`tts_petsc.layout`):

* X rows:       dX/dt - V = 0                    (prescribed body: X - X_pres(t) = 0)
* V rows:       sum_e inertia_X + dE/dX + m_i (dV/dt + grad phi(X_i)) = 0   (Eq. 22, first row;
                prescribed body: V - V_pres(t) = 0)
* p row:        p - P_i(t) = 0                   (C1 of Eq. 20 / C2 of Eq. 21 at position level)
* w row:        w - dP_i/dt = 0                  (C1 / C2 at velocity level)
* lambda row:   sum_e inertia_p + dE/dp - lambda_i = 0   (the p-component of Eq. 22)

(The p-component of the equations of motion sits in the lambda row so that every diagonal entry
of the Jacobian is nonzero: shift, shift m, 1, 1, -1; LU needs no pivoting under any ordering.)

P_i(t) is the node's material coordinate: constant for normal and satellite nodes, the climber's
prescribed path for a moving node.  Because every p is prescribed, the constraints are also imposed
at acceleration level: the inertia uses dw/dt = d^2P_i/dt^2 from the path, not the integrator's
derivative of w (index reduction with a known path, as NOTES allow).  The DAE is then index 1:
X, V differential; p, w, lambda algebraic, with lambda appearing linearly in its row.  p stays
exactly on the path (no drift), and lambda is as accurate as the accelerations for every
integrator that handles index-1 DAEs.  lambda_i is the generalised force along +p that holds the
node on its path: for a climber, the drive (grip) force; its power sum_j lambda_j w_j closes the
energy balance.

The callbacks are the compiled passes of :mod:`tts_petsc.compiled_assembly` (one numba pass over
the local elements and vertices per callback, the Jacobian's values written in place into the
matrices of :meth:`tts_petsc.mesh.TetherMesh.create_matrix`); this class holds what they need
per mesh and the consistent initial rates.  The tests hold the passes to an independent numpy
version of the same rows (``tests/oracle``) to 1e-12.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .initial import CircularMotion
from .layout import DOFS_PER_NODE, LAMBDA_DOF, P_DOF, V_DOFS, W_DOF, X_DOFS
from .physics.kernels.element import params_for

ADD = PETSc.InsertMode.ADD_VALUES


def _rotation_z(angle):
    """The rotation by ``angle`` (rad) about +z, (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class TetherProblem:
    """Residual and Jacobian callbacks for PETSc TS on a :class:`~tts_petsc.mesh.TetherMesh`.

    Parameters
    ----------
    scene : Scene
    mesh : TetherMesh
    field : :class:`~tts_petsc.physics.gravity.Field` of the scene
    node_mass : (n_nodes,) lumped masses (satellites, climbers), kg
    prescribed : dict node id -> callable t -> (X, V) for bodies on a prescribed path
    frame : :class:`~tts_petsc.physics.frame.RotatingFrame`
    node_reference : (n_nodes, 3) reference position O_i of each node in the rotating frame
        (relative to the frame's origin), m.  The X dofs hold x_i = X_rot,i - O_i (small), the V
        dofs the velocity relative to the rotating frame.  Element differences are formed as
        (O_b - O_a) + (x_b - x_a): the strain of a 10 m element is then resolved to ~1e-16 rather
        than to ulp(5 km) / 10 m = 1e-13 (which would set a 1e-8 N floor on its tension).
    """

    def __init__(self, scene, mesh, field, node_mass, prescribed, frame, node_reference):
        self.scene = scene
        self.mesh = mesh
        self.field = field
        self.node_mass = np.asarray(node_mass, dtype=float)
        self.prescribed = dict(prescribed)
        self.climbers = scene.climbers
        self.frame = frame
        self.node_reference = np.asarray(node_reference, dtype=float)
        self._Wx = frame.cross_matrix()
        self._constant = self._constant_prescribed()
        self._build_index_maps()
        self._params = params_for(scene, frame)
        self._assembly = self._make_assembly()

    def _make_assembly(self):
        """The compiled residual and Jacobian passes on this mesh."""
        from .compiled_assembly import CompiledAssembly
        return CompiledAssembly(self)

    # -- index maps ------------------------------------------------------------------------------
    def _build_index_maps(self):
        """Global rows and columns of each element's entries (rows V_a, V_b, lambda_a, lambda_b;
        columns X_a, X_b, p_a, p_b and V_a, V_b, w_a, w_b), the owned vertices' global dofs, and
        each element's reference origin O_a and O_b - O_a (m)."""
        m = self.mesh
        a, b = m.cell_global_dofs[:, 0], m.cell_global_dofs[:, 1]
        self.e_rows_global = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, LAMBDA_DOF:LAMBDA_DOF + 1],
                                             b[:, LAMBDA_DOF:LAMBDA_DOF + 1]], axis=1).astype(PETSc.IntType)
        self.e_q_global = np.concatenate([a[:, X_DOFS], b[:, X_DOFS], a[:, P_DOF:P_DOF + 1],
                                          b[:, P_DOF:P_DOF + 1]], axis=1).astype(PETSc.IntType)
        self.e_v_global = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, W_DOF:W_DOF + 1],
                                          b[:, W_DOF:W_DOF + 1]], axis=1).astype(PETSc.IntType)
        self.v_global = m.vertex_global_dofs[m.owned].astype(PETSc.IntType)
        O = self.node_reference[m.vertex_node]
        self._cell_Oa = O[m.cell_vertices[:, 0]]
        self._cell_dO = O[m.cell_vertices[:, 1]] - self._cell_Oa

    @staticmethod
    def step_of(ts):
        """(start, length) of the step the TS is taking, s; (0, 0) without a TS (no impulse).

        The start is the TS's time, which it advances only when the step is accepted, so every
        stage of a step (BDF2's half step at a restart, a theta method's midpoint) assigns a speed
        jump to the same step, and consecutive steps partition the time line exactly as the
        integrator's own times do (t - h can differ from the step's start by round-off)."""
        if ts is None:
            return 0.0, 0.0
        return ts.getTime(), ts.getTimeStep()

    def _prescribed_rotating(self, node, t):
        """A prescribed body's position and velocity in rotating axes (position absolute), m and
        m/s; read-only arrays.  A body that turns with the frame (its circular orbit's rate is
        the frame's, or both are 0: a fixed point under uniform gravity) is at rest there: its
        constant values, computed once (:meth:`_constant_prescribed`)."""
        constant = self._constant.get(node)
        if constant is not None:
            return constant
        motion = self.prescribed[node]
        if isinstance(motion, CircularMotion):
            # X(t) = Rz(omega t) X0 seen in axes turning at the frame's rate omega_f:
            # Rz((omega - omega_f) t) X0, moving at (omega - omega_f) z x X there.
            rate = motion.omega - self.frame.omega
            Xr = _rotation_z(rate * t) @ motion.X0
            return Xr, rate * np.array([-Xr[1], Xr[0], 0.0])
        X, V = motion(t)
        Rt = self.frame.rotation(t)
        Xr = X @ Rt
        return Xr, V @ Rt - Xr @ self._Wx.T

    def _constant_prescribed(self):
        """node -> (X, V) in rotating axes of each prescribed body at rest in the rotating frame
        (a :class:`~tts_petsc.initial.CircularMotion` at the frame's rate): X0 and 0."""
        out = {}
        for node, motion in self.prescribed.items():
            if isinstance(motion, CircularMotion) and motion.omega == self.frame.omega:
                X, V = motion.X0.copy(), np.zeros(3)
                X.flags.writeable = V.flags.writeable = False
                out[node] = (X, V)
        return out

    # -- PETSc callbacks ---------------------------------------------------------------------------
    def ifunction(self, ts, t, U, Udot, F):
        """F(t, U, dU/dt) (module docstring): one numba pass over the local elements and vertices
        (:mod:`tts_petsc.compiled_assembly`)."""
        return self._assembly.ifunction(ts, t, U, Udot, F)

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        """dF/dU + shift dF/d(dU/dt) into P: the values of the whole local matrix from one numba
        pass, at positions computed once per mesh (:mod:`tts_petsc.compiled_assembly`)."""
        return self._assembly.ijacobian(ts, t, U, Udot, shift, J, P)

    def create_jacobian(self):
        """A matrix for :meth:`ijacobian`: of the compiled assembly's own pattern
        (:meth:`tts_petsc.compiled_assembly.CompiledAssembly.create_jacobian`), else the mesh's."""
        if self._assembly is not None:
            return self._assembly.create_jacobian()
        return self.mesh.create_matrix()

    # -- consistent initial values -------------------------------------------------------------------
    def consistent_initial_rates(self, t, U):
        """Make the multipliers of U consistent at time t and return a consistent dU/dt.

        F is linear in lambda and in dV/dt, so one linear solve gives both: rows X, p, w are
        already satisfied (dx/dt = u is set directly), rows V and lambda determine
        dV/dt and lambda.  Without it lambda(0) = 0 is inconsistent: the first output's drive
        force is wrong, BDF2's start is first order, and Crank-Nicolson's multiplier oscillates.
        """
        m = self.mesh
        Udot = U.duplicate()
        arr = U.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)
        ud = np.zeros_like(arr)
        ud[:, X_DOFS] = arr[:, V_DOFS]
        Udot.setArray(ud.ravel())
        lam_mask = np.zeros_like(arr)
        lam_mask[:, LAMBDA_DOF] = 1.0
        acc_mask = np.zeros_like(arr)
        acc_mask[:, V_DOFS] = 1.0
        fixed = np.isin(m.owned_nodes, list(self.prescribed))
        acc_mask[fixed, V_DOFS] = 0.0          # prescribed bodies: V rows are V - V_pres(t)
        U0 = U.copy()
        U0.getArray().reshape(-1, DOFS_PER_NODE)[:, LAMBDA_DOF] = 0.0
        F = U.duplicate()
        self.ifunction(None, t, U0, Udot, F)
        J_u = self.create_jacobian()
        J_1 = self.create_jacobian()
        self.ijacobian(None, t, U0, Udot, 0.0, J_u, J_u)
        self.ijacobian(None, t, U0, Udot, 1.0, J_1, J_1)
        same = PETSc.Mat.Structure.SAME_NONZERO_PATTERN         # both from the DM: one pattern
        J_1.axpy(-1.0, J_u, structure=same)                  # dF/d(dU/dt)
        L = U.duplicate()
        L.setArray(lam_mask.ravel())
        A = U.duplicate()
        A.setArray(acc_mask.ravel())
        J_u.diagonalScale(None, L)                           # lambda columns of dF/dU
        J_1.diagonalScale(None, A)                           # dV/dt columns of dF/d(dU/dt)
        J_u.axpy(1.0, J_1, structure=same)
        rstart = U.getOwnershipRange()[0]
        fixed_rows = np.flatnonzero((lam_mask + acc_mask).ravel() == 0.0) + rstart
        J_u.zeroRows(fixed_rows.astype(PETSc.IntType), diag=1.0)
        rhs = F.copy()
        rhs.scale(-1.0)
        rhs.getArray()[fixed_rows - rstart] = 0.0
        ksp = PETSc.KSP().create(comm=m.comm)
        ksp.setOperators(J_u)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu" if m.comm.size == 1 else "redundant")
        Z = U.duplicate()
        ksp.solve(rhs, Z)
        z = Z.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)
        U.getArray().reshape(-1, DOFS_PER_NODE)[:, LAMBDA_DOF] = z[:, LAMBDA_DOF]
        ud[:, V_DOFS] = z[:, V_DOFS]
        Udot.setArray(ud.ravel())
        for obj in (ksp, J_u, J_1, F, rhs, Z, L, A, U0):
            obj.destroy()
        return Udot
