"""``deltactl identify`` and ``deltactl excite`` refuse, in one line and before any work, what
cannot be identified or designed: logs the model cannot explain, a cut-off that is not a
frequency, an excitation period too short to excite the parameters or too long to hold."""

import os

import numpy as np
import pytest

from deltactl.cli import main
from tests.unit import test_identification_cli as idcli
from tests.unit.test_identification_cli import cli, one_line_error, synthetic, write_log

trajectory = idcli.trajectory  # the fixture: a designed excitation of the paper's robot


def _logs(tmp_path, traj):
    t, th, u = synthetic(traj)
    outside = th.copy()
    outside[100:] = (
        -1.966,
        2.871,
        1.866,
    )  # rad: the rods cannot reach one platform, the loops open
    return {
        "degrees": (write_log(tmp_path / "deg.csv", t, np.degrees(th), u), ["radians", "degrees"]),
        "outside the workspace": (write_log(tmp_path / "out.csv", t, outside, u), ["workspace"]),
        "zero torques": (write_log(tmp_path / "zero.csv", t, th, 0 * u), ["torques are all zero"]),
    }


@pytest.mark.parametrize("case", ["degrees", "outside the workspace", "zero torques"])
def test_an_unexplainable_log_is_refused(case, tmp_path, capsys, trajectory):  # noqa: F811
    log, words = _logs(tmp_path, trajectory)[case]
    code, _, err = cli(capsys, log, "--out", tmp_path / "id")
    one_line_error(code, err, *words)
    assert "LinAlgError" not in "".join(err) and not (tmp_path / "id").exists()


def test_a_validation_log_in_degrees_is_refused(tmp_path, capsys, trajectory):  # noqa: F811
    good = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    bad, words = _logs(tmp_path, trajectory)["degrees"]
    code, _, err = cli(capsys, good, "--validate", bad, "--out", tmp_path / "id")
    one_line_error(code, err, *words, "deg.csv")
    assert not (tmp_path / "id").exists()


@pytest.mark.parametrize("cutoff", ["0", "nan", "-5", "inf", "1e300"])
def test_a_cutoff_that_is_not_a_frequency_below_nyquist_is_refused(
    cutoff, tmp_path, capsys, trajectory
):  # noqa: F811
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory, duration=2.0))
    code, _, err = cli(capsys, log, "--cutoff", cutoff, "--out", tmp_path / "id")
    one_line_error(code, err, "cut-off")
    assert not (tmp_path / "id").exists()


def excite(capsys, *args):
    code = main(["excite", *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.err.strip().splitlines()


@pytest.mark.parametrize(
    "args, words",
    [
        (("--seed", "-1"), ["seed", ">= 0"]),
        (("--period", "1e9"), ["period", "longer than"]),
        (("--period", "2000", "--max-iter", "3"), ["period", "longer than"]),
        (("--period", "1e-6"), ["period", "Hz"]),
        (("--max-iter", "1e9"), ["max-iter", "<="]),
    ],
    ids=["negative seed", "period 1e9", "period 2000", "period 1e-6", "max-iter 1e9"],
)
def test_excite_refuses_up_front(args, words, tmp_path, capsys, monkeypatch):
    from deltactl.identification import excitation

    def no_work(*a, **k):
        raise AssertionError("the design started")

    monkeypatch.setattr(excitation, "_optimise", no_work)
    monkeypatch.setattr(excitation._Problem, "random_feasible", no_work)
    code, err = excite(capsys, "--out", tmp_path / "e.csv", *args)
    one_line_error(code, err, *words)
    assert not (tmp_path / "e.csv").exists()


def test_excite_refuses_an_unwritable_folder_before_the_optimisation(
    tmp_path, capsys, monkeypatch
):
    from deltactl.cli import identify
    from deltactl.identification import excitation

    monkeypatch.setattr(
        excitation, "design_excitation", lambda *a, **k: pytest.fail("the design started")
    )
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    real = os.access  # root may write anywhere: the folder is then read-only by os.access alone
    monkeypatch.setattr(
        identify.os, "access", lambda p, m: False if str(p) == str(folder) else real(p, m)
    )
    try:
        code, err = excite(capsys, "--out", folder / "e.csv")
    finally:
        folder.chmod(0o700)
    one_line_error(code, err, "not writable")
    assert not (folder / "e.csv").exists()


def test_a_period_that_cannot_excite_the_parameters_is_refused(tmp_path, capsys):
    # 0.1 s passes the harmonic check (20 Hz at most); the speed limit keeps it too small to excite
    args = ("--period", "0.1", "--harmonics", "2", "--max-iter", "3")
    code, err = excite(capsys, "--out", tmp_path / "e.csv", *args)
    one_line_error(code, err, "does not excite", "condition number", "nearer the default 5 s")
    assert not (tmp_path / "e.csv").exists()


def test_one_harmonic_is_refused_it_cannot_move_and_rest(tmp_path, capsys):
    code, err = excite(capsys, "--out", tmp_path / "e.csv", "--harmonics", "1")
    one_line_error(code, err, "harmonics", ">= 2")
