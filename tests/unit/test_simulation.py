"""``simulate`` and ``Horizon`` as an API: samples and timing, the sampled hold, divergence, plan reuse, refusals."""

import numpy as np
import pytest

from deltactl import SimulationDiverged, simulate
from deltactl.control.controllers import SMC
from deltactl.simulation.horizon import Horizon
from deltactl.simulation.runner import run_horizon


def test_sampled_mode_holds_torque_over_each_period(robot):
    r = simulate("smc", robot=robot, duration=0.02, mode="sampled", control_rate=1000.0,
                 output_rate=10000.0)
    u = r.u[:-1].reshape(-1, 10, 3)  # 10 RK4 steps per 1 kHz period
    assert np.all(u == u[:, :1, :])
    assert np.any(np.diff(u[:, 0, :], axis=0) != 0)


def test_output_samples_are_every_kth_step(robot):
    a = simulate("ctc", robot=robot, duration=0.02, output_rate=10000.0)
    b = simulate("ctc", robot=robot, duration=0.02, output_rate=1000.0)
    assert len(a.t) == 201 and len(b.t) == 21
    np.testing.assert_array_equal(a.theta[::10], b.theta)
    np.testing.assert_array_equal(a.u[::10], b.u)


def test_divergence_stops_with_time_and_keeps_samples(robot):
    with pytest.raises(SimulationDiverged, match=r"diverged at t = 0\.\d+ s") as exc:
        simulate("ctc", robot=robot, gains={"Kp": 1e5, "Kd": 1e5}, output_rate=10000.0)
    r = exc.value.result
    assert not r.complete and 0 < len(r.t) < 20001
    assert np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.u))


def test_horizon_reuse_matches_simulate(robot, params):
    horizon = Horizon(robot, duration=0.1)
    a = run_horizon(horizon, SMC(), params.scaled(1.3))
    b = simulate("smc", robot=robot, duration=0.1)
    np.testing.assert_array_equal(a.theta, b.theta)


@pytest.mark.parametrize("bad, match", [
    (dict(duration=0.0), "duration"), (dict(duration=-1.0), "duration"), (dict(h=0.0), "h="),
    (dict(duration=float("nan")), "duration"), (dict(mode="fast"), "mode"),
    (dict(gains={"Kp": -1.0}), "Kp"), (dict(mismatch=0.0), "mismatch"), (dict(engine="gpu"), "engine"),
])
def test_invalid_options_raise(robot, bad, match):
    with pytest.raises(ValueError, match=match):
        simulate("ctc", robot=robot, **bad)


def test_unknown_controller(robot):
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        simulate("pid", robot=robot)


def test_trajectory_outside_workspace_is_refused_with_time(robot):
    def jump(t):  # holds a reachable point, then jumps out of reach at t = 0.5 s
        x = np.where((t < 0.5)[:, None], [0.1, 0.0, 0.7], [0.1, 0.0, 1.3])
        return x, np.zeros((len(t), 3)), np.zeros((len(t), 3))

    with pytest.raises(ValueError, match=r"leaves the workspace at t = 0\.5000 s"):
        simulate("ctc", robot=robot, duration=2.0, trajectory=jump)


def test_trajectory_through_a_singularity_is_refused_with_time(robot):
    def down(t):  # straight down the axis to the fully stretched (serial-singular) pose
        z = 0.7 + 0.19 * t
        x = np.column_stack([0 * t, 0 * t, z])
        return x, np.column_stack([0 * t, 0 * t, 0.19 + 0 * t]), np.zeros((len(t), 3))

    with pytest.raises(ValueError, match=r"within 0.05 of a singularity at t = 1\.98\d\d s"):
        simulate("ctc", robot=robot, duration=2.0, trajectory=down)
