"""The figures a sweep's summary compares, computed while a member runs (a hook; no PETSc).

Every figure is a function of the member's output times, so each equals what its ``result.h5``
gives (``tests/test_sweep.py`` recomputes them from the file):

=============================  ===============================================================
``max_abs_alpha_deg``          per line: max over outputs of abs(alpha) (Eq. 25; lines main ->
``max_abs_beta_deg``           climbers in tether order -> sub), degrees
``residual_alpha_deg``         per line: max abs(alpha), abs(beta) over the outputs at or after
``residual_beta_deg``          the last climber's arrival (``last_arrival_s``, to 1e-6 s); NaN if
                               the run ends before it; the whole run without climbers
``residual_tether_alpha_deg``  the same for the chord main -> sub satellite (the libration of
``residual_tether_beta_deg``   the system as a whole)
``tension_min_N``              min and max element tension over the outputs
``tension_max_N``
``slack_time_s``               time with an element slack: the sum of the output intervals
                               (t_k-1, t_k] whose output k has an element tension <= 0
``max_drive_force_N``          per climber: max abs(drive force) over the outputs
``max_drive_power_W``          per climber: max over the outputs of abs(F_j dp_j/dt), dp_j/dt the
                               prescribed path's rate (``physics/profiles.py``)
``drive_work_J``               drive work at the end of the run (``/energy/drive_work``)
``energy_residual_J``          max abs(E - E0 - W) over the outputs (NaN with a fixed body)
``main_displacement_m``        distance of each satellite's orbital-frame position at the last
``sub_displacement_m``         output from the first one, and its Z_o component (toward the
``main_displacement_z_m``      Earth)
``sub_displacement_z_m``
``last_arrival_s``             arrival time of the last climber (s)
=============================  ===============================================================

With ``samples`` (output times), the climbers' orbital positions and the lines' alpha and beta
at those times are kept too (NaN where a sample is not an output time of the member).
"""
from __future__ import annotations

import numpy as np

from ..hooks import Hook
from ..physics.orbital import libration_angles
from ..physics.profiles import arrival_time, climber_path

#: Figures in summary order, and what a list figure is indexed by.
FIGURES = {
    "max_abs_alpha_deg": "line", "max_abs_beta_deg": "line",
    "residual_alpha_deg": "line", "residual_beta_deg": "line",
    "residual_tether_alpha_deg": None, "residual_tether_beta_deg": None,
    "tension_min_N": None, "tension_max_N": None, "slack_time_s": None,
    "max_drive_force_N": "climber", "max_drive_power_W": "climber",
    "drive_work_J": None, "energy_residual_J": None,
    "main_displacement_m": None, "sub_displacement_m": None,
    "main_displacement_z_m": None, "sub_displacement_z_m": None,
    "last_arrival_s": None,
}
#: Sample times match output times to this (s), as ``postprocess/convergence_index.py``.
SAMPLE_TOLERANCE = 1e-6


class SweepFigures(Hook):
    """Accumulates the summary figures at output times (on the member's rank 0) and fills
    :attr:`figures` and :attr:`samples` at the end; :attr:`result` is the run's result then (also
    when the run was interrupted)."""

    def __init__(self, samples=()):
        self.sample_times = np.asarray(samples, float)
        self.figures, self.samples, self.result = {}, {}, None

    def start(self, view):
        climbers = view.scene.climbers
        self.last_arrival = max((arrival_time(c) for c in climbers), default=0.0)
        lines, q = len(climbers) + 1, len(climbers)
        self.residual_alpha = np.full(lines, np.nan)
        self.residual_beta = np.full(lines, np.nan)
        self.residual_chord = np.full(2, np.nan)
        self.power_max = np.zeros(q)
        self.slack_time = 0.0
        self.previous_time = None
        self.first_satellites = self.last_satellites = None
        ns = len(self.sample_times)
        self.sample_position = np.full((ns, q, 3), np.nan)
        self.sample_alpha = np.full((ns, lines), np.nan)
        self.sample_beta = np.full((ns, lines), np.nan)

    def output(self, view, rows):
        if rows is None:
            return
        t = view.time
        satellites = np.asarray(rows["satellites/position_orbital"], float)
        if self.first_satellites is None:
            self.first_satellites = satellites.copy()
        self.last_satellites = satellites.copy()
        if self.previous_time is not None and float(np.min(rows["tether/element_tension"])) <= 0.0:
            self.slack_time += t - self.previous_time
        self.previous_time = t
        alpha, beta = np.asarray(rows["libration/alpha"]), np.asarray(rows["libration/beta"])
        if t >= self.last_arrival - SAMPLE_TOLERANCE:
            chord = np.array(libration_angles(satellites[1] - satellites[0]))
            self.residual_alpha = np.fmax(self.residual_alpha, np.abs(alpha))
            self.residual_beta = np.fmax(self.residual_beta, np.abs(beta))
            self.residual_chord = np.fmax(self.residual_chord, np.abs(chord))
        force = np.asarray(rows["climbers/drive_force"], float)
        if force.size:
            rate = np.array([climber_path(c, t)[1] for c in view.scene.climbers])
            self.power_max = np.maximum(self.power_max, np.abs(force * rate))
        for k in np.flatnonzero(np.abs(self.sample_times - t) <= SAMPLE_TOLERANCE):
            self.sample_position[k] = rows["climbers/position_orbital"]
            self.sample_alpha[k], self.sample_beta[k] = alpha, beta

    def finish(self, view, result):
        self.result = result
        figures = result.figures
        if "max_abs_alpha_deg" not in figures:          # no output at all (rank > 0, or none made)
            return
        q = len(view.scene.climbers)
        moved = (self.last_satellites - self.first_satellites) if self.first_satellites is not None \
            else np.full((2, 3), np.nan)
        self.figures = {
            "max_abs_alpha_deg": list(figures["max_abs_alpha_deg"]),
            "max_abs_beta_deg": list(figures["max_abs_beta_deg"]),
            "residual_alpha_deg": np.degrees(self.residual_alpha).tolist(),
            "residual_beta_deg": np.degrees(self.residual_beta).tolist(),
            "residual_tether_alpha_deg": float(np.degrees(self.residual_chord[0])),
            "residual_tether_beta_deg": float(np.degrees(self.residual_chord[1])),
            "tension_min_N": float(figures["tension_min"]), "tension_max_N": float(figures["tension_max"]),
            "slack_time_s": float(self.slack_time),
            "max_drive_force_N": list(figures.get("max_abs_drive_force", [])) if q else [],
            "max_drive_power_W": self.power_max.tolist(),
            "drive_work_J": float(figures["drive_work"]),
            "energy_residual_J": float(figures["energy_residual_max"]),
            "main_displacement_m": float(np.linalg.norm(moved[0])),
            "sub_displacement_m": float(np.linalg.norm(moved[1])),
            "main_displacement_z_m": float(moved[0, 2]), "sub_displacement_z_m": float(moved[1, 2]),
            "last_arrival_s": float(self.last_arrival),
        }
        if len(self.sample_times):
            self.samples = {"time": self.sample_times.tolist(),
                            "climbers_position_orbital_m": self.sample_position.tolist(),
                            "alpha_deg": np.degrees(self.sample_alpha).tolist(),
                            "beta_deg": np.degrees(self.sample_beta).tolist()}
