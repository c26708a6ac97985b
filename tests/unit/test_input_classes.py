"""Classes of bad input, each refused in one line (exit code 2 from the command line, nothing
written): options read by prefix or as options when they start with a minus sign, sampled-mode
options outside the sampled mode, records read back from a results folder, exports MuJoCo would
refuse, torque limits no motor reaches, and the API's arguments."""

import json
import shutil

import numpy as np
import pytest

from deltactl.cli import main
from deltactl.errors import InvalidInput
from tests.unit.test_cli import assert_one_line_error, cli, here  # noqa: F401

# -- the command line -----------------------------------------------------------------------------


def test_an_option_is_never_read_by_its_prefix(here, capsys):  # noqa: F811
    rc, err = cli(["export-mjcf", "--robot-par", "m1=2", "--out", "a.xml"], capsys)
    assert_one_line_error(rc, err, "unrecognized arguments: --robot-par")
    assert not (here / "a.xml").exists()
    rc, err = cli(["simulate", "--controller", "ctc", "--dur", "0.1", "--out", "r"], capsys)
    assert_one_line_error(rc, err, "--dur")
    assert not (here / "r").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (
            ["sweep", "--payload", "-1:0", "--samples", "2", "--out", "s"],
            ["--payload -1:0", ">= 0"],
        ),
        (["export-mjcf", "--home", "-0.1,0,nan", "--out", "s"], ["--home", "not finite"]),
        (["export-mjcf", "--home", "nan,0,0.7", "--out", "s"], ["--home", "not finite"]),
        (["simulate", "--controller", "ctc", "--h", "-inf", "--out", "s"], ["h=-inf"]),
        (
            ["simulate", "--controller", "ctc", "--disturbance-scale", "-1", "--out", "s"],
            ["disturbance", ">= 0"],
        ),
    ],
    ids=[
        "negative range",
        "negative point",
        "NaN point",
        "-inf",
        "negative disturbance amplitude",
    ],
)
def test_a_value_starting_with_a_minus_sign_is_a_value(here, capsys, args, words):  # noqa: F811
    assert_one_line_error(*cli(args, capsys), *words)
    assert not (here / "s").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--controller", "ctc", "--mode", "sampled", "--control-rate", "0"],
        ["simulate", "--controller", "ctc", "--control-rate", "50"],
        ["compare", "--control-rate", "0"],
        ["sweep", "--control-rate", "50", "--samples", "2"],
    ],
    ids=[
        "zero rate",
        "rate without sampled mode",
        "zero rate, continuous",
        "sweep rate, continuous",
    ],
)
def test_a_control_rate_is_a_value_of_the_sampled_mode(here, capsys, args):  # noqa: F811
    assert_one_line_error(*cli([*args, "--out", "r"], capsys), "control")
    assert not (here / "r").exists()


# -- files read back ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A simulate folder and a compare folder of 0.05 s runs."""
    base = tmp_path_factory.mktemp("runs")
    assert (
        main(["simulate", "--controller", "ctc", "--duration", "0.05", "--out", str(base / "sim")])
        == 0
    )
    assert (
        main(
            [
                "compare",
                "--duration",
                "0.05",
                "--controllers",
                "ctc,pd",
                "--out",
                str(base / "cmp"),
            ]
        )
        == 0
    )
    return base


def _edit_json(path, change):
    rec = json.loads(path.read_text())
    change(rec)
    path.write_text(json.dumps(rec))


BAD_RECORDS = {
    "controller a list": lambda r: r["options"].update(controller=["ctc"]),
    "options text": lambda r: r.update(options="hello"),
    "metric text": lambda r: r.update(rms_joint_error_rad="small"),
    "complete a number": lambda r: r.update(complete=3),
    "duration text": lambda r: r["options"].update(duration="2 s"),
    "record a list": lambda r: r.clear() or None,
}


@pytest.mark.parametrize("case", list(BAD_RECORDS))
@pytest.mark.parametrize("reader", ["animate", "report"])
def test_a_record_with_wrong_types_is_refused_naming_it(runs, tmp_path, case, reader):
    from deltactl.visual.report import write_report
    from deltactl.visual.runs import find_runs

    folder = shutil.copytree(runs / "sim", tmp_path / "sim")
    if case == "record a list":
        (folder / "metrics.json").write_text("[1, 2]")
    else:
        _edit_json(folder / "metrics.json", BAD_RECORDS[case])
    with pytest.raises(InvalidInput, match="metrics.json"):
        find_runs(folder) if reader == "animate" else write_report(folder, animation=False)
    assert not (folder / "report.html").exists()


@pytest.mark.parametrize("name", ["../../x", "..", "/etc", "ctc/../../x", ".hidden"])
def test_a_comparison_never_leads_outside_its_folder(runs, tmp_path, name):
    from deltactl.visual.report import write_report
    from deltactl.visual.runs import find_runs

    folder = shutil.copytree(runs / "cmp", tmp_path / "a" / "b" / "cmp")
    shutil.copytree(runs / "sim", tmp_path / "x")  # a run outside, which must not be read
    _edit_json(folder / "comparison.json", lambda r: r.update({name: r.pop("pd")}))
    for read in (find_runs, lambda f: write_report(f, animation=False)):
        with pytest.raises(InvalidInput, match="not a folder inside"):
            read(folder)


def test_a_trajectory_cut_short_is_refused(runs, tmp_path):
    from deltactl.visual.runs import find_runs, read_run

    folder = shutil.copytree(runs / "sim", tmp_path / "sim")
    assert len(read_run(folder).t) == 51  # 0.05 s at 1 kHz, both ends
    lines = (folder / "trajectory.csv").read_text().splitlines(keepends=True)
    (folder / "trajectory.csv").write_text("".join(lines[:26]))  # cut at a line boundary
    with pytest.raises(InvalidInput, match="25 samples where its record says 51: it is cut short"):
        find_runs(folder)


def test_animate_of_a_cut_trajectory_is_one_line(runs, tmp_path, capsys):
    folder = shutil.copytree(runs / "cmp", tmp_path / "cmp")
    lines = (folder / "pd" / "trajectory.csv").read_text().splitlines(keepends=True)
    (folder / "pd" / "trajectory.csv").write_text("".join(lines[:-3]))
    assert_one_line_error(*cli(["animate", folder], capsys), "cut short")
    assert not (folder / "animation.gif").exists()


@pytest.fixture(scope="module")
def plan_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan") / "p"
    assert main(["plan", "--method", "polynomial", "--out", str(folder)]) == 0
    return folder


@pytest.mark.parametrize("case", ["cut", "method a list", "cycle time text", "params text"])
def test_a_plan_folder_read_back_is_validated(plan_folder, tmp_path, case):
    from deltactl.visual.report import write_report
    from deltactl.visual.runs import find_runs

    folder = shutil.copytree(plan_folder, tmp_path / "p")
    if case == "cut":
        lines = (folder / "trajectory.csv").read_text().splitlines(keepends=True)
        (folder / "trajectory.csv").write_text("".join(lines[: len(lines) // 2]))
    else:
        key, value = {
            "method a list": ("method", ["optimal"]),
            "cycle time text": ("cycle_time_s", "fast"),
            "params text": ("params", "paper"),
        }[case]
        _edit_json(folder / "plan.json", lambda r: r.update({key: value}))
    with pytest.raises(InvalidInput, match="cut short" if case == "cut" else "plan.json"):
        find_runs(folder)
    if case != "cut":
        with pytest.raises(InvalidInput, match="plan.json"):
            write_report(folder, animation=False)


# -- export-mjcf ----------------------------------------------------------------------------------


@pytest.mark.parametrize("param", ["m1=1e-300", "m2=1e-20", "I2=1e-300", "mP=1e-300"])
def test_an_export_mujoco_refuses_is_refused(here, capsys, param):  # noqa: F811
    assert_one_line_error(
        *cli(["export-mjcf", "--robot-param", param, "--out", "a.xml"], capsys), "MuJoCo"
    )
    assert not (here / "a.xml").exists()


def test_the_export_is_loaded_before_it_is_reported(here, monkeypatch):  # noqa: F811
    pytest.importorskip("mujoco")
    import dataclasses

    from deltactl.model import mjcf
    from deltactl.model.params import Params

    monkeypatch.setattr(mjcf, "check_bodies", lambda *a: None)  # only MuJoCo's own load is left
    with pytest.raises(InvalidInput, match="MuJoCo refuses the model"):
        mjcf.export_mjcf(here / "a.xml", dataclasses.replace(Params.paper(), m1=1e-300))
    assert not (here / "a.xml").exists()


def test_without_mujoco_the_masses_are_checked(here, monkeypatch):  # noqa: F811
    import dataclasses
    import sys

    from deltactl.model import mjcf
    from deltactl.model.params import Params

    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with pytest.raises(InvalidInput, match="m2=1e-300 kg is below MuJoCo's smallest mass"):
        mjcf.export_mjcf(here / "a.xml", dataclasses.replace(Params.paper(), m2=1e-300))
    assert not (here / "a.xml").exists()


# -- plan -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("limit", ["1e6", "1e9", "4000"])
@pytest.mark.parametrize("method", ["optimal", "polynomial"])
def test_a_torque_limit_too_high_is_refused(here, capsys, monkeypatch, limit, method):  # noqa
    from deltactl.planning import planner

    monkeypatch.setattr(planner, "optimal_leg", lambda *a, **k: pytest.fail("the plan started"))
    rc, err = cli(["plan", "--method", method, "--torque-limit", limit, "--out", "p"], capsys)
    assert_one_line_error(rc, err, "no motor reaches it", "at most 533.1")
    assert not (here / "p").exists()


# -- the API --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def robot():
    from deltactl.model.delta import Delta

    return Delta()


THETA = np.array([0.3, 0.2, 0.25])


@pytest.mark.parametrize(
    "method, args",
    [
        ("mass_matrix", (THETA,)),
        ("gravity", (THETA,)),
        ("fk", (THETA,)),
        ("jacobian", (THETA,)),
        ("singularity_measures", (THETA,)),
        ("coriolis", (THETA, THETA)),
        ("damping", (THETA, THETA)),
        ("forward_dynamics", (THETA, THETA, THETA)),
        ("inverse_dynamics", (THETA, THETA, THETA)),
        ("energy", (THETA, THETA)),
        ("full_coordinates", (THETA,)),
        ("linearize", (THETA, THETA, THETA)),
        ("ik", (np.array([0.0, 0.0, 0.7]),)),
        ("equilibrium_torque", (np.array([0.0, 0.0, 0.7]),)),
    ],
)
@pytest.mark.parametrize("which", [0, -1])
def test_a_complex_argument_is_refused_naming_it(robot, method, args, which):
    import warnings

    args = list(args)
    args[which] = args[which] + 1e-3j
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning: a refusal
        with pytest.raises(InvalidInput, match="must be real numbers"):
            getattr(robot, method)(*args)


@pytest.mark.parametrize(
    "vector, field",
    [(["a"] * 16, "L1"), ([0.3j] * 16, "L1"), ([*[1.0] * 5, None, *[1.0] * 10], None)],
)
def test_params_from_vector_names_the_field(vector, field):
    from deltactl.contract import PARAM_NAMES
    from deltactl.model.params import Params

    name = field or PARAM_NAMES[5]
    with pytest.raises(InvalidInput, match=f"parameter {name}="):
        Params.from_vector(vector)


@pytest.mark.parametrize(
    "trajectory",
    [
        lambda t: 5,
        lambda t: (1, 2),
        lambda t: "abc",
        lambda t: [np.zeros(3) * 1j] * 3,
        lambda t: None,
    ],
)
def test_a_trajectory_function_returning_nonsense_is_refused(trajectory):
    from deltactl.simulation.runner import simulate

    with pytest.raises(InvalidInput, match="trajectory function must return"):
        simulate("ctc", duration=0.01, trajectory=trajectory)


_WARN_THEN = """
import sys, warnings
from deltactl.model import mjcf
from deltactl.errors import InvalidInput
real = mjcf.export_mjcf
def export(*a, **k):
    warnings.warn("numpy noise", RuntimeWarning)
    if sys.argv[1] == "refuse":
        raise InvalidInput("refused")
    return real(*a, **k)
mjcf.export_mjcf = export
from deltactl.cli import main
sys.exit(main(["export-mjcf", "--out", "a.xml"]))
"""


@pytest.mark.parametrize("outcome", ["refuse", "succeed"])
def test_warnings_are_shown_after_a_success_never_before_a_refusal(here, outcome):  # noqa: F811
    import os
    import subprocess
    import sys

    from tests import ROOT

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run(
        [sys.executable, "-c", _WARN_THEN, outcome],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    if outcome == "refuse":
        assert p.returncode == 2 and p.stderr.strip() == "deltactl: error: refused", p.stderr
    else:
        assert p.returncode == 0 and "numpy noise" in p.stderr, p.stderr


@pytest.mark.parametrize("gains", [5, "Kp", [("Kp", 1)]])
def test_gains_that_are_not_a_mapping_are_refused(gains):
    from deltactl.errors import DeltactlError
    from deltactl.simulation.runner import simulate

    with pytest.raises(DeltactlError, match="gains="):  # InvalidType: a wrong kind of value
        simulate("ctc", duration=0.01, gains=gains)


def test_a_report_of_a_damaged_identified_md_is_one_line(tmp_path):
    from deltactl.identification import output  # noqa: F401 - registers the identification page
    from deltactl.visual.report import write_report

    (tmp_path / "identified.json").write_text("{}")
    (tmp_path / "identified.md").write_bytes(b"\xff\xfe\xfa not text")
    with pytest.raises(InvalidInput, match="identified.md is not UTF-8"):
        write_report(tmp_path, animation=False)
