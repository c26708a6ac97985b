"""Plans that leave room for feedback (``--torque-margin``), and the place and pick errors of a
run tracking one."""

import json

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.cli import main
from deltactl.planning import make_task
from deltactl.planning.output import write_plan_files
from deltactl.planning.verify import samples
from deltactl.simulation.metrics import MetricsAccumulator
from deltactl.simulation.trajectory_csv import CsvTrajectory
from tests.planning_support import planned


@pytest.mark.parametrize("method", ("optimal", "cycloidal"))
def test_the_margin_is_kept_by_the_plans_own_torques_by_inverse_dynamics(method, tmp_path):
    plan = planned(method, torque_margin=0.25)
    t, th, dth, ddth, _ = samples(plan.cycle)
    u = Delta(plan.task.params).inverse_dynamics(
        th, dth, ddth
    )  # recomputed, not the plan's own column
    limit = plan.task.params.torque_limit
    assert limit == 40.0 and plan.task.limits.torque == pytest.approx(0.75 * limit)
    peak = np.max(np.abs(u))
    assert 0.74 * limit < peak <= 0.75 * limit * (1 + 1e-9)  # kept free, and no more than that
    write_plan_files(tmp_path, plan)
    rec = json.loads((tmp_path / "plan.json").read_text())
    assert (rec["torque_margin"], rec["torque_limit_Nm"]) == (0.25, 40.0)
    assert rec["planned_torque_limit_Nm"] == pytest.approx(30.0)


def test_the_default_margin_and_the_minimum_time_plan():
    assert make_task("industrial").limits.torque == pytest.approx(320.0)
    free = planned("cycloidal", torque_margin=0.0)
    t, th, dth, ddth, _ = samples(free.cycle)
    assert np.max(np.abs(Delta(free.task.params).inverse_dynamics(th, dth, ddth))) > 0.99 * 40.0
    assert planned("cycloidal").cycle_time_s > free.cycle_time_s


@pytest.mark.parametrize("margin", ("1", "-0.1", "nan"))
def test_a_bad_margin_is_refused(margin, tmp_path, capsys):
    assert main(["plan", "--torque-margin", margin, "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "torque margin" in err[0], err
    assert not (tmp_path / "p").exists()


def _known_plan(folder, t_place=0.3004, t_pick=0.7007, rate=1000.0):
    """A plan folder by hand: a cosine move pick -> place arriving at ``t_place``, back at
    ``t_pick``."""
    pick, place = np.array([-0.1, 0.0, 0.7]), np.array([0.1, 0.0, 0.7])
    t = np.arange(int(0.8 * rate) + 1) / rate

    def move(a, b, t0, t1, tt):
        s = np.clip((tt - t0) / (t1 - t0), 0, 1)
        return a + np.outer((1 - np.cos(np.pi * s)) / 2, b - a)

    x = np.where(
        (t < 0.4)[:, None], move(pick, place, 0.0, t_place, t), move(place, pick, 0.4, t_pick, t)
    )
    folder.mkdir()
    np.savetxt(
        folder / "trajectory.csv",
        np.column_stack([t, x]),
        delimiter=",",
        header="t,x,y,z",
        comments="",
    )
    legs = [
        {
            "from": "pick",
            "to": "place",
            "start_s": 0.0,
            "motion_time_s": t_place,
            "rest_s": 0.4 - t_place,
        },
        {
            "from": "place",
            "to": "pick",
            "start_s": 0.4,
            "motion_time_s": t_pick - 0.4,
            "rest_s": 0.0,
        },
    ]
    (folder / "plan.json").write_text(json.dumps({"legs": legs}))
    return folder / "trajectory.csv", place, pick


def test_place_and_pick_errors_by_hand_on_a_known_run(tmp_path):
    csv, place, pick = _known_plan(tmp_path / "plan")
    traj = CsvTrajectory(csv)
    assert traj.checkpoints == {"place_error_m": 0.3004, "pick_error_m": pytest.approx(0.7007)}
    res = simulate("ctc", duration=0.8, mismatch=1.3, trajectory=traj)
    m = res.metrics
    e = res.x - res.x_d
    by_hand = {
        k: np.linalg.norm([np.interp(tc, res.t, e[:, i]) for i in range(3)])
        for k, tc in traj.checkpoints.items()
    }
    assert m["place_error_m"] == pytest.approx(by_hand["place_error_m"], rel=1e-12)
    assert m["pick_error_m"] == pytest.approx(by_hand["pick_error_m"], rel=1e-12)
    assert 1e-6 < m["place_error_m"] < 0.05  # a real miss: the model 30 % off, the disturbance on
    # the platform's distance from the point itself, at the samples either side of the arrival
    for key, point, tc in (("place_error_m", place, 0.3004), ("pick_error_m", pick, 0.7007)):
        near = [np.linalg.norm(res.x[k] - point) for k in (int(tc * 1000), int(tc * 1000) + 1)]
        assert min(near) - 2e-5 <= m[key] <= max(near) + 2e-5
    short = simulate("ctc", duration=0.5, mismatch=1.3, trajectory=traj).metrics
    assert short["place_error_m"] == m["place_error_m"] and short["pick_error_m"] is None
    (tmp_path / "plan" / "plan.json").unlink()
    assert (
        "place_error_m" not in simulate("ctc", duration=0.5, trajectory=CsvTrajectory(csv)).metrics
    )


def test_the_checkpoints_do_not_depend_on_the_batches():
    rng = np.random.default_rng(0)
    t = np.arange(50) / 1000.0
    x, xd, z = rng.normal(size=(50, 3)), rng.normal(size=(50, 3)), np.zeros((50, 3))
    values = []
    for cuts in ((), (20,), (20, 21), (5, 30, 49)):
        acc = MetricsAccumulator(checkpoints={"place_error_m": 0.0205})
        for part in np.split(np.arange(50), cuts):
            acc.add(z[part], z[part], x[part], xd[part], z[part], t=t[part])
        values.append(acc.result(0.0)["place_error_m"])
    e = x - xd
    assert values == pytest.approx([np.linalg.norm((e[20] + e[21]) / 2)] * 4, rel=1e-13)


def test_simulate_writes_them_in_metrics_json(tmp_path, capsys):
    csv, _, _ = _known_plan(tmp_path / "plan")
    out = tmp_path / "run"
    assert (
        main(
            [
                "simulate",
                "--controller",
                "ctc",
                "--trajectory",
                str(csv),
                "--duration",
                "0.8",
                "--out",
                str(out),
            ]
        )
        == 0
    ), capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    res = simulate("ctc", duration=0.8, trajectory=CsvTrajectory(csv), params=Params.paper())
    assert m["place_error_m"] == pytest.approx(res.metrics["place_error_m"], rel=1e-9)
    assert m["pick_error_m"] == pytest.approx(res.metrics["pick_error_m"], rel=1e-9)


def test_lockstep_runs_report_the_plans_arrivals_as_simulate_does(tmp_path):
    """simulate_many's lockstep lanes carry the checkpoints of a plan's trajectory (with and
    without trajectories kept) and give simulate's place and pick errors."""
    from deltactl import simulate_many

    csv, _, _ = _known_plan(tmp_path / "plan")
    traj = CsvTrajectory(csv)
    one = simulate("ctc", duration=0.8, mismatch=1.3, trajectory=traj).metrics
    for keep in (False, True):
        lanes = simulate_many("ctc", duration=0.8, mismatch=[1.3, 1.3], trajectory=traj,
                              trajectories=keep)
        for r in lanes:
            assert r.options["engine"] == "lockstep"
            for key in ("place_error_m", "pick_error_m"):
                assert r.metrics[key] == pytest.approx(one[key], rel=1e-12)
