"""The result's output series: :class:`Series` stacks the per-output quantities of every output
into :class:`~tts_petsc.result.Result` and the run's summary figures from them."""
from __future__ import annotations

import numpy as np

from ..result import SERIES
from .base import Hook


class Series(Hook):
    """Stacks the per-output quantities (:data:`tts_petsc.result.SERIES`) into the result, and
    the run's summary figures from them (rank 0); with ``keep_rows`` every output's rows too
    (``Result.rows``, a dict of read-only arrays each)."""

    def __init__(self, keep_rows=False):
        self.keep_rows = keep_rows
        self.times = []
        self.columns = {name: [] for name in SERIES}     #: each series' values, output by output
        self.kept = []
        self.tension_min, self.tension_max = np.inf, -np.inf

    def output(self, view, rows):
        if rows is None:
            return
        self.times.append(view.time)
        for name in SERIES:
            self.columns[name].append(np.asarray(rows[name]))
        tension = rows["tether/element_tension"]
        self.tension_min = min(self.tension_min, float(tension.min()))
        self.tension_max = max(self.tension_max, float(tension.max()))
        if self.keep_rows:
            self.kept.append(dict(rows))

    def finish(self, view, result):
        result.times = np.asarray(self.times)
        if self.times:
            result.series = {name: np.stack(values) for name, values in self.columns.items()}
            alpha, beta = result.series["libration/alpha"], result.series["libration/beta"]
            result.figures.update({
                "max_abs_alpha_deg": np.degrees(np.abs(alpha).max(axis=0)).tolist(),
                "max_abs_beta_deg": np.degrees(np.abs(beta).max(axis=0)).tolist(),
                "tension_min": self.tension_min, "tension_max": self.tension_max,
            })
            force = result.series["climbers/drive_force"]
            if force.size:
                result.figures["max_abs_drive_force"] = np.abs(force).max(axis=0).tolist()
        result.rows = self.kept
