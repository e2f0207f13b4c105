"""Diagnostics of a whole-tether state: energies, centre of mass, orbital-frame quantities,
libration angles, climber forces, on node-ordered (n_nodes, 9) arrays (the gathered state on
rank 0), so they cost nothing between output times.  The element energies, strains and
tensions are the compiled kernels' (:func:`tts_petsc.physics.kernels.element.element_outputs`),
the point masses' gravity the field's (the same compiled point functions the run uses).
"""
from __future__ import annotations

import numpy as np

from .layout import LAMBDA_DOF, P_DOF, V_DOFS, X_DOFS, element_arrays, precise_element_coordinates
from .physics import element as el
from .physics.gravity import model_for
from .physics.kernels.element import element_outputs, element_params
from .physics.orbital import libration_angles
from .physics.vectors import cross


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
        self._massive = np.flatnonzero(self.mass)            # the point masses' nodes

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

    def angular_momentum(self, state, elements=None):
        """About the origin, (3,) kg m^2/s: the elements' material (exact for the linear
        fields, :func:`tts_petsc.physics.element.angular_momentum`) and the point masses, in one
        weighted sum of cross products.  ``elements``: the state's (q, v), if known."""
        q, v = element_arrays(state) if elements is None else elements
        X, V = state[:, X_DOFS], state[:, V_DOFS]
        Xa, Xb = q[:, el.XA], q[:, el.XB]
        l = q[:, el.PB] - q[:, el.PA]
        e = (Xb - Xa) / l[:, None]
        Ua, Ub = v[:, el.XA] - v[:, el.PA, None] * e, v[:, el.XB] - v[:, el.PB, None] * e
        # per element mu_l l / 6 (Xa x (2 Ua + Ub) + Xb x (Ua + 2 Ub)), per point mass m X x V
        massive = self._massive
        c = self.mu_l * l / 6.0
        arms = np.concatenate([Xa, Xb, X[massive]])
        momenta = np.concatenate([2.0 * Ua + Ub, Ua + 2.0 * Ub, V[massive]])
        return np.concatenate([c, c, self.mass[massive]]) @ cross(arms, momenta)

    def centre_of_mass(self, state, elements=None):
        """CM position and velocity; with a fixed (dominant) main satellite, the main satellite's.
        ``elements``: the state's (q, v), if known."""
        if self.fixed_main:
            return state[0, X_DOFS].copy(), state[0, V_DOFS].copy()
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
        elements = element_arrays(state)
        r_cm, v_cm = self.centre_of_mass(state, elements)
        axes = self.gravity_model.output_axes(r_cm, v_cm)
        X_orb = (X - r_cm) @ axes.T
        # Virtual lines in tether order (Eq. 25): main -> nearest climber -> ... -> sub, whatever
        # order the scene lists the climbers in.
        chain = np.concatenate([[0], np.sort(self.climber_nodes), [len(state) - 1]])
        alpha, beta = libration_angles(X_orb[chain[1:]] - X_orb[chain[:-1]])
        local = None if displaced is None else precise_element_coordinates(displaced, reference)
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
            "angular_momentum": self.angular_momentum(state, elements),
            "tether/position_inertial": X, "tether/position_orbital": X_orb,
            "tether/velocity_inertial": state[:, V_DOFS], "tether/material_coordinate": state[:, P_DOF],
            "tether/element_tension": tension, "tether/element_strain": element_strain,
        }
