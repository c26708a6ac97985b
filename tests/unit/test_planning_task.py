"""The pick-and-place task: defaults, the values it refuses, and the robot it cannot do (one-line errors)."""

import math

import numpy as np
import pytest

from deltactl import Delta
from deltactl.errors import InvalidInput
from deltactl.planning.task import PAPER_TORQUE_LIMIT, STANDARD_ACROSS, check_task, make_task
from deltactl.simulation.joint_reference import joint_reference
from deltactl.simulation.presets import preset


def test_the_standard_cycle_is_centred_on_each_robots_working_plane():
    for robot, z, limit in (("paper", 0.7, PAPER_TORQUE_LIMIT), ("industrial", 1.1, 400.0)):
        task = make_task(robot)
        assert np.allclose(task.pick, [-STANDARD_ACROSS / 2, 0, z])
        assert np.allclose(task.place, [STANDARD_ACROSS / 2, 0, z])
        assert task.lift == 0.025 and task.payload == 0.0
        assert task.params.torque_limit == limit and task.torque_margin == 0.2
        assert task.limits.torque == pytest.approx(0.8 * limit)  # the default margin kept free
        assert make_task(robot, torque_margin=0).limits.torque == limit
        assert math.isinf(task.limits.speed) and math.isinf(task.limits.jerk)
    assert "estimate" in make_task("paper").torque_limit_source
    t = make_task("industrial", payload=1.5, torque_limit=300, speed_limit=6, jerk_limit=1e4)
    assert t.params.payload == 1.5 and t.limits.torque == 240
    assert t.limits.speed == 6 and t.limits.jerk == 1e4
    assert t.torque_limit_source == "given"


def test_the_paper_robots_torque_estimate_is_the_industrial_presets_headroom():
    """400 N m over the industrial task's peak, applied to the paper task's peak, is about 40 N m."""
    peaks = {}
    for name in ("paper", "industrial"):
        pre = preset(name)
        robot = Delta(pre.params)
        ref = joint_reference(robot, pre.trajectory, np.linspace(0.0, 1.0, 1001))
        peaks[name] = np.max(np.abs(robot.inverse_dynamics(ref.theta, ref.dtheta, ref.ddtheta)))
    headroom = 400.0 / peaks["industrial"]
    assert 8.0 < headroom < 8.5
    assert abs(headroom * peaks["paper"] - PAPER_TORQUE_LIMIT) < 1.0


@pytest.mark.parametrize("kw, words", [
    ({"payload": -1.0}, "payload"), ({"lift": 0.0}, "lift"), ({"lift": -0.01}, "lift"),
    ({"torque_limit": -5.0}, "torque limit"), ({"speed_limit": 0.0}, "speed limit"),
    ({"jerk_limit": -1.0}, "jerk limit"), ({"pick": [np.nan, 0, 0.7]}, "pick"), ({"place": [1, 2]}, "place"),
    ({"robot": "scara"}, "robot"), ({"payload": math.inf}, "payload"),
])
def test_invalid_values_are_refused(kw, words):
    with pytest.raises(InvalidInput, match=words):
        make_task(**kw)


@pytest.fixture(scope="module")
def paper():
    return Delta(make_task("paper").params)


@pytest.mark.parametrize("kw, words", [
    ({"pick": [0.0, 0.0, 2.0]}, "outside the workspace"),
    ({"place": [0.0, 0.0, 0.1]}, "outside the workspace"),
    ({"pick": [0.63, 0.0, 0.7]}, "singularity"),
    ({"lift": 0.2}, "the path over a lift of 200 mm passes within 0.05 of a singularity"),
])
def test_points_and_lifts_the_robot_cannot_do_are_refused(paper, kw, words):
    with pytest.raises(InvalidInput, match=words):
        check_task(paper, make_task("paper", **kw))


def test_a_torque_limit_that_cannot_hold_the_payload_at_rest_is_refused(paper):
    task = make_task("paper", payload=1.0)
    robot = Delta(task.params)
    path = check_task(robot, task)
    need = np.max(np.abs(robot.equilibrium_torque(path.sample(4001))))  # the static torque along the path
    assert need > np.max(np.abs(robot.equilibrium_torque(task.pick)))
    with pytest.raises(InvalidInput, match="cannot hold") as err:
        check_task(robot, make_task("paper", payload=1.0, torque_limit=0.99 * need,
                                    torque_margin=0))
    assert f"{need:.3g} N m" in str(err.value)
    # just enough to hold it
    check_task(robot, make_task("paper", payload=1.0, torque_limit=1.01 * need, torque_margin=0))
    with pytest.raises(InvalidInput, match="--torque-margin"):  # but not with 20 % of it kept free
        check_task(robot, make_task("paper", payload=1.0, torque_limit=1.01 * need))
