"""Every joint's limit: a plan whose binding torque is on joint 3, checked from its own file.

The Delta is symmetric under a turn of 120 degrees about the vertical: turning the pick and
place points by 120 degrees turns joint i's motion into joint i+1's.  The same path at 20
and 260 degrees (a third of a turn apart) must therefore take the same time, with the
joints' peak torques permuted.  At 260 degrees the torque that limits the time scaling is
joint 3's alone (joint 1 reaches 58 %, joint 2 91 % of it): the plan written by
``deltactl plan`` keeps it within the limit, by the model's ``M ddtheta + C dtheta +
D dtheta + g`` evaluated here from the written angles, rates and accelerations.
"""

import json
import math

import numpy as np
import pytest

from deltactl import Delta
from deltactl.cli import main
from deltactl.planning import make_task, plan_cycle
from deltactl.planning.output import plan_samples
from deltactl.planning.task import PLANNING_FRACTION, STANDARD_ACROSS, WORKING_HEIGHT, check_task
from deltactl.planning.timescale import shortest_duration
from tests.reference.laws import ModelTerms


def _task(degrees):
    a, z = STANDARD_ACROSS / 2, WORKING_HEIGHT["paper"]
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return [-a * c, -a * s, z], [a * c, a * s, z]


def _csv_point(p):
    return ",".join(f"{v:.17g}" for v in p)


def test_every_joints_torque_limits_the_time_scaling(tmp_path):
    pick, place = _task(260.0)
    out = tmp_path / "plan"
    assert main(["plan", "--method", "polynomial", "--payload", "0.5", "--pick", _csv_point(pick),
                 "--place", _csv_point(place), "--out", str(out)]) == 0
    rec = json.loads((out / "plan.json").read_text())
    data = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    col = lambda name: np.column_stack([data[f"{name}{i}"] for i in (1, 2, 3)])  # noqa: E731
    th, dth, ddth, u = col("theta"), col("dtheta"), col("ddtheta"), col("u")
    terms = ModelTerms(Delta(make_task("paper", payload=0.5).params), th, dth)
    by_hand = (np.einsum("nij,nj->ni", terms.M, ddth)
               + np.einsum("nij,nj->ni", terms.C + terms.D, dth) + terms.g)
    limit = rec["torque_limit_Nm"]
    np.testing.assert_allclose(u, by_hand, rtol=0, atol=1e-9 * limit)  # the file's are the model's
    planned = rec["planned_torque_limit_Nm"]  # the limit less the torque margin kept for feedback
    assert planned == limit * (1 - rec["torque_margin"])
    peak = np.max(np.abs(by_hand), axis=0) / planned
    assert np.all(peak <= PLANNING_FRACTION), peak  # on every joint
    assert peak[2] > 0.99 * PLANNING_FRACTION and np.all(peak[:2] < 0.95 * PLANNING_FRACTION), peak
    np.testing.assert_allclose(rec["peak_torque_Nm"], peak * planned, rtol=1e-12)  # plan.json

    turned = plan_cycle(make_task("paper", payload=0.5, pick=_task(20.0)[0], place=_task(20.0)[1]),
                        "polynomial")
    # equal to the bisection's bracket (1e-5 of the time): measured equal, the peaks to 2e-15
    legs = [leg["motion_time_s"] for leg in rec["legs"]]
    np.testing.assert_allclose(legs, [leg.duration for leg in turned.cycle.legs], rtol=2e-5)
    turned_peaks = turned.verification["peaks"]["torque_Nm"]
    np.testing.assert_allclose(rec["peak_torque_Nm"], np.roll(turned_peaks, 2), rtol=5e-5)


@pytest.mark.parametrize("limit, value", [("speed", 3.3), ("jerk", 3e4)])
def test_every_joints_speed_and_jerk_limit_the_time_scaling(limit, value):
    """As for the torque: at 260 degrees joint 3's rate (jerk) is the largest, 1.2 (1.05) times the
    next; every joint keeps the limit and the time equals the path's turned by 240 degrees."""
    kw = {f"{limit}_limit": value}
    tasks = [make_task("paper", payload=0.5, pick=_task(d)[0], place=_task(d)[1], **kw)
             for d in (260.0, 20.0)]
    plan = plan_cycle(tasks[0], "polynomial")
    # the turned path only gives its legs' durations: the planner's own bisection, without the
    # plan's cycloidal baseline and verification (plan_cycle's polynomial legs are these)
    robot = Delta(tasks[1].params)
    path = check_task(robot, tasks[1])
    turned = [shortest_duration(robot, path, "polynomial", tasks[1].limits, reverse=r)
              for r in (False, True)]
    _, _, th, dth, ddth, _ = plan_samples(plan)
    motion = dth if limit == "speed" else np.diff(ddth, axis=0) / 1e-3  # the jerk between samples
    peak = np.max(np.abs(motion), axis=0) / value
    assert np.all(peak <= PLANNING_FRACTION), peak
    # joint 3's binds (its jerk over the 1 ms samples is 4 % below the check's over 0.5 ms)
    assert peak[2] > 0.95 * PLANNING_FRACTION and np.all(peak[:2] < 0.97 * peak[2]), peak
    legs = [leg.duration for leg in plan.cycle.legs]
    np.testing.assert_allclose(legs, turned, rtol=2e-5)  # the bisection's bracket
