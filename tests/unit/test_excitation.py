"""Excitation trajectories: limits met at 1 kHz, better conditioned than random ones, at rest at the ends,
deterministic, and a CSV deltactl can run."""

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.cli import main
from deltactl.identification import design_excitation
from deltactl.identification.excitation import CSV_COLUMNS, JOINT_RANGE, write_csv
from deltactl.simulation.joint_reference import SINGULARITY_THRESHOLD
from deltactl.simulation.trajectory_csv import CsvTrajectory


@pytest.fixture(scope="module")
def paper():
    return design_excitation(Delta(Params.paper()), max_iter=20, random_trials=5, seed=3)


def test_limits_hold_at_1_khz_and_it_starts_and_ends_at_rest(paper, measured):
    traj, robot = paper.trajectory, paper.trajectory.robot
    t = np.arange(5001) / 1000.0
    th, dth, ddth = traj.joint(t)
    assert np.max(np.abs(dth)) <= paper.speed_limit
    assert np.max(np.abs(robot.inverse_dynamics(th, dth, ddth))) <= paper.torque_limit
    assert np.min(robot.singularity_measures(th)) >= SINGULARITY_THRESHOLD
    assert JOINT_RANGE[0] <= th.min() and th.max() <= JOINT_RANGE[1]
    for k in (0, -1):  # at rest at t = 0 and after one period
        np.testing.assert_allclose(dth[k], 0, atol=1e-12)
        np.testing.assert_allclose(ddth[k], 0, atol=1e-10)
    np.testing.assert_allclose(th[0], th[-1], atol=1e-12)
    assert np.all(np.abs(np.mean(dth[:-1], axis=0)) < 1e-9)  # zero mean velocity
    measured("excitation (paper, 20 iterations): condition number", paper.condition)
    measured("excitation (paper): median condition number of 5 random feasible", paper.random_median)


def test_better_conditioned_than_random_trajectories_of_its_class(paper):
    assert paper.condition < 0.5 * paper.random_median
    assert paper.condition < paper.random_conditions.min()
    assert paper.iterations <= 20


def test_the_same_seed_gives_the_same_design_and_another_seed_another(paper):
    again = design_excitation(Delta(Params.paper()), max_iter=20, random_trials=5, seed=3)
    np.testing.assert_array_equal(again.trajectory.vector(), paper.trajectory.vector())
    other = design_excitation(Delta(Params.paper()), max_iter=2, random_trials=1, seed=4)
    assert not np.allclose(other.trajectory.vector(), paper.trajectory.vector())


def test_industrial_robot_within_its_torque_limit():
    e = design_excitation(Delta(Params.industrial()), max_iter=8, random_trials=2, speed_limit=2.0)
    assert e.torque_limit == 300.0 and max(e.peak_speed) <= 2.0 and max(e.peak_torque) <= 300.0
    assert e.condition < e.random_median


def test_the_csv_is_a_trajectory_deltactl_runs(paper, tmp_path):
    path = tmp_path / "traj.csv"
    write_csv(path, paper)
    header = path.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (5001, len(CSV_COLUMNS))
    np.testing.assert_allclose(np.diff(data[:, 0]), 1e-3, atol=1e-12)
    traj = CsvTrajectory(path)
    res = simulate("pd", duration=1.0, trajectory=traj, mode="sampled", disturbance=False,
                   gains={"Kp": 100.0, "Kd": 5.0})
    th = paper.trajectory.joint(res.t)[0]
    assert np.max(np.abs(res.theta_d - th)) < 1e-6  # the spline of the file reproduces the joint path
    assert res.metrics["rms_joint_error_rad"] < 0.05


def _cli(capsys, *args):
    code = main(["excite", *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err.strip().splitlines()


def test_excite_command(tmp_path, capsys):
    out = tmp_path / "traj.csv"
    code, text, err = _cli(capsys, "--out", out, "--max-iter", "3", "--period", "2", "--harmonics", "3", "--seed", "1")
    assert code == 0, err
    assert "condition number" in text and "median" in text
    assert len(out.read_text().splitlines()) == 2002
    code, _, err = _cli(capsys, "--out", out, "--max-iter", "3")
    assert code == 2 and len(err) == 1 and "--force" in err[0]
    for args, words in ((("--period", "0"), "period"), (("--harmonics", "0"), "harmonics"),
                        (("--speed-limit", "-1"), "speed limit"), (("--torque-limit", "0.5"), "torque")):
        code, _, err = _cli(capsys, "--out", tmp_path / "x.csv", "--max-iter", "2", *args)
        assert code == 2 and len(err) == 1 and words in err[0] and err[0].startswith("deltactl: error: "), err
        assert not (tmp_path / "x.csv").exists()
    code, _, err = _cli(capsys, "--out", tmp_path, "--max-iter", "2")
    assert code == 2 and "folder" in err[0]
