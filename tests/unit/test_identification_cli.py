"""``deltactl identify``: the files of docs/conventions.md, whole or not at all, and one-line errors for bad logs."""

import dataclasses
import json

import numpy as np
import pytest

from deltactl import Delta, Params
from deltactl.cli import main
from deltactl.contract import BASE_NAMES
from deltactl.identification import FourierTrajectory, design_excitation
from deltactl.identification.estimate import PHYSICAL_NAMES

ROBOT = dataclasses.replace(Params.paper(), damping=0.1, coulomb_friction=0.3)


@pytest.fixture(scope="module")
def trajectory():
    return design_excitation(Delta(ROBOT), max_iter=3, random_trials=1, seed=1).trajectory


def synthetic(traj, duration=4.0, seed=0, rate=1000.0):
    """``(t, theta, u)``: the trajectory at ``rate`` and the robot's torques by inverse dynamics, with noise."""
    t = np.arange(round(duration * rate)) / rate
    th, dth, ddth = traj.joint(t)
    u = Delta(ROBOT).inverse_dynamics(th, dth, ddth)
    return t, th, u + np.random.default_rng(seed).normal(0, 0.01, u.shape)


def write_log(path, t, theta, u, header=("t", "theta1", "theta2", "theta3", "u1", "u2", "u3")):
    cols = dict(zip(("t", "theta1", "theta2", "theta3", "u1", "u2", "u3"), [t, *theta.T, *u.T]))
    cols["extra"] = np.zeros_like(t)
    names = [h for h in header if h in cols or h == "extra"]
    data = np.column_stack([cols.get(h, t) for h in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.12g")
    return path


def cli(capsys, *args):
    code = main(["identify", *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err.strip().splitlines()


def one_line_error(code, err, *words):
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("deltactl: error: "), err
    for w in words:
        assert w in err[0], (w, err[0])


def test_identify_writes_the_conventions_layout(tmp_path, capsys, trajectory):
    # columns in another order, an extra one: read by their names
    order = ("u3", "theta1", "t", "extra", "u1", "theta3", "u2", "theta2")
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory), header=order)
    code, out, err = cli(capsys, log, "--out", tmp_path / "id", "--torques", "sampled",
                         "--robot-param", "damping=0.1")
    assert code == 0, err
    rec = json.loads((tmp_path / "id" / "identified.json").read_text())
    assert list(rec) == ["base_parameters", "parameters", "residual_rms_Nm", "validation_rms_Nm",
                         "versions"]
    assert list(rec["base_parameters"]) == list(BASE_NAMES)
    assert all(set(v) == {"value", "std"} for v in rec["base_parameters"].values())
    assert list(rec["parameters"]) == list(PHYSICAL_NAMES) and rec["validation_rms_Nm"] is None
    assert rec["base_parameters"]["coulomb_friction"]["value"] == pytest.approx(0.3, rel=0.01)
    assert rec["parameters"]["m2"] == pytest.approx(ROBOT.m2, rel=0.02)
    assert {p.name for p in (tmp_path / "id").iterdir()} == {
        "identified.json", "identified.md", "figure.png", "robot.toml"}
    assert "rod_inertia" in out and "uniform rods" in (tmp_path / "id" / "identified.md").read_text()
    assert main(["report", str(tmp_path / "id")]) == 0 and (tmp_path / "id" / "report.html").is_file()
    capsys.readouterr()
    one_line_error(*cli(capsys, log, "--out", tmp_path / "id")[::2], "already holds results", "--force")
    val = write_log(tmp_path / "val.csv", *synthetic(trajectory, seed=5))
    code, out, err = cli(capsys, log, "--validate", val, "--out", tmp_path / "id", "--force", "--torques", "sampled")
    assert code == 0, err
    rec = json.loads((tmp_path / "id" / "identified.json").read_text())
    assert 0 < rec["validation_rms_Nm"] < 0.01


def _bad_logs(tmp_path, traj):
    t, th, u = synthetic(traj)
    nan = u.copy()
    nan[700, 1] = np.nan
    uneven = t.copy()
    uneven[1000:] += 0.0005
    still = np.tile(th[:1], (len(t), 1))
    w, phase = 2 * np.pi * 0.5, np.arange(3)  # 0.01 rad at 0.5 Hz: too little acceleration to see the inertia
    slow = th[:1] + 0.01 * np.sin(w * t[:, None] + phase)
    slow_u = Delta(ROBOT).inverse_dynamics(slow, 0.01 * w * np.cos(w * t[:, None] + phase),
                                           -0.01 * w * w * np.sin(w * t[:, None] + phase))
    slow_u += np.random.default_rng(3).normal(0, 0.01, u.shape)
    return {
        "missing": (write_log(tmp_path / "a.csv", t, th, u, header=("t", "theta1", "theta2", "u1", "u3")),
                    ["has no column theta3, u2"]),
        "nan": (write_log(tmp_path / "b.csv", t, th, nan), ["line 702", "u2", "NaN"]),
        "uneven": (write_log(tmp_path / "c.csv", uneven, th, u), ["not at a fixed rate", "line 1002"]),
        "short": (write_log(tmp_path / "d.csv", t[:1000], th[:1000], u[:1000]), ["1000 samples", "at least 1288"]),
        "still": (write_log(tmp_path / "e.csv", t, still, u), ["does not excite the base parameter"]),
        "slow": (write_log(tmp_path / "f.csv", t, slow, slow_u), ["does not excite the base parameter", "enough"]),
        "nofile": (tmp_path / "none.csv", ["does not exist"]),
    }


@pytest.mark.parametrize("case", ["missing", "nan", "uneven", "short", "still", "slow", "nofile"])
def test_a_bad_log_is_one_line_and_nothing_is_written(case, tmp_path, capsys, trajectory):
    path, words = _bad_logs(tmp_path, trajectory)[case]
    one_line_error(*cli(capsys, path, "--out", tmp_path / "out")[::2], *words)
    assert not (tmp_path / "out").exists()


def test_a_cutoff_above_nyquist_is_refused(tmp_path, capsys, trajectory):
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    one_line_error(*cli(capsys, log, "--cutoff", "600", "--out", tmp_path / "out")[::2], "below half the log's rate")
    assert not (tmp_path / "out").exists()


def test_the_fourier_trajectory_runs_as_a_platform_path(trajectory):
    """x = fk(theta), dx = J dtheta, ddx = J ddtheta + Jdot dtheta; ik brings back theta (the same branch)."""
    robot = Delta(ROBOT)
    t = np.linspace(0, trajectory.period, 50)
    th, dth, _ = trajectory.joint(t)
    x, dx, ddx = trajectory(t)
    np.testing.assert_allclose(robot.ik(x), th, atol=1e-10)
    h = 1e-6
    xp, xm = trajectory(t + h)[0], trajectory(t - h)[0]
    np.testing.assert_allclose((xp - xm) / (2 * h), dx, atol=1e-6)
    assert isinstance(trajectory, FourierTrajectory) and trajectory.describe()["type"] == "fourier"


def test_identify_writes_a_robot_file_of_the_identified_robot(tmp_path, capsys, trajectory):
    """robot.toml reloads; its base parameters are the identified ones; the rest, the robot's."""
    from deltactl.contract import base_matrix, regressor_values
    from deltactl.simulation.robot_spec import robot_preset

    given = tmp_path / "given.toml"
    given.write_text('preset = "paper"\ntorque_limit = 50\n[sensing]\nmode = "sampled"\n'
                     "delay = 1\n")
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    code, out, err = cli(capsys, log, "--out", tmp_path / "id", "--torques", "sampled", "--robot",
                         given)
    assert code == 0, err
    assert "robot.toml" in out
    rec = json.loads((tmp_path / "id" / "identified.json").read_text())
    beta = np.array([rec["base_parameters"][n]["value"] for n in BASE_NAMES])
    ident = robot_preset(str(tmp_path / "id" / "robot.toml"))
    p = ident.params
    assert np.allclose(base_matrix(p.L1, p.L2) @ regressor_values(p), beta, rtol=1e-12, atol=1e-12)
    assert p.I2 == pytest.approx(p.m2 * p.L2 ** 2 / 12, rel=1e-12)  # the split: uniform rods
    g = robot_preset(str(given))
    identified = {n: getattr(p, n) for n in PHYSICAL_NAMES}
    assert p == dataclasses.replace(g.params, **identified, payload=0.0)
    assert (ident.sensing, ident.mode, p.torque_limit) == (g.sensing, "sampled", 50.0)
    assert p.coulomb_friction == pytest.approx(ROBOT.coulomb_friction, rel=0.05)
    assert p.damping == pytest.approx(ROBOT.damping, rel=0.1)


def _md_rows(text, heading):
    """The cells of the markdown table whose header row starts with ``| heading |``."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {heading} |"))
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    return [c.strip() for c in lines[start].strip().strip("|").split("|")], rows


def test_identified_md_tables_are_identified_json_under_their_headings(tmp_path, capsys,
                                                                       trajectory):
    """identified.md read back cell by cell: each base parameter's value, std and relative std
    in its own column and row (as identified.json holds them), each physical one with its unit."""
    from deltactl.contract import BASE_PARAMETERS

    log = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    assert cli(capsys, log, "--out", tmp_path / "id", "--torques", "sampled")[0] == 0
    rec = json.loads((tmp_path / "id" / "identified.json").read_text())
    text = (tmp_path / "id" / "identified.md").read_text()
    header, rows = _md_rows(text, "base parameter")
    assert header == ["base parameter", "combination", "value", "std", "relative std", "unit"]
    assert [r[0] for r in rows] == list(BASE_NAMES)
    for (name, unit, combination), row in zip(BASE_PARAMETERS, rows):
        v, s = rec["base_parameters"][name]["value"], rec["base_parameters"][name]["std"]
        assert 0 < s < abs(v)  # value and std differ, so a swap of the columns would show
        want = [combination, f"{v:.6g}", f"{s:.3g}", f"{100 * s / abs(v):.3g} %", unit]
        assert row[1:] == want, row
    header, rows = _md_rows(text, "parameter")
    assert header == ["parameter", "value", "unit"]
    assert [r[0] for r in rows] == list(PHYSICAL_NAMES)
    units = {"m1": "kg", "m2": "kg", "mP": "kg", "I1": "kg m^2", "I2": "kg m^2",
             "damping": "N m s/rad", "coulomb_friction": "N m"}
    for name, value, unit in rows:
        got = rec["parameters"][name]
        assert value == ("cannot be recovered" if got is None else f"{got:.6g}")
        assert unit == units[name]
