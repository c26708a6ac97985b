"""Tracking and torque metrics of a closed-loop run (the keys of ``metrics.json``).

:class:`MetricsAccumulator` takes the output samples in consecutive batches, so a
run streamed to disk chunk by chunk gets the same metrics as one held in memory
(to rounding: sums over batches are added in batch order).

A run that tracks a plan (:attr:`CsvTrajectory.checkpoints
<deltactl.simulation.trajectory_csv.CsvTrajectory>` of a plan's ``trajectory.csv``) adds a
metric per checkpoint, ``place_error_m`` and ``pick_error_m``: the platform's distance from
the place (pick) point at the planned arrival there, computed as the norm of the platform
error ``x - x_d`` at that instant (the plan's ``x_d`` is the point there, to the fit's
1e-10 m), linearly interpolated between the two output samples around it; None if the run
ends before it.  The error varies slowly, so the interpolation is far finer than
interpolating ``x`` itself, which accelerates hard into the arrival.
"""

import math

import numpy as np

from deltactl.contract import METRIC_KEYS

__all__ = ["METRIC_KEYS", "MetricsAccumulator", "compute_metrics"]


class MetricsAccumulator:
    """Running sums and maxima of the metrics over batches of output samples."""

    def __init__(self, limit=math.inf, checkpoints=()):
        self.samples, self.limit = 0, float(limit)
        self._checks = {name: float(t) for name, t in dict(checkpoints).items()}
        self._found, self._last = {}, None
        self._e2 = self._ex2 = 0.0
        self._e_max = self._ex_max = self._u_max = self._cmd_max = 0.0
        self._tv = 0.0
        self._saturated = 0
        self._u_last = None

    def add(self, theta, theta_d, x, x_d, u, u_cmd=None, t=None):
        """Add a batch of samples (arrays of shape (N, 3)); ``u`` applied, ``u_cmd`` requested
        (default ``u``); ``t`` (N,), s, their times (needed for the checkpoints)."""
        u = np.asarray(u, float)
        if not len(u):
            return
        if self._checks and t is not None:
            self._checkpoints(np.asarray(t, float), np.asarray(x, float) - np.asarray(x_d, float))
        u_cmd = u if u_cmd is None else np.asarray(u_cmd, float)
        self._cmd_max = max(self._cmd_max, float(np.max(np.abs(u_cmd))))
        self._saturated += int(np.count_nonzero(np.any(np.abs(u_cmd) > self.limit, axis=1)))
        e = np.asarray(theta) - np.asarray(theta_d)
        ex = np.linalg.norm(np.asarray(x) - np.asarray(x_d), axis=1)
        self._e2 += float(np.sum(e ** 2))
        self._ex2 += float(np.sum(ex ** 2))
        self._e_max = max(self._e_max, float(np.max(np.abs(e))))
        self._ex_max = max(self._ex_max, float(np.max(ex)))
        self._u_max = max(self._u_max, float(np.max(np.abs(u))))
        uu = u if self._u_last is None else np.vstack([self._u_last, u])
        self._tv += float(np.sum(np.abs(np.diff(uu, axis=0))))
        self._u_last = u[-1:].copy()
        self.samples += len(u)

    def _checkpoints(self, t, e):
        """The error's norm at each checkpoint in this batch (or between it and the last one)."""
        if self._last is not None:
            t, e = np.concatenate([self._last[0], t]), np.vstack([self._last[1], e])
        for name, tc in self._checks.items():
            if name not in self._found and t[0] <= tc <= t[-1]:
                at = [np.interp(tc, t, e[:, i]) for i in range(3)]
                self._found[name] = float(np.linalg.norm(at))
        self._last = (t[-1:], e[-1:])

    def result(self, wall_time_s):
        """The metrics dict (:data:`METRIC_KEYS`); every tracking metric is NaN without samples."""
        n = self.samples
        if n == 0:
            out = dict.fromkeys(METRIC_KEYS, math.nan)
        else:
            out = {
                "rms_joint_error_rad": math.sqrt(self._e2 / (3 * n)),
                "max_joint_error_rad": self._e_max,
                "rms_platform_error_m": math.sqrt(self._ex2 / n),
                "max_platform_error_m": self._ex_max,
                "max_abs_torque_Nm": self._u_max,
                "torque_total_variation_Nm": self._tv,
            }
        out["wall_time_s"] = float(wall_time_s)
        out["max_abs_commanded_torque_Nm"] = self._cmd_max if n else math.nan
        out["saturated_fraction"] = self._saturated / n if n else math.nan
        out.update({name: self._found.get(name) for name in self._checks})
        return out


def compute_metrics(theta, theta_d, x, x_d, u, wall_time_s, u_cmd=None, limit=math.inf):
    """Metrics over the output samples (arrays of shape (N, 3)); see ``docs/conventions.md``."""
    acc = MetricsAccumulator(limit)
    acc.add(theta, theta_d, x, x_d, u, u_cmd)
    return acc.result(wall_time_s)
