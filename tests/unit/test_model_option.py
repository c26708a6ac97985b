"""``--model FILE``: the controllers' model from a robot file in simulate, compare, plan and
sweep; the robot unchanged."""

import dataclasses
import json

import pytest

from deltactl import Params
from deltactl.cli import _parser, main
from deltactl.cli.plan import _planned_robot
from deltactl.cli.run import _setup
from deltactl.planning import make_task
from tests.unit.test_cli import assert_one_line_error


@pytest.fixture
def model_file(tmp_path):
    path = tmp_path / "model.toml"
    path.write_text('preset = "industrial"\nmP = 3.5\ncoulomb_friction = 5.0\n')
    return path


@pytest.mark.parametrize("command", [["simulate", "--controller", "ctc"], ["compare"]])
def test_model_is_the_controllers_and_not_the_robot(command, model_file):
    args = _parser().parse_args(command + ["--robot", "industrial", "--model", str(model_file)])
    horizon, _, model, _, _ = _setup(args, ["ctc"])
    assert model == dataclasses.replace(Params.industrial(), mP=3.5, coulomb_friction=5.0)
    assert horizon.robot.params == Params.industrial()
    assert args.mismatch is None
    args = _parser().parse_args(command + ["--robot", "industrial"])
    assert (
        _setup(args, ["ctc"])[2] != model and args.mismatch == 1.3
    )  # without it: the robot x 1.3


def test_simulate_records_the_model_it_ran(model_file, tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(
            [
                "simulate",
                "--controller",
                "ctc",
                "--robot",
                "industrial",
                "--model",
                str(model_file),
                "--duration",
                "0.02",
                "--out",
                str(out),
            ]
        )
        == 0
    ), capsys.readouterr().err
    opts = json.loads((out / "metrics.json").read_text())["options"]
    assert opts["model_params"]["mP"] == 3.5 and opts["params"]["mP"] == Params.industrial().mP
    assert opts["mismatch"] is None and opts["model"] == str(model_file)


def test_model_and_mismatch_together_are_refused(model_file, tmp_path, capsys):
    rc = main(
        [
            "simulate",
            "--controller",
            "ctc",
            "--model",
            str(model_file),
            "--mismatch",
            "1.1",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert_one_line_error(rc, capsys.readouterr().err, "--model", "--mismatch")
    assert not (tmp_path / "o").exists()


def test_plan_plans_on_the_model(model_file):
    args = _parser().parse_args(
        ["plan", "--robot", "industrial", "--model", str(model_file), "--out", "p"]
    )
    task = make_task(_planned_robot(args))
    assert task.params == dataclasses.replace(Params.industrial(), mP=3.5, coulomb_friction=5.0)
    assert task.pick[2] == 1.1 and task.robot_file == str(model_file)


def test_sweep_with_a_model_keeps_it_and_varies_the_robot(model_file, tmp_path, capsys):
    """--model in sweep: every run's model is the file's; the factors draw the robot."""
    from deltactl import sweep
    from deltactl.control.controllers import make_controller
    from deltactl.simulation.runner import run_horizon
    from deltactl.sweep import draws

    model_file.write_text(
        "mP = 0.35\ncoulomb_friction = 0.1\n"
    )  # the paper's robot, as the sweep's
    model = Params.from_toml(model_file)
    config = dict(
        controllers=["ctc"],
        mass_mismatch=[0.7, 1.3],
        disturbance_scale=[0.0, 2.0],
        payload=[0.0, 0.5],
        seed=5,
        duration=0.05,
        h=1e-4,
        model={k: (None if v == float("inf") else v) for k, v in model.as_dict().items()},
    )
    (row,) = sweep.run_batch(config, [3])
    d = sweep.draw_sample(5, 3, (0.7, 1.3), (0.0, 2.0), (0.0, 0.5))
    robot, horizon = draws.horizon_for(0.05, 1e-4)
    got_model, plant = draws.sample_params(robot.params, d, model)
    assert (
        got_model == model
        and plant.m1 == robot.params.m1 * d["factor_m1"]
        and plant.payload == d["payload_kg"]
    )
    res = run_horizon(
        horizon, make_controller("ctc"), model, disturbance=d["disturbance_scale"], params=plant
    )
    got = dict(zip(sweep.CSV_COLUMNS, row))
    # the sweep runs CTC in lockstep (vector math): equal to the scalar run to 1e-12
    assert got["rms_joint_error_rad"] == pytest.approx(res.metrics["rms_joint_error_rad"], rel=1e-12)
    (plain,) = sweep.run_batch({k: v for k, v in config.items() if k != "model"}, [3])
    assert dict(zip(sweep.CSV_COLUMNS, plain))["rms_joint_error_rad"] != got["rms_joint_error_rad"]
    out = tmp_path / "sw"
    assert (
        main(
            [
                "sweep",
                "--samples",
                "2",
                "--controllers",
                "ctc",
                "--duration",
                "0.02",
                "--scheduler",
                "serial",
                "--model",
                str(model_file),
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads((out / "sweep.json").read_text())["model"]["mP"] == 0.35
    model_file.write_text('preset = "industrial"\n')
    rc = main(
        [
            "sweep",
            "--samples",
            "2",
            "--scheduler",
            "serial",
            "--model",
            str(model_file),
            "--out",
            str(tmp_path / "sw2"),
        ]
    )
    assert rc == 2 and "geometry" in capsys.readouterr().err
