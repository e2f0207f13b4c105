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

Two implementations of the callbacks, chosen by ``kernels``: the numpy one below (vectorised over
elements; the readable reference) and the compiled one of :mod:`tts_petsc.compiled_assembly`
(one numba pass over the local elements and vertices per callback, the Jacobian's values written
in place into the matrices of :meth:`tts_petsc.mesh.TetherMesh.create_matrix`), which
``tests/test_compiled_assembly.py`` holds to the numpy one to 1e-12.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .layout import DOFS_PER_NODE, LAMBDA_DOF, P_DOF, V_DOFS, W_DOF, X_DOFS
from .physics import element as el
from .physics import frame as fr
from .physics.profiles import climber_path, impulse_acceleration, velocity_jumps

ADD = PETSc.InsertMode.ADD_VALUES


class TetherProblem:
    """Residual and Jacobian callbacks for PETSc TS on a :class:`~tts_petsc.mesh.TetherMesh`.

    Parameters
    ----------
    scene : Scene
    mesh : TetherMesh
    field : gravity field (:mod:`tts_petsc.physics.gravity`)
    node_mass : (n_nodes,) lumped masses (satellites, climbers), kg
    prescribed : dict node id -> callable t -> (X, V) for bodies on a prescribed path
    frame : :class:`~tts_petsc.physics.frame.RotatingFrame`
    node_reference : (n_nodes, 3) reference position O_i of each node in the rotating frame
        (relative to the frame's origin), m.  The X dofs hold x_i = X_rot,i - O_i (small), the V
        dofs the velocity relative to the rotating frame.  Element differences are formed as
        (O_b - O_a) + (x_b - x_a): the strain of a 10 m element is then resolved to ~1e-16 rather
        than to ulp(5 km) / 10 m = 1e-13 (which would set a 1e-8 N floor on its tension).
    kernels : ``"compiled"`` (the numba assembly of :mod:`tts_petsc.compiled_assembly` over the
        element pass of :mod:`tts_petsc.physics.compiled`, with analytic Jacobians) or ``"numpy"``
        (the readable reference kernels, complex-step Jacobian of the inertia).  They agree to
        round-off (``tests/test_compiled_kernels.py``, ``tests/test_compiled_assembly.py``).
    """

    def __init__(self, scene, mesh, field, node_mass, prescribed, frame, node_reference, kernels="numpy"):
        self.scene = scene
        self.mesh = mesh
        self.field = field
        self.mu_l = scene.tether.linear_density
        self.EA = scene.tether.axial_stiffness
        self.eta = scene.tether.damping
        self.quadrature = scene.gravity.quadrature
        self.node_mass = np.asarray(node_mass, dtype=float)
        self.prescribed = dict(prescribed)
        self.climbers = scene.climbers
        self.frame = frame
        self._origin = frame.origin
        self.node_reference = np.asarray(node_reference, dtype=float)
        self._Wx = frame.cross_matrix()
        self._Wx2 = self._Wx @ self._Wx
        # Inertia relative to the frame origin's motion (physics/frame.py): its fictitious
        # potential rho A cdot . X, with cdot = omega x (omega x X0).
        omega = frame.omega_vec
        cdot = np.cross(omega, np.cross(omega, self._origin))
        self._cdot = cdot if np.any(cdot) else None
        self._jumps = [velocity_jumps(c) for c in scene.climbers]
        self._local = mesh.create_local_vector()
        self._local_dot = mesh.create_local_vector()
        self._local_f = mesh.create_local_vector()
        self._build_index_maps()
        self.kernels = kernels
        self._assembly = None
        if kernels == "compiled":
            from .compiled_assembly import CompiledAssembly
            from .physics import compiled
            self._compiled = compiled
            self._params = compiled.params_for(scene, frame)
            self._assembly = CompiledAssembly(self)
        elif kernels != "numpy":
            raise ValueError(f"kernels = {kernels!r}: 'compiled' or 'numpy'")

    # -- index maps ------------------------------------------------------------------------------
    def _build_index_maps(self):
        m = self.mesh
        cl, cg = m.cell_local_dofs, m.cell_global_dofs

        def rows_q_v(c):
            a, b = c[:, 0], c[:, 1]
            rows = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, LAMBDA_DOF:LAMBDA_DOF + 1],
                                   b[:, LAMBDA_DOF:LAMBDA_DOF + 1]], axis=1)
            cols_v = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, W_DOF:W_DOF + 1], b[:, W_DOF:W_DOF + 1]], axis=1)
            cols_q = np.concatenate([a[:, X_DOFS], b[:, X_DOFS], a[:, P_DOF:P_DOF + 1], b[:, P_DOF:P_DOF + 1]], axis=1)
            return rows, cols_q, cols_v

        self.e_rows_local, _, _ = rows_q_v(cl)
        rows, cols_q, cols_v = rows_q_v(cg)
        self.e_rows_global = rows.astype(PETSc.IntType)
        self.e_q_global = cols_q.astype(PETSc.IntType)
        self.e_v_global = cols_v.astype(PETSc.IntType)
        # Element rows of prescribed bodies' V equations are replaced by V - V_pres(t).
        fixed_node = np.zeros(m.nodes.count, dtype=bool)
        fixed_node[list(self.prescribed)] = True
        mask = np.ones(self.e_rows_local.shape)
        mask[:, el.XA] *= ~fixed_node[m.cell_nodes[:, 0], None]
        mask[:, el.XB] *= ~fixed_node[m.cell_nodes[:, 1], None]
        self.e_mask = mask
        own = m.owned
        self.v_local = m.vertex_local_dofs[own]
        self.v_global = m.vertex_global_dofs[own].astype(PETSc.IntType)
        self.v_node = m.vertex_node[own]
        self.v_mass = self.node_mass[self.v_node]
        self.v_fixed = fixed_node[self.v_node]
        O = self.node_reference[m.vertex_node]
        self.v_O = O[own]
        self._cell_Oa = O[m.cell_vertices[:, 0]]
        self._cell_dO = O[m.cell_vertices[:, 1]] - self._cell_Oa
        self._cell_gravity_origin = (self._origin + self._cell_Oa)[:, None, :]
        if self._cdot is not None:
            self._frame_hessian = fr.frame_hessian(self.mu_l, self._cdot)

    # -- helpers -----------------------------------------------------------------------------------
    def material_targets(self, t, h=None, t0=None):
        """Prescribed material coordinate P(t), rate and acceleration of every local vertex.

        With the step length h (from t0, default t - h), a jump of the climber's speed inside the
        step (a constant-speed profile starting or arriving) enters the acceleration as an impulse
        spread over the step, so that momentum is conserved through it."""
        m = self.mesh
        P = m.nodes.material[m.vertex_node].copy()
        Pd = np.zeros_like(P)
        Pdd = np.zeros_like(P)
        climber = m.nodes.climber[m.vertex_node]
        for i in np.flatnonzero(climber >= 0):
            c = self.climbers[climber[i]]
            P[i], Pd[i], Pdd[i] = climber_path(c, t)
            if h:
                Pdd[i] += impulse_acceleration(self._jumps[climber[i]], t - h if t0 is None else t0, h)
        return P, Pd, Pdd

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

    def _local_arrays(self, U, Udot):
        """Local (ghosted) copies of U and dU/dt."""
        dm = self.mesh.dm
        dm.globalToLocal(U, self._local)
        dm.globalToLocal(Udot, self._local_dot)
        return self._local.getArray(readonly=True), self._local_dot.getArray(readonly=True)

    def _prescribed_rotating(self, node, t):
        """A prescribed body's position and velocity in rotating axes (position absolute)."""
        X, V = self.prescribed[node](t)
        Rt = self.frame.rotation(t)
        Xr = X @ Rt
        return Xr, V @ Rt - Xr @ self._Wx.T

    def element_arrays(self, uc, udc=None):
        """(q, v, a) in element-local order from (nc, 2, 9) gathered node blocks of the local
        cells; positions in q relative to each element's first node's reference O_a."""
        a_, b_ = uc[:, 0], uc[:, 1]
        q = np.concatenate([a_[:, X_DOFS], b_[:, X_DOFS] + self._cell_dO, a_[:, P_DOF:P_DOF + 1],
                            b_[:, P_DOF:P_DOF + 1]], axis=1)
        v = self._rates(uc)
        if udc is None:
            return q, v
        return q, v, self._rates(udc)

    @staticmethod
    def _rates(uc):
        """(V_a, V_b, w_a, w_b) of (nc, 2, 9) node blocks: velocities, or their rates."""
        a_, b_ = uc[:, 0], uc[:, 1]
        return np.concatenate([a_[:, V_DOFS], b_[:, V_DOFS], a_[:, W_DOF:W_DOF + 1], b_[:, W_DOF:W_DOF + 1]], axis=1)

    def element_forces(self, q, v, a):
        """Sum of generalised element forces on the momentum rows, (nc, 8), N."""
        f = el.inertia(self.mu_l, q, *self.shifted_motion(q, v, a, self._cell_Oa))
        if self._cdot is not None:
            f += fr.frame_forces(self.mu_l, self._cdot, q, self._cell_Oa)
        f += el.elastic(self.EA, q, hessian=False)[0]
        f += el.gravity(self.mu_l, self.field, q, self.quadrature, self._cell_gravity_origin, hessian=False)[1]
        if self.eta > 0.0:
            f += el.damping_force(self.EA, self.eta, q, v)
        return f

    def element_jacobians(self, q, v, a):
        """d(element forces)/dq, d/dv (without the mass term) and the mass matrix, (nc, 8, 8) each."""
        if self.kernels == "compiled":
            return self._compiled.fused_element_terms(q, v, a, self._cell_Oa, self._params)[1:]
        x = np.concatenate([q, v], axis=1)
        d = el.complex_step_jacobian(self._velocity_dependent, x, a, self._cell_Oa)
        Jq = d[:, :, :8] + el.elastic(self.EA, q)[1] \
            + el.gravity(self.mu_l, self.field, q, self.quadrature, self._cell_gravity_origin)[2]
        if self._cdot is not None:
            Jq += self._frame_hessian
        return Jq, d[:, :, 8:].copy(), el.mass_matrix(self.mu_l, q)

    def shifted_motion(self, q, v, a, Oa):
        """:func:`tts_petsc.physics.frame.shifted_motion` in this problem's frame."""
        return fr.shifted_motion(q, v, a, Oa, self._Wx, self._Wx2)

    def _velocity_dependent(self, x, a, Oa):
        """Forces that need complex-step derivatives: inertia (+ damping), x = [q, v]."""
        q, v = x[:, :8], x[:, 8:]
        f = el.inertia(self.mu_l, q, *self.shifted_motion(q, v, a, Oa))
        if self.eta > 0.0:
            f = f + el.damping_force(self.EA, self.eta, q, v)
        return f

    # -- PETSc callbacks ---------------------------------------------------------------------------
    def ifunction(self, ts, t, U, Udot, F):
        """F(t, U, dU/dt) (module docstring).  With the compiled kernels, one numba pass over the
        local elements and vertices (:mod:`tts_petsc.compiled_assembly`); what follows is the
        numpy reference that pass is tested against."""
        if self._assembly is not None:
            return self._assembly.ifunction(ts, t, U, Udot, F)
        m = self.mesh
        u, ud = self._local_arrays(U, Udot)
        t0, h = self.step_of(ts)
        P, Pd, Pdd = self.material_targets(t, h, t0)
        f_loc = np.zeros(u.shape)
        if len(m.cell_local_dofs):
            q, v, a = self.element_arrays(u[m.cell_local_dofs], ud[m.cell_local_dofs])
            a[:, el.PA:el.PB + 1] = Pdd[m.cell_vertices]
            forces = self.element_forces(q, v, a)
            np.add.at(f_loc, self.e_rows_local, forces * self.e_mask)
        un, udn = u[self.v_local], ud[self.v_local]
        fn = np.zeros(un.shape)
        x, V = un[:, X_DOFS], un[:, V_DOFS]
        X = self._origin + self.v_O + x
        fn[:, X_DOFS] = udn[:, X_DOFS] - V
        fn[:, V_DOFS] = fr.point_mass_force(self.v_mass, X, V, udn[:, V_DOFS], self._Wx, self._Wx2, self.field)
        for k in np.flatnonzero(self.v_fixed):
            Xp, Vp = self._prescribed_rotating(self.v_node[k], t)
            fn[k, X_DOFS] = X[k] - Xp
            fn[k, V_DOFS] = V[k] - Vp
        own = m.owned
        fn[:, P_DOF] = un[:, P_DOF] - P[own]
        fn[:, W_DOF] = un[:, W_DOF] - Pd[own]
        fn[:, LAMBDA_DOF] = -un[:, LAMBDA_DOF]
        np.add.at(f_loc, self.v_local, fn)
        self._local_f.setArray(f_loc)
        F.zeroEntries()
        m.dm.localToGlobal(self._local_f, F, addv=ADD)

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        """dF/dU + shift dF/d(dU/dt) into P.  With the compiled kernels, the values of the whole
        local matrix from one numba pass, at positions computed once per mesh
        (:mod:`tts_petsc.compiled_assembly`); what follows is the numpy reference."""
        if self._assembly is not None:
            return self._assembly.ijacobian(ts, t, U, Udot, shift, J, P)
        m = self.mesh
        u, ud = self._local_arrays(U, Udot)
        P.zeroEntries()
        if len(m.cell_local_dofs):
            q, v, a = self.element_arrays(u[m.cell_local_dofs], ud[m.cell_local_dofs])
            t0, h = self.step_of(ts)
            a[:, el.PA:el.PB + 1] = self.material_targets(t, h, t0)[2][m.cell_vertices]
            Jq, Jv, mass = self.element_jacobians(q, v, a)
            mass[:, :, el.PA:el.PB + 1] = 0.0          # dw/dt comes from the path, not from dU/dt
            Jv += shift * mass
            mask = self.e_mask[:, :, None]
            P.setValuesRCV(self.e_rows_global, self.e_q_global, np.ascontiguousarray(Jq * mask), addv=ADD)
            P.setValuesRCV(self.e_rows_global, self.e_v_global, np.ascontiguousarray(Jv * mask), addv=ADD)
        un = u[self.v_local]
        nv = len(un)
        B = np.zeros((nv, DOFS_PER_NODE, DOFS_PER_NODE))
        eye = np.eye(3)
        free = ~self.v_fixed[:, None, None]
        dF_dx, dF_du = fr.point_mass_jacobian(self.v_mass, un[:, X_DOFS] + self.v_O + self._origin, shift,
                                              self._Wx, self._Wx2, self.field)
        B[:, X_DOFS, X_DOFS] = np.where(free, shift * eye, eye)
        B[:, X_DOFS, V_DOFS] = np.where(free, -eye, 0.0)
        B[:, V_DOFS, V_DOFS] = np.where(free, dF_du, eye)
        B[:, V_DOFS, X_DOFS] = np.where(free, dF_dx, 0.0)
        B[:, P_DOF, P_DOF] = 1.0
        B[:, W_DOF, W_DOF] = 1.0
        B[:, LAMBDA_DOF, LAMBDA_DOF] = -1.0
        P.setValuesRCV(self.v_global, self.v_global, B, addv=ADD)
        P.assemble()
        if J != P:
            J.assemble()
        return True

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
