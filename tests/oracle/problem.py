r"""The oracle's DAE callbacks: the rows of :mod:`tts_petsc.assembly` in vectorised numpy
(:class:`OracleProblem`), and a :class:`~tts_petsc.driver.Simulation` that runs them
(:class:`OracleSimulation`).  The package's callbacks are the compiled passes of
:mod:`tts_petsc.compiled_assembly`; ``tests/test_compiled_assembly.py`` holds them to these.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from tts_petsc.assembly import TetherProblem
from tts_petsc.driver import Simulation
from tts_petsc.layout import DOFS_PER_NODE, LAMBDA_DOF, P_DOF, V_DOFS, W_DOF, X_DOFS
from tts_petsc.physics.profiles import velocity_jumps

from . import element as el
from . import frame as fr
from .gravity import field_for
from .profiles import climber_path, impulse_acceleration

ADD = PETSc.InsertMode.ADD_VALUES


class OracleProblem(TetherProblem):
    """:class:`~tts_petsc.assembly.TetherProblem` with numpy callbacks: element terms of
    :mod:`.element` (complex-step Jacobian of the inertia and damping), the frame terms of
    :mod:`.frame`, the numpy fields and paths.  The mesh keeps its DM's matrix pattern (no
    compiled assembly is built)."""

    def __init__(self, scene, mesh, field, node_mass, prescribed, frame, node_reference):
        super().__init__(scene, mesh, field, node_mass, prescribed, frame, node_reference)
        self.field = field_for(scene.gravity, scene.orbit)            # the numpy field
        self._inertial_field = self.field     # a J2 field's pole turns in the rotating axes: _field_at(t)
        self.mu_l = scene.tether.linear_density
        self.EA = scene.tether.axial_stiffness
        self.eta = scene.tether.damping
        self.law = scene.tether.strain
        self.quadrature = scene.gravity.quadrature
        self._origin = frame.origin
        self._Wx2 = self._Wx @ self._Wx
        # Inertia relative to the frame origin's motion: its fictitious potential rho A cdot . X,
        # with cdot = omega x (omega x X0).
        omega = frame.omega_vec
        cdot = np.cross(omega, np.cross(omega, self._origin))
        self._cdot = cdot if np.any(cdot) else None
        self._jumps = [velocity_jumps(c) for c in scene.climbers]
        self._local = mesh.create_local_vector()
        self._local_dot = mesh.create_local_vector()
        self._local_f = mesh.create_local_vector()
        self._oracle_index_maps()

    def _make_assembly(self):
        return None

    # -- index maps ------------------------------------------------------------------------------
    def _oracle_index_maps(self):
        m = self.mesh
        cl = m.cell_local_dofs

        def rows_q_v(c):
            a, b = c[:, 0], c[:, 1]
            rows = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, LAMBDA_DOF:LAMBDA_DOF + 1],
                                   b[:, LAMBDA_DOF:LAMBDA_DOF + 1]], axis=1)
            cols_v = np.concatenate([a[:, V_DOFS], b[:, V_DOFS], a[:, W_DOF:W_DOF + 1], b[:, W_DOF:W_DOF + 1]], axis=1)
            cols_q = np.concatenate([a[:, X_DOFS], b[:, X_DOFS], a[:, P_DOF:P_DOF + 1], b[:, P_DOF:P_DOF + 1]], axis=1)
            return rows, cols_q, cols_v

        self.e_rows_local, _, _ = rows_q_v(cl)
        # Element rows of prescribed bodies' V equations are replaced by V - V_pres(t).
        fixed_node = np.zeros(m.nodes.count, dtype=bool)
        fixed_node[list(self.prescribed)] = True
        mask = np.ones(self.e_rows_local.shape)
        mask[:, el.XA] *= ~fixed_node[m.cell_nodes[:, 0], None]
        mask[:, el.XB] *= ~fixed_node[m.cell_nodes[:, 1], None]
        self.e_mask = mask
        own = m.owned
        self.v_local = m.vertex_local_dofs[own]
        self.v_node = m.vertex_node[own]
        self.v_mass = self.node_mass[self.v_node]
        self.v_fixed = fixed_node[self.v_node]
        O = self.node_reference[m.vertex_node]
        self.v_O = O[own]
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

    def _local_arrays(self, U, Udot):
        """Local (ghosted) copies of U and dU/dt."""
        dm = self.mesh.dm
        dm.globalToLocal(U, self._local)
        dm.globalToLocal(Udot, self._local_dot)
        return self._local.getArray(readonly=True), self._local_dot.getArray(readonly=True)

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
        f += el.elastic(self.EA, q, hessian=False, law=self.law)[0]
        f += el.gravity(self.mu_l, self.field, q, self.quadrature, self._cell_gravity_origin, hessian=False)[1]
        if self.eta > 0.0:
            f += el.damping_force(self.EA, self.eta, q, v, self.law)
        return f

    def element_jacobians(self, q, v, a):
        """d(element forces)/dq, d/dv (without the mass term) and the mass matrix, (nc, 8, 8) each."""
        x = np.concatenate([q, v], axis=1)
        d = el.complex_step_jacobian(self._velocity_dependent, x, a, self._cell_Oa)
        Jq = d[:, :, :8] + el.elastic(self.EA, q, law=self.law)[1] \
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
            f = f + el.damping_force(self.EA, self.eta, q, v, self.law)
        return f

    def _field_at(self, t):
        """The numpy field in the rotating axes at t (only a J2 field is not invariant)."""
        if hasattr(self._inertial_field, "turned"):
            self.field = self._inertial_field.turned(self.frame.rotation(t))

    # -- PETSc callbacks ---------------------------------------------------------------------------
    def ifunction(self, ts, t, U, Udot, F):
        """F(t, U, dU/dt) (rows in :mod:`tts_petsc.assembly`), vectorised over elements."""
        self._field_at(t)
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
        """dF/dU + shift dF/d(dU/dt) into P (complex-step inertia, analytic Hessians)."""
        self._field_at(t)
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


class OracleSimulation(Simulation):
    """A :class:`~tts_petsc.driver.Simulation` whose DAE callbacks are the oracle's."""
    problem_class = OracleProblem


class StepStandIn:
    """A TS stand-in for the callbacks: the step's start t0 and length h (s); a speed jump inside
    the step is an impulse spread over it."""

    def __init__(self, t0, h):
        self.t0, self.h = t0, h

    def getTime(self):
        return self.t0

    def getTimeStep(self):
        return self.h
