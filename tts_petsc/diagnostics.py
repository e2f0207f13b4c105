"""Diagnostics of a whole-tether state: energies, centre of mass, orbital-frame quantities,
libration angles, climber forces, on node-ordered (n_nodes, 9) arrays (the gathered state on
rank 0), so they cost nothing between output times.  The element energies, strains and
tensions are the compiled kernels' (:func:`tts_petsc.physics.kernels.element.element_outputs`),
the point masses' gravity the field's (the same compiled point functions the run uses).
"""
from __future__ import annotations

import numpy as np

from .layout import LAMBDA_DOF, P_DOF, V_DOFS, X_DOFS, element_arrays
from .physics import element as el
from .physics.gravity import model_for
from .physics.kernels.element import element_outputs, element_params
from .physics.kernels.jit import jit
from .physics.orbital import libration_angles


@jit
def element_pass(state, displaced, reference, mass, mu_l):
    """One pass over a node-ordered state (n, 9): its element arrays q, v (as
    :func:`tts_petsc.layout.element_arrays`), the element coordinates from the node displacements
    ``displaced`` and reference positions ``reference`` (as
    :func:`tts_petsc.layout.precise_element_coordinates`; ``displaced`` of no rows: none), and
    the angular momentum about the origin (3,), kg m^2/s: of each element's material, exact for
    the linear fields, mu_l l / 6 (X_a x (2 U_a + U_b) + X_b x (U_a + 2 U_b)) with
    U = V - w (X_b - X_a) / l (:func:`tts_petsc.physics.element.angular_momentum`), and of the
    point masses ``mass`` (n,), m X x V; and the sums of the centre of mass (7,): the total mass
    (kg), the first moment (3, kg m: mu_l l (X_a + X_b) / 2 an element, m X a point mass) and the
    linear momentum (3, kg m/s: mu_l l (U_a + U_b) / 2, m V)."""
    n = state.shape[0]
    q = np.empty((n - 1, 8))
    v = np.empty((n - 1, 8))
    precise = displaced.shape[0] == n
    local = np.empty((n - 1 if precise else 0, 8))
    L = np.zeros(3)
    cm = np.zeros(7)
    for k in range(n - 1):
        for i in range(3):
            q[k, i], q[k, 3 + i] = state[k, i], state[k + 1, i]
            v[k, i], v[k, 3 + i] = state[k, 3 + i], state[k + 1, 3 + i]
        q[k, 6], q[k, 7] = state[k, 6], state[k + 1, 6]
        v[k, 6], v[k, 7] = state[k, 7], state[k + 1, 7]
        if precise:
            for i in range(3):
                local[k, i] = displaced[k, i]
                local[k, 3 + i] = displaced[k + 1, i] + (reference[k + 1, i] - reference[k, i])
            local[k, 6], local[k, 7] = displaced[k, 6], displaced[k + 1, 6]
        l = q[k, 7] - q[k, 6]
        Xa, Xb = q[k, 0:3], q[k, 3:6]
        e = (Xb - Xa) / l
        Ua, Ub = v[k, 0:3] - v[k, 6] * e, v[k, 3:6] - v[k, 7] * e
        Pa, Pb = 2.0 * Ua + Ub, Ua + 2.0 * Ub
        c = mu_l * l / 6.0
        m_e = mu_l * l
        cm[0] += m_e
        for i in range(3):
            cm[1 + i] += m_e * 0.5 * (Xa[i] + Xb[i])
            cm[4 + i] += m_e * 0.5 * (Ua[i] + Ub[i])
        L[0] += c * ((Xa[1] * Pa[2] - Xa[2] * Pa[1]) + (Xb[1] * Pb[2] - Xb[2] * Pb[1]))
        L[1] += c * ((Xa[2] * Pa[0] - Xa[0] * Pa[2]) + (Xb[2] * Pb[0] - Xb[0] * Pb[2]))
        L[2] += c * ((Xa[0] * Pa[1] - Xa[1] * Pa[0]) + (Xb[0] * Pb[1] - Xb[1] * Pb[0]))
    for i in range(n):
        m = mass[i]
        if m != 0.0:
            X, V = state[i, 0:3], state[i, 3:6]
            L[0] += m * (X[1] * V[2] - X[2] * V[1])
            L[1] += m * (X[2] * V[0] - X[0] * V[2])
            L[2] += m * (X[0] * V[1] - X[1] * V[0])
        cm[0] += m
        for j in range(3):
            cm[1 + j] += m * state[i, j]
            cm[4 + j] += m * state[i, 3 + j]
    return q, v, local, L, cm


class Diagnostics:
    """Computes the output quantities of README "Outputs" from a whole-tether state."""

    def __init__(self, scene, nodes, node_mass, field, prescribed):
        self.scene = scene
        self.nodes = nodes
        self.mass = np.asarray(node_mass, float)
        self.field = field
        self.mu_l = scene.tether.linear_density
        self.EA = scene.tether.axial_stiffness
        self.gravity_model = model_for(scene.gravity.model)
        # the element kernels' parameters, positions relative to the field's origin
        self._params = element_params(self.mu_l, self.EA, 0.0, scene.gravity.quadrature, field.params,
                                      strain=scene.tether.strain)
        self.fixed_main = 0 in prescribed
        self.climber_nodes = nodes.climber_nodes()          # indexed by climber number
        self._line_ends = self._virtual_line_ends(nodes.count)
        self._no_rows = np.zeros((0, 9))

    def _virtual_line_ends(self, count):
        """The nodes at the ends of the virtual lines in tether order (Eq. 25): main -> nearest
        climber -> ... -> sub, whatever order the scene lists the climbers in; ``count`` nodes."""
        return np.concatenate([[0], np.sort(self.climber_nodes), [count - 1]]).astype(np.int64)

    def element_quantities(self, state, local=None, elements=None):
        """Per element (nc,) each: strain, tension (N), strain energy (J) from the element
        coordinates ``local`` when given (see :func:`tts_petsc.layout.precise_element_coordinates`),
        else from the state; kinetic and gravitational energy (J) from the state (its element
        arrays ``elements`` = (q, v) if known)."""
        q, v = element_arrays(state) if elements is None else elements
        out = element_outputs(q, v, self._params, True)
        if local is not None:
            out[:3] = element_outputs(local, v, self._params, False)[:3]
        return out

    def energies(self, state, local=None, quantities=None):
        """Kinetic, strain and gravitational energy (J); strain from the element coordinates
        ``local`` when given (:meth:`element_quantities`, or its result ``quantities``)."""
        out = self.element_quantities(state, local) if quantities is None else quantities
        X, V = state[:, X_DOFS], state[:, V_DOFS]
        kinetic = out[3].sum() + 0.5 * (self.mass * (V * V).sum(1)).sum()
        gravity = out[4].sum() + (self.mass * self.field.potential(X)).sum()
        return kinetic, out[2].sum(), gravity

    def orbiting_kinetic_energy(self, state, r_cm, v_cm, elements=None, kinetic=None):
        """Kinetic energy relative to the orbiting frame, J: of the velocities
        v - v_cm - Omega x (x - r_cm), where r_cm, v_cm are the centre of mass's position and
        velocity (:meth:`centre_of_mass`) and Omega = r_cm x v_cm / |r_cm|^2 is the rate of its
        orbital frame.  It leaves out what the orbit carries (the centre of mass's motion, and
        the rigid turning of the whole system with its orbital frame: König's split), keeping the
        libration, the vibration and the climbers' motion along the tether.  Under uniform
        gravity there is no orbit: the kinetic energy in the inertial (the ground's) frame, where
        a falling system's motion is seen (``kinetic``, J, if known).  Exact for the elements'
        linear fields, as :meth:`energies`: the subtracted field is linear in x.  ``elements``:
        the state's element arrays (q, v), if known."""
        if not self.gravity_model.orbiting and kinetic is not None:
            return float(kinetic)
        X = state[:, X_DOFS]
        u = state[:, V_DOFS]
        if self.gravity_model.orbiting:
            (rx, ry, rz), (vx, vy, vz) = r_cm, v_cm
            ox, oy, oz = np.array([ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx]) / float(r_cm @ r_cm)
            rotation = np.array([[0.0, oz, -oy], [-oz, 0.0, ox], [oy, -ox, 0.0]])   # rho @ it = Omega x rho
            u = u - v_cm - (X - r_cm) @ rotation
        q, v = element_arrays(state) if elements is None else elements
        v = v.copy()                                  # the same element velocities, V replaced by u
        v[:, el.XA], v[:, el.XB] = u[:-1], u[1:]
        tether = float(element_outputs(q, v, self._params, False)[3].sum())
        return tether + 0.5 * float(self.mass @ (u * u).sum(1))

    def angular_momentum(self, state):
        """About the origin, (3,) kg m^2/s: the elements' material and the point masses
        (:func:`element_pass`)."""
        return element_pass(state, self._no_rows, self._no_rows, self.mass, self.mu_l)[3]

    def centre_of_mass(self, state, elements=None, sums=None):
        """CM position and velocity; with a fixed (dominant) main satellite, the main satellite's.
        ``elements``: the state's (q, v), or ``sums``: its :func:`element_pass` sums, if known."""
        if self.fixed_main:
            return state[0, X_DOFS].copy(), state[0, V_DOFS].copy()
        if sums is not None:
            return sums[1:4] / sums[0], sums[4:7] / sums[0]
        q, v = element_arrays(state) if elements is None else elements
        m_el = self.mu_l * (q[:, el.PB] - q[:, el.PA])
        X, V = state[:, X_DOFS], state[:, V_DOFS]
        M = m_el.sum() + self.mass.sum()
        r = (m_el[:, None] * 0.5 * (q[:, el.XA] + q[:, el.XB])).sum(0) + (self.mass[:, None] * X).sum(0)
        p = el.momentum(self.mu_l, q, v).sum(0) + (self.mass[:, None] * V).sum(0)
        return r / M, p / M

    def output_rows(self, state, displaced=None, reference=None):
        """Everything an output time records, as a dict of numpy arrays.

        ``displaced`` and ``reference``: the same state as node displacements from reference
        positions (rotating frame); strains are then computed from small numbers."""
        X = state[:, X_DOFS]
        q, v, local, angular_momentum, sums = element_pass(
            state, self._no_rows if displaced is None else displaced,
            self._no_rows if reference is None else reference, self.mass, self.mu_l)
        elements = (q, v)
        local = None if displaced is None else local
        r_cm, v_cm = self.centre_of_mass(state, elements, sums)
        axes = self.gravity_model.output_axes(r_cm, v_cm)
        X_orb = (X - r_cm) @ axes.T
        chain = self._line_ends if self._line_ends[-1] == len(state) - 1 else self._virtual_line_ends(len(state))
        alpha, beta = libration_angles(X_orb[chain[1:]] - X_orb[chain[:-1]])
        quantities = self.element_quantities(state, local, elements)
        element_strain, tension = quantities[0], quantities[1]
        kinetic, strain, gravity = self.energies(state, quantities=quantities)
        #: the last frame's kinetic energy relative to the orbiting frame, J (not an output of the
        #: files: the energy-balance warning's scale, hooks.energy.visible_energy)
        self.kinetic_orbiting = self.orbiting_kinetic_energy(state, r_cm, v_cm, elements, kinetic)
        cn = self.climber_nodes
        return {
            "libration/alpha": alpha, "libration/beta": beta,
            "climbers/material_coordinate": state[cn, P_DOF],
            "climbers/position_orbital": X_orb[cn],
            "climbers/drive_force": state[cn, LAMBDA_DOF],
            "climbers/tension_adjacent": np.stack([tension[cn - 1], tension[cn]], axis=-1) if len(cn) else np.zeros((0, 2)),
            "satellites/position_orbital": X_orb[[0, -1]],
            "cm/position_inertial": r_cm, "cm/radius": np.linalg.norm(r_cm),
            "energy/kinetic": kinetic, "energy/strain": strain, "energy/gravity": gravity,
            "energy/total": kinetic + strain + gravity,
            "angular_momentum": angular_momentum,
            "tether/position_inertial": X, "tether/position_orbital": X_orb,
            "tether/velocity_inertial": state[:, V_DOFS], "tether/material_coordinate": state[:, P_DOF],
            "tether/element_tension": tension, "tether/element_strain": element_strain,
        }
