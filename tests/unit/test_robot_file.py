"""Robot files: ``robot show`` reads back exactly, every bad key is refused in one line, and
every command that takes a robot takes a file."""

import dataclasses
import math

import pytest

from deltactl import Params
from deltactl.cli import main
from deltactl.control.sensing import Sensing
from deltactl.errors import InvalidInput
from deltactl.simulation.presets import PRESETS
from deltactl.simulation.robot_spec import robot_preset
from tests.unit.test_cli import assert_one_line_error


def show(capsys, *args):
    assert main(["robot", "show", *map(str, args)]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", tuple(PRESETS))
def test_robot_show_reads_back_exactly(name, tmp_path, capsys):
    text = show(capsys, "--robot", name)
    path = tmp_path / "mine.toml"
    path.write_text(text)
    pre, back = PRESETS[name], robot_preset(str(path))
    assert back.params == pre.params and back.sensing == pre.sensing
    assert (back.mode, back.control_rate, back.name) == (pre.mode, pre.control_rate, pre.name)
    assert show(capsys, "--robot", path) == text  # the file of a file is the same file
    assert Params.from_toml(path) == pre.params


def test_params_to_toml_keeps_every_bit(tmp_path):
    p = dataclasses.replace(
        Params.industrial(), m1=0.1 + 0.2, I2=1e-300 * 3, payload=1 / 3, torque_limit=math.inf
    )
    path = tmp_path / "p.toml"
    path.write_text(p.to_toml())
    assert Params.from_toml(path) == p


def test_a_file_starts_from_its_preset_and_changes_what_it_names(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text(
        'preset = "industrial"\nmP = 3.5\ngear_ratio = 50\n'
        "[sensing]\ndelay = 2\nencoder_counts = 0\n"
    )
    pre = robot_preset(str(path))
    ind = PRESETS["industrial"]
    assert pre.params == dataclasses.replace(ind.params, mP=3.5, gear_ratio=50.0)
    assert pre.sensing == dataclasses.replace(ind.sensing, delay=2, encoder_counts=None)
    assert pre.mode == "sampled" and pre.control_rate == 2000.0 and pre.gains == ind.gains
    path.write_text("L1 = 0.31\n")  # no preset: the paper's values
    assert robot_preset(str(path)).params == dataclasses.replace(Params.paper(), L1=0.31)
    assert robot_preset(str(path)).sensing == Sensing()


REFUSED = [
    ("mass = 4", "'mass'"),
    ("preset = 'robot'", "preset"),
    ("preset = 3", "preset"),
    ("m1 = '4 kg'", "m1"),
    ("L1 = '420 mm'", "L1"),
    ("L1 = 'long'", "L1"),
    ("m1 = true", "m1"),
    ("m1 = nan", "m1"),
    ("m1 = inf", "m1"),
    ("torque_limit = -inf", "torque_limit"),
    ("m1 = 0", "m1"),
    ("damping = -1", "damping"),
    ("torque_limit = 0", "torque_limit"),
    ("m1 = [1, 2]", "m1"),
    ("L2 = 0.1\nL1 = 0.05", "L2"),
    ("sensing = 3", "sensing"),
    ("[sensing]\nlag = 1", "'lag'"),
    ("[sensing]\ndelay = 1.5", "delay"),
    ("[sensing]\ndelay = 1001", "delay"),
    ("[sensing]\ndelay = -1", "delay"),
    ("[sensing]\nencoder_counts = 2.5", "encoder_counts"),
    ("[sensing]\nnoise = -1e-7", "noise"),
    ("[sensing]\nnoise = '1 count'", "noise"),
    ("[sensing]\nvelocity_cutoff = -5", "velocity_cutoff"),
    ("[sensing]\nseed = -1", "seed"),
    ("[sensing]\nmode = 'fast'", "mode"),
    ("[sensing]\ncontrol_rate = 0", "control_rate"),
    ("[sensing]\ncontrol_rate = true", "control_rate"),
    ("m1 = = 3", "not valid TOML"),
]


@pytest.mark.parametrize("text, key", REFUSED)
def test_every_bad_key_is_refused_in_one_line_naming_it_and_the_file(text, key, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    rc = main(["robot", "show", "--robot", str(path)])
    out = capsys.readouterr()
    assert_one_line_error(rc, out.err, key, str(path))
    assert out.out == ""


def test_a_missing_robot_is_neither_a_preset_nor_a_file(tmp_path, capsys):
    rc = main(["robot", "show", "--robot", str(tmp_path / "none.toml")])
    assert_one_line_error(rc, capsys.readouterr().err, "none.toml", "paper, industrial")
    with pytest.raises(InvalidInput, match="does not exist"):
        Params.from_toml(tmp_path / "none.toml")


def test_every_command_that_takes_a_robot_takes_a_file(tmp_path):
    """simulate, compare, plan, excite, identify and export-mjcf build the file's robot."""
    from deltactl.cli import _parser
    from deltactl.cli.identify import _robot
    from deltactl.cli.run import _setup
    from deltactl.planning import make_task

    path = tmp_path / "r.toml"
    path.write_text('preset = "industrial"\nmP = 3.25\n[sensing]\ndelay = 2\n')
    for command in (["simulate", "--controller", "ctc"], ["compare"]):
        args = _parser().parse_args(command + ["--robot", str(path), "--duration", "0.01"])
        horizon, _, model, _, sensing = _setup(args, ["ctc"])
        assert horizon.robot.params.mP == 3.25 and sensing.delay == 2 and horizon.mode == "sampled"
        assert model.mP == pytest.approx(3.25 * args.mismatch)
    task = make_task(robot_preset(str(path)))
    assert task.params.mP == 3.25 and task.robot == "industrial" and task.pick[2] == 1.1
    for command in (["excite", "--out", "x.csv"], ["identify", "log.csv"]):
        assert _robot(_parser().parse_args(command + ["--robot", str(path)])).params.mP == 3.25
    path.write_text("L1 = 0.31\n")
    assert main(["export-mjcf", "--robot", str(path), "--out", str(tmp_path / "r.xml")]) == 0
    assert (
        'fromto="0 0 0 0.31 0.0 0.0"' in (tmp_path / "r.xml").read_text()
    )  # the file's upper arm
