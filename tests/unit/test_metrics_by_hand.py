"""Every metric of ``metrics.json`` by hand (docs/conventions.md), each joint in turn the extreme.

A metric that looked at some joints only, or counted a sample as saturated by one joint's
torque alone, would agree on some of these inputs and not on others: each of the three
joints holds in turn the largest joint error, torque, commanded torque and the only torque
beyond the limit.  The samples arrive in two batches, as a run streamed to disk gives them.
"""

import math

import numpy as np
import pytest

from deltactl.contract import METRIC_KEYS
from deltactl.simulation.metrics import MetricsAccumulator

LIMIT = 5.0  #: the drives' limit (N m)


def _samples(joint, n=200, seed=0):
    rng = np.random.default_rng([seed, joint])
    theta_d = rng.normal(size=(n, 3))
    theta = theta_d + 1e-3 * rng.normal(size=(n, 3))
    x_d = rng.normal(size=(n, 3))
    x = x_d + 1e-4 * rng.normal(size=(n, 3))
    u_cmd = rng.uniform(-4.0, 4.0, size=(n, 3))
    theta[n // 3, joint] += 0.05  # this joint's error, torque and command are the largest
    u_cmd[n // 2, joint] = 9.0
    u_cmd[n // 2 + 7, joint] = -7.0
    return theta, theta_d, x, x_d, np.clip(u_cmd, -LIMIT, LIMIT), u_cmd


def _by_hand(theta, theta_d, x, x_d, u, u_cmd):
    e, ex = theta - theta_d, np.linalg.norm(x - x_d, axis=1)
    return {"rms_joint_error_rad": math.sqrt(np.mean(e ** 2)),
            "max_joint_error_rad": np.max(np.abs(e)),
            "rms_platform_error_m": math.sqrt(np.mean(ex ** 2)),
            "max_platform_error_m": np.max(ex),
            "max_abs_torque_Nm": np.max(np.abs(u)),
            "torque_total_variation_Nm": np.sum(np.abs(np.diff(u, axis=0))),
            "wall_time_s": 1.5, "max_abs_commanded_torque_Nm": np.max(np.abs(u_cmd)),
            "saturated_fraction": np.mean(np.any(np.abs(u_cmd) > LIMIT, axis=1))}


@pytest.mark.parametrize("joint", [0, 1, 2])
def test_each_metric_over_every_joint(joint):
    data = _samples(joint)
    acc = MetricsAccumulator(LIMIT)
    for part in (slice(0, 77), slice(77, None)):
        acc.add(*(a[part] for a in data))
    got, want = acc.result(1.5), _by_hand(*data)
    assert list(got) == list(METRIC_KEYS)
    for key in METRIC_KEYS:
        assert got[key] == pytest.approx(want[key], rel=1e-12), key
    assert want["max_abs_commanded_torque_Nm"] == 9.0 and want["saturated_fraction"] == 2 / 200
