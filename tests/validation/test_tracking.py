"""The sampled loop's tracking options (``deltactl.control.tracking``): each part checked by what
it must buy, on runs short enough for a loaded machine (no timing assertions).

- prediction over the delay, with the exact model and the true state, recovers the loop
  without delay (the same torques on the same state, to rounding);
- the feed-forward alone (feedback gains ~0, exact model) tracks far better than the law's
  torque at the period's start;
- the observer's rates are closer to the true rates than the filtered difference, on the
  same encoder data;
- the compiled engine equals the Python engine with every option on.
"""

import dataclasses

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.cli import main
from deltactl.control.sensing import Sensing
from deltactl.control.tracking import Tracking, observer_gain
from deltactl.errors import InvalidInput
from deltactl.simulation import sampled
from deltactl.simulation.presets import preset

EXACT = dict(duration=0.3, mode="sampled", mismatch=1.0, disturbance=False)


@pytest.fixture(scope="module")
def industrial():
    return Delta(Params.industrial())


def _real(delay=1):
    count = 2 * np.pi / (2**20 * 55.0)
    return Sensing(encoder_counts=2**20, noise=count, velocity_cutoff=200.0, delay=delay)


def _industrial_kw(robot):
    pre = preset("industrial")
    return dict(robot=robot, trajectory=pre.trajectory, control_rate=2000.0, **EXACT)


@pytest.mark.parametrize("controller", ["ctc", "actc"])
def test_prediction_over_the_delay_recovers_the_loop_without_delay(robot, controller, measured):
    free = simulate(controller, robot=robot, **EXACT)
    late = simulate(controller, robot=robot, sensing=Sensing(delay=1), **EXACT)
    kept = simulate(
        controller,
        robot=robot,
        sensing=Sensing(delay=1),
        tracking=Tracking(prediction="model"),
        **EXACT,
    )
    err = np.max(np.abs(kept.theta - free.theta))
    measured(
        f"prediction over one period of delay vs no delay, exact model, {controller}", err, "rad"
    )
    assert err < 1e-12  # measured 2.2e-16
    assert (
        np.max(np.abs(late.theta - free.theta)) > 1e-6
    )  # the delay alone costs (measured 2.9e-4 rad)
    both = simulate(
        controller,
        robot=robot,
        sensing=Sensing(delay=1),
        tracking=Tracking(feedforward="model", prediction="model"),
        **EXACT,
    )
    ff = simulate(controller, robot=robot, tracking=Tracking(feedforward="model"), **EXACT)
    assert np.max(np.abs(both.theta - ff.theta)) < 1e-12  # the feed-forward's period moves too


def test_the_feedforward_alone_tracks_on_the_exact_model(robot, measured):
    ctc = {"Kp": 1e-9, "Kd": 1e-9}  # no feedback to speak of
    kw = dict(robot=robot, gains=ctc, **EXACT)
    held = simulate("ctc", **kw).metrics["rms_platform_error_m"]
    fed = simulate("ctc", tracking=Tracking(feedforward="model"), **kw).metrics[
        "rms_platform_error_m"
    ]
    measured("feed-forward alone (gains ~0, exact model), rms platform error", fed, "m")
    assert fed < held / 50  # measured 5.9e-7 m against 4.7e-4 m


def _estimates(robot, tracking, monkeypatch):
    """The (true, estimated) rates at each period of a run of the Python engine."""
    seen = []
    original = sampled.SampledPython._measure

    def spy(self, S, noise_j, inputs):
        est, extra = original(self, S, noise_j, inputs)
        seen.append((S[3:6].copy(), est[3:6].copy()))
        return est, extra

    monkeypatch.setattr(sampled.SampledPython, "_measure", spy)
    simulate(
        "ctc",
        sensing=_real(),
        tracking=tracking,
        engine="python",
        **dict(_industrial_kw(robot), duration=0.1),
    )
    true, est = (np.array(a) for a in zip(*seen))
    return float(np.sqrt(np.mean((est - true)[20:] ** 2)))


def test_the_observer_estimates_the_rates_better_than_the_filter(industrial, monkeypatch, measured):
    filt = _estimates(industrial, Tracking(), monkeypatch)
    obs = _estimates(industrial, Tracking(velocity="observer"), monkeypatch)
    measured("observer vs filtered difference, rms rate error (rad/s)", obs / filt)
    assert obs < filt / 4  # measured 1.0e-3 against 6.3e-3 rad/s


@pytest.mark.parametrize("controller", ["ctc", "actc"])
def test_compiled_equals_python_with_every_option_on(industrial, controller, measured):
    kw = dict(
        _industrial_kw(industrial),
        duration=0.05,
        sensing=_real(delay=2),
        tracking=Tracking.all(),
        output_rate=10000.0,
    )
    a = simulate(controller, **kw)
    b = simulate(controller, engine="python", **kw)
    err = max(np.max(np.abs(a.theta - b.theta)), np.max(np.abs(a.u - b.u)) / np.max(np.abs(b.u)))
    measured("compiled vs python engine, every tracking option on", err)
    assert err <= 1e-12  # measured 0


def test_all_options_reach_the_sensors_precision_on_the_exact_model(industrial, measured):
    kw = dict(_industrial_kw(industrial), duration=0.2, sensing=_real())
    none = simulate("ctc", **kw).metrics["rms_platform_error_m"]
    every = simulate("ctc", tracking=Tracking.all(), **kw).metrics["rms_platform_error_m"]
    measured("every tracking option, exact model, real sensing, rms platform error", every, "m")
    assert every < none / 100  # measured 2.3e-7 m against 5.0e-4 m


def test_the_defaults_are_the_loop_of_the_sensing_alone(robot):
    a = simulate("ctc", robot=robot, sensing=Sensing(delay=1), **EXACT)
    b = simulate("ctc", robot=robot, sensing=Sensing(delay=1), tracking=Tracking(), **EXACT)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert "tracking" not in b.options
    assert Tracking().default and not Tracking.all().default


def test_bad_options_are_refused(robot):
    with pytest.raises(InvalidInput, match="sampled mode"):
        simulate("ctc", robot=robot, duration=0.1, tracking=Tracking(feedforward="model"))
    with pytest.raises(InvalidInput, match="measured angles"):
        simulate(
            "ctc", robot=robot, duration=0.1, mode="sampled", tracking=Tracking(velocity="observer")
        )
    with pytest.raises(InvalidInput, match="feedforward"):
        Tracking(feedforward="plan")
    with pytest.raises(InvalidInput, match="observer_accel"):
        Tracking(observer_accel=0.0)
    k = observer_gain(5e-4, 1e-7, 1e-7, 10.0)
    assert 0 < k[0] <= 1 and k[1] > 0


@pytest.mark.parametrize(
    "args, word",
    [
        (["--feedforward", "plan"], "--feedforward"),
        (["--prediction", "yes"], "--prediction"),
        (["--velocity-estimate", "kalman"], "--velocity-estimate"),
        (["--observer-accel", "-1", "--velocity-estimate", "observer"], "observer_accel"),
        (["--robot", "paper", "--feedforward", "model"], "sampled mode"),
        (["--observer-accel", "5"], "--velocity-estimate observer"),
    ],
)
def test_the_command_line_refuses_in_one_line(args, word, tmp_path, capsys):
    base = ["simulate", "--controller", "ctc", "--robot", "industrial", "--duration", "0.01"]
    assert main(base + args + ["--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0], err
    assert not (tmp_path / "r").exists()


def test_a_robot_file_does_not_take_the_options(tmp_path, capsys):
    path = tmp_path / "r.toml"
    path.write_text('preset = "industrial"\n[sensing]\nfeedforward = "model"\n')
    assert main(["robot", "show", "--robot", str(path)]) == 2
    assert "unknown key 'feedforward'" in capsys.readouterr().err


def test_the_options_are_recorded(industrial):
    r = simulate(
        "ctc",
        sensing=_real(),
        tracking=Tracking.all(),
        **dict(_industrial_kw(industrial), duration=0.01),
    )
    assert r.options["tracking"] == dataclasses.asdict(Tracking.all())


def test_simulate_many_takes_the_options(industrial):
    from deltactl import simulate_many

    kw = dict(_industrial_kw(industrial), duration=0.02, sensing=_real(), tracking=Tracking.all())
    one = simulate("ctc", **kw)
    kw.pop("robot")
    many = simulate_many(
        "ctc", params=[industrial.params] * 2, robot=industrial, engine="compiled", **kw
    )
    assert [r.metrics["rms_platform_error_m"] for r in many] == [
        one.metrics["rms_platform_error_m"]
    ] * 2
    # the lockstep loop has no tracking options: such runs go to the scalar engine, unchanged
    routed = simulate_many("ctc", params=[industrial.params], robot=industrial, **kw)
    assert routed[0].options["engine"] == "compiled"
    assert routed[0].metrics["rms_platform_error_m"] == one.metrics["rms_platform_error_m"]
