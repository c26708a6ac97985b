"""``--model FILE``: the controllers' model from a robot file in simulate, compare and plan; the robot unchanged."""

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
    assert _setup(args, ["ctc"])[2] != model and args.mismatch == 1.3  # without it: the robot x 1.3


def test_simulate_records_the_model_it_ran(model_file, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--controller", "ctc", "--robot", "industrial", "--model", str(model_file),
                 "--duration", "0.02", "--out", str(out)]) == 0, capsys.readouterr().err
    opts = json.loads((out / "metrics.json").read_text())["options"]
    assert opts["model_params"]["mP"] == 3.5 and opts["params"]["mP"] == Params.industrial().mP
    assert opts["mismatch"] is None and opts["model"] == str(model_file)


def test_model_and_mismatch_together_are_refused(model_file, tmp_path, capsys):
    rc = main(["simulate", "--controller", "ctc", "--model", str(model_file), "--mismatch", "1.1",
               "--out", str(tmp_path / "o")])
    assert_one_line_error(rc, capsys.readouterr().err, "--model", "--mismatch")
    assert not (tmp_path / "o").exists()


def test_plan_plans_on_the_model(model_file):
    args = _parser().parse_args(["plan", "--robot", "industrial", "--model", str(model_file), "--out", "p"])
    task = make_task(_planned_robot(args))
    assert task.params == dataclasses.replace(Params.industrial(), mP=3.5, coulomb_friction=5.0)
    assert task.pick[2] == 1.1 and task.robot_file == str(model_file)
