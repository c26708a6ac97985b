"""Tracking and torque metrics of a closed-loop run (the keys of ``metrics.json``)."""

import numpy as np

__all__ = ["METRIC_KEYS", "compute_metrics"]

METRIC_KEYS = (
    "rms_joint_error_rad", "max_joint_error_rad", "rms_platform_error_m", "max_platform_error_m",
    "max_abs_torque_Nm", "torque_total_variation_Nm", "wall_time_s",
)


def compute_metrics(theta, theta_d, x, x_d, u, wall_time_s):
    """Metrics over the output samples (arrays of shape (N, 3)); see the conventions."""
    e = np.asarray(theta) - np.asarray(theta_d)
    ex = np.linalg.norm(np.asarray(x) - np.asarray(x_d), axis=1)
    u = np.asarray(u)
    return {
        "rms_joint_error_rad": float(np.sqrt(np.mean(e ** 2))),
        "max_joint_error_rad": float(np.max(np.abs(e))),
        "rms_platform_error_m": float(np.sqrt(np.mean(ex ** 2))),
        "max_platform_error_m": float(np.max(ex)),
        "max_abs_torque_Nm": float(np.max(np.abs(u))),
        "torque_total_variation_Nm": float(np.sum(np.abs(np.diff(u, axis=0)))),
        "wall_time_s": float(wall_time_s),
    }
