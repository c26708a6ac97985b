"""Saturation, encoder quantisation, noise, velocity filter and delay: each reconstructed from the outputs.

Each test rebuilds what the loop must have done from the documented formulas
(``deltactl.control.sensing``) and the run's own outputs, so it fails if any effect were not
applied (or applied differently).
"""

import dataclasses
import math

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.cli import main
from deltactl.control.sensing import Sensing


def _clip(u, lim):
    return np.clip(u, -lim, lim)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_torque_limit_saturates_what_the_plant_applies(robot, mode):
    params = dataclasses.replace(robot.params, torque_limit=12.0)
    r = simulate("smc", params=params, mode=mode, duration=0.5)
    assert np.max(np.abs(r.u)) <= 12.0
    assert np.max(np.abs(r.u_cmd)) > 20.0  # the law asked for more
    np.testing.assert_array_equal(r.u, _clip(r.u_cmd, 12.0))
    sat = np.mean(np.any(np.abs(r.u_cmd) > 12.0, axis=1))
    assert r.metrics["saturated_fraction"] == pytest.approx(sat) and sat > 0.5
    free = simulate("smc", robot=robot, mode=mode, duration=0.5)
    assert not np.allclose(free.theta, r.theta)  # saturation changed the motion


def test_saturated_torques_replayed_open_loop_reproduce_the_motion(robot):
    """Sampled mode: the applied (clipped) torque held over each period is what moved the plant."""
    params = dataclasses.replace(robot.params, torque_limit=12.0)
    r = simulate("smc", params=params, mode="sampled", duration=0.2, disturbance=False)
    plant, p = robot.library["plant_step"], robot.params.as_vector()
    x = np.concatenate([r.theta[0], r.dtheta[0]])
    for k in range(len(r.t) - 1):  # 1 kHz output = the control rate: sample k starts period k
        for _ in range(10):
            x = np.asarray(plant(x, r.u[k], np.zeros((3, 3)), p, 1e-4, np.inf)).ravel()
        np.testing.assert_allclose(x[:3], r.theta[k + 1], rtol=0, atol=1e-13)


def _law_inputs(r, robot, sensing, resolution):
    """The measured state the law saw at each period, rebuilt from the true angles and the noise."""
    T = 1e-3
    noise = sensing.noise_for(0, len(r.t) - 1).T if sensing.noise else np.zeros((len(r.t) - 1, 3))
    a = math.exp(-2 * math.pi * sensing.velocity_cutoff * T)

    def q(v):
        return np.floor(v / resolution + 0.5) * resolution if resolution else v

    prev, v = q(r.theta[0]) - T * r.dtheta[0], r.dtheta[0]
    seen = []
    for k in range(len(r.t) - 1):
        th_m = q(r.theta[k] + noise[k])
        v = a * v + (1 - a) * (th_m - prev) / T
        prev = th_m
        seen.append(np.concatenate([th_m, v]))
    return np.array(seen)


@pytest.mark.parametrize("sensing", [
    Sensing(encoder_counts=512, velocity_cutoff=80.0),
    Sensing(noise=2e-3, velocity_cutoff=150.0, seed=4),
    Sensing(encoder_counts=2048, noise=5e-4, velocity_cutoff=100.0, delay=2, seed=1),
], ids=["quantised", "noisy", "quantised-noisy-delayed"])
def test_the_law_sees_the_documented_measurement_and_acts_after_the_delay(robot, sensing):
    r = simulate("ctc", robot=robot, mode="sampled", duration=0.3, sensing=sensing)
    _check_the_law_saw(r, robot, sensing, sensing.resolution(robot.params))


def test_a_geared_encoder_counts_motor_turns(robot):
    """The encoder sits on the motor: its joint resolution is 2 pi / (counts N), by hand here."""
    geared = Delta(dataclasses.replace(robot.params, gear_ratio=8.0))
    sensing = Sensing(encoder_counts=64, velocity_cutoff=80.0)
    res = 2 * math.pi / (64 * 8.0)  # 0.0123 rad at the joint; 0.098 rad at the motor
    assert sensing.resolution(geared.params) == pytest.approx(res, rel=1e-15)
    r = simulate("ctc", robot=geared, mode="sampled", duration=0.1, sensing=sensing)
    _check_the_law_saw(r, geared, sensing, res)


def _check_the_law_saw(r, robot, sensing, res):
    """The run's commanded torques are the law's on the measurement rebuilt at ``res`` (rad)."""
    seen = _law_inputs(r, robot, sensing, res)
    if sensing.encoder_counts:  # the angles the law saw are whole counts
        counts = seen[:, :3] / res
        assert np.max(np.abs(counts - np.round(counts))) < 1e-6
    ctrl = robot.library["control_ctc"]
    ref = robot.library.mapped("joint_reference", 1)
    p_hat = robot.params.scaled(1.3).as_vector()
    gains = np.array([100.0] * 3 + [50.0] * 3)
    want = []
    for k in range(len(seen)):
        x, dx, ddx = (np.ravel(c) for c in _circle(r.t[k]))
        th_d, dth_d, ddth_d, _ = (np.asarray(o).ravel() for o in ref(x, dx, ddx, robot.params.as_vector()))
        want.append(np.asarray(ctrl(seen[k], np.concatenate([th_d, dth_d, ddth_d]), p_hat, gains)[0]).ravel())
    want = np.array(want)
    d = sensing.delay
    first = np.asarray(ctrl(np.concatenate([r.theta[0], r.dtheta[0]]), _ref0(robot), p_hat, gains)[0]).ravel()
    expected = np.vstack([np.tile(first, (d, 1)), want[:len(want) - d]]) if d else want
    np.testing.assert_allclose(r.u_cmd[:-1], expected, rtol=1e-12, atol=1e-11)


def _circle(t):
    from deltactl.contract import paper_circle

    return [np.array(c, float) for c in paper_circle(np.atleast_1d(t))]


def _ref0(robot):
    x, dx, ddx = (np.ravel(c) for c in _circle(0.0))
    out = robot.library.mapped("joint_reference", 1)(x, dx, ddx, robot.params.as_vector())
    return np.concatenate([np.asarray(o).ravel() for o in out[:3]])


def test_noise_is_seeded_and_independent_of_chunking():
    s = Sensing(noise=1e-3, seed=9)
    whole = s.noise_for(0, 10_000)
    parts = np.hstack([s.noise_for(0, 3000), s.noise_for(3000, 5001), s.noise_for(8001, 1999)])
    np.testing.assert_array_equal(whole, parts)
    assert not np.array_equal(whole, Sensing(noise=1e-3, seed=10).noise_for(0, 10_000))
    assert abs(np.std(whole) - 1e-3) < 5e-5


def test_ideal_sensing_is_the_paper_sampled_loop(robot):
    a = simulate("nnsmc", robot=robot, mode="sampled", duration=0.2)
    b = simulate("nnsmc", robot=robot, mode="sampled", duration=0.2, sensing=Sensing())
    np.testing.assert_array_equal(a.theta, b.theta)


def test_quantisation_and_delay_cost_accuracy(robot):
    base = simulate("ctc", robot=robot, mode="sampled", duration=0.5).metrics["rms_joint_error_rad"]
    coarse = simulate("ctc", robot=robot, mode="sampled", duration=0.5,
                      sensing=Sensing(encoder_counts=256, delay=3)).metrics["rms_joint_error_rad"]
    assert coarse > 1.1 * base


@pytest.mark.parametrize("args, words", [
    (["--robot-param", "gear_ratio=-1"], "gear_ratio=-1.0 must be positive"),
    (["--mode", "sampled", "--encoder-counts", "0"], "encoder_counts=0 must be >= 1"),
    (["--mode", "sampled", "--noise", "nan"], "noise=nan is not finite"),
    (["--mode", "sampled", "--delay", "200"], "longer than the run"),
    (["--encoder-counts", "1024"], "applies to the sampled mode"),
    (["--robot-param", "torque_limit=0"], "torque_limit=0.0 must be positive"),
    (["--robot", "factory"], "neither a preset"),
])
def test_bad_real_robot_values_get_one_line(tmp_path, capsys, args, words):
    code = main(["simulate", "--controller", "ctc", "--duration", "0.1", "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "o").exists()


def test_industrial_preset_runs_its_task_under_its_conditions(tmp_path, capsys):
    assert main(["simulate", "--controller", "ctc", "--robot", "industrial", "--duration", "0.2",
                 "--out", str(tmp_path / "o")]) == 0
    import json

    rec = json.loads((tmp_path / "o" / "metrics.json").read_text())
    opts = rec["options"]
    assert opts["mode"] == "sampled" and opts["control_rate"] == 2000.0
    assert opts["sensing"]["encoder_counts"] == 2 ** 20 and opts["sensing"]["delay"] == 1
    assert opts["params"]["gear_ratio"] == 55.0 and opts["params"]["torque_limit"] == 400.0
    assert opts["model_params"]["coulomb_friction"] == 0.0  # the controllers do not know the friction
    assert rec["max_abs_torque_Nm"] <= 400.0
    header = (tmp_path / "o" / "trajectory.csv").read_text().splitlines()[0]
    assert header.endswith("u1,u2,u3,u_cmd1,u_cmd2,u_cmd3")
    from deltactl.simulation.presets import preset

    assert Params.industrial() == preset("industrial").params


def test_industrial_gains_are_the_papers_with_the_torque_gains_scaled():
    """docs/real-robot.md: rate gains kept, torque gains x INDUSTRIAL_GAIN_SCALE, for every controller."""
    import numpy as np

    from deltactl.control.controllers import CONTROLLERS
    from deltactl.simulation.presets import INDUSTRIAL_GAIN_SCALE, preset

    torque_gains = {"ctc": (), "smc": ("Kpd", "Ks"), "nnsmc": ("Kpd", "gamma"), "pd": ("Kp", "Kd"), "actc": ("KD",)}
    assert set(torque_gains) == set(CONTROLLERS)
    gains = preset("industrial").gains
    for name, scaled in torque_gains.items():
        given = gains.get(name, {})
        assert set(given) - {"arctan_c"} == set(scaled), name
        paper = CONTROLLERS[name]()
        for g in scaled:
            np.testing.assert_array_equal(CONTROLLERS[name](**given).__dict__[g],
                                          INDUSTRIAL_GAIN_SCALE * np.asarray(paper.__dict__[g]), err_msg=f"{name}.{g}")
