"""The energy balance E(t) - E(0) = W(t) (W the drive work) at output times: the energy scale it
is judged on (:func:`visible_energy`) and its largest residual (:class:`EnergyBalance`)."""
from __future__ import annotations

from .base import Hook


def visible_energy(view, rows, strain_initial):
    """The energy a run's user sees move at an output, J: the largest of the drive work |W|, the
    kinetic energy relative to the orbiting frame (``view.kinetic_orbiting``:
    :meth:`tts_petsc.diagnostics.Diagnostics.orbiting_kinetic_energy`; the climbers', the
    tether's and the satellites' motion about the centre of mass, with the rigid turning at the
    orbital rate left out; under uniform gravity the kinetic energy in the inertial frame) and
    the change of the strain energy since ``strain_initial`` (J).

    The scale the energy balance residual is judged on (:class:`EnergyBalance`,
    :class:`~tts_petsc.hooks.accuracy.AccuracyWatch`).  Not the inertial kinetic and gravity
    energies: in orbit they swing by ~1e6-1e7 J a run (the centre of mass's orbit, the whole
    system turning with it), energy the integrator carries in the reference motion of the
    rotating frame almost exactly, and which hid residuals of the size of all the drive work.
    The libration's gravity-gradient energy and the pendulum's potential energy under uniform
    gravity are exchanged with this kinetic energy, so they are of its size."""
    return max(abs(float(rows["energy/drive_work"])), view.kinetic_orbiting,
               abs(float(rows["energy/strain"]) - strain_initial))


class EnergyBalance(Hook):
    """Tracks the energy balance total - total(0) = drive_work at output times (rank 0) and
    reports its largest residual among the run's figures (``energy_residual_max``, J, and the
    energy scale it is measured against, ``energy_scale``, J: the largest :func:`visible_energy`
    of the run).  Not meaningful with a prescribed (``fixed``) body that moves (on its orbit),
    whose constraint does work: the figure is then NaN (a body fixed under uniform gravity does
    no work)."""

    def __init__(self):
        self.residual_max = 0.0
        self.scale = 0.0
        self._strain_initial = None

    def output(self, view, rows):
        if rows is None:
            return
        if self._strain_initial is None:
            self._strain_initial = float(rows["energy/strain"])
        residual = rows["energy/total"] - view.energy_initial - rows["energy/drive_work"]
        self.residual_max = max(self.residual_max, abs(float(residual)))
        self.scale = max(self.scale, visible_energy(view, rows, self._strain_initial))

    def finish(self, view, result):
        result.figures["energy_residual_max"] = float("nan") if view.prescribed_body_moves else self.residual_max
        result.figures["drive_work"] = float(view.drive_work)
        result.figures["energy_scale"] = self.scale
