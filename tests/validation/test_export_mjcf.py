"""``deltactl export-mjcf``: the written file is the validated MJCF, it loads in MuJoCo, and its statics
projected on the loop-closure manifold are the compiled model's; misuse is one line, exit code 2.

The projection is the one of ``tests/test_mujoco.py`` (``mj_delta``): a velocity basis from
MuJoCo's own constraint Jacobians, checked here against the compiled ``full_velocity``.
"""

import io
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from deltactl import Delta, Params
from deltactl.cli import main
from deltactl.cli.options import robot_params
from deltactl.model.mjcf import mjcf_xml
from tests.mj_delta import MjDelta, projected_statics

#: The paper's robot and three others, as a user gives them (low-gravity with a --home: at the
#: default (0, 0, 0.7) its arms point up, 0.04 from a serial singularity).
ROBOTS = {
    "paper": [],
    "long-arms": ["L1=0.36", "L2=0.7", "R=0.2", "r=0.06", "m1=0.6", "m2=0.25", "mP=0.5", "I1=0.031104",
                  "I2=0.008166666666666666", "damping=0.02"],
    "low-gravity": ["L1=0.25", "L2=1.0", "R=0.3", "r=0.03", "m1=0.3", "m2=0.6", "mP=0.2", "I1=0.00625",
                    "I2=0.05", "g=3.7"],
    # a drive: the reflected inertia N^2 J_m (0.02 kg m^2; N J_m would be 0.001) is the armature
    "geared": ["gear_ratio=20", "rotor_inertia=5e-5"],
}
HOMES = {"low-gravity": (0.0, 0.0, 0.9)}
RTOL = 1e-12


def _cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(["export-mjcf", *map(str, argv)], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def _export(path, params, *extra):
    code, out, err = _cli("--out", path, *[a for p in params for a in ("--robot-param", p)], *extra)
    assert code == 0 and err == "", err
    assert out.startswith(f"mjcf: {path} (") and out.count("\n") == 1
    return path


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("name", list(ROBOTS))
def test_exported_model_agrees_with_the_compiled_model(name, tmp_path, reachable, rng, measured):
    params, home = robot_params(ROBOTS[name]), HOMES.get(name, (0.0, 0.0, 0.7))
    path = _export(tmp_path / "delta.xml", ROBOTS[name], "--home", ",".join(map(str, home)))
    robot, sim = Delta(params), MjDelta(model=mujoco.MjModel.from_xml_path(str(path)))
    thetas = [robot.ik(home), *reachable(robot, rng, 5)]
    for theta in thetas:
        R, M_red, g_red = projected_statics(sim, robot, theta)
        assert np.max(np.abs(sim.constraint_rows() @ R)) < 1e-13
        # the basis is the compiled model's velocity map: dq_mj = R dtheta puts the platform at full_velocity's x
        for k in range(3):
            e = np.eye(3)[k]
            assert _rel(R[-3:] @ e, robot.full_velocity(theta, e)[9:12]) < RTOL
        err_M, err_g = _rel(M_red, robot.mass_matrix(theta)), _rel(g_red, robot.gravity(theta))
        measured("exported MJCF projected mass matrix vs mass_matrix (relative)", err_M)
        measured("exported MJCF projected gravity vs gravity (relative)", err_g)
        assert err_M < RTOL and err_g < RTOL, (err_M, err_g)


def test_file_is_the_validated_mjcf_with_a_home_keyframe(tmp_path, robot):
    text = _export(tmp_path / "delta.xml", []).read_text()
    first, body = text.split("\n", 1)
    assert re.fullmatch(r"<!-- deltactl \S+ export-mjcf: .* -->", first) and "L2=0.8" in first
    key = re.search(r"\n  <keyframe>\n.*?</keyframe>", body, re.S)
    assert key and body.replace(key.group(0), "") == mjcf_xml(Params.paper())
    # The keyframe: at rest on the manifold, the motors holding the robot against gravity.
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    theta = robot.ik([0.0, 0.0, 0.7])
    assert np.allclose(data.qpos[[0, 5, 10]], theta, rtol=0, atol=1e-15)
    assert np.allclose(data.ctrl, robot.gravity(theta), rtol=1e-14, atol=0)
    assert np.max(np.abs(data.efc_pos)) < 1e-14
    # The soft constraints settle (1.6e-3 rad/s^2 at first, against 32 without the motors), then it rests.
    assert np.max(np.abs(data.qacc[[0, 4, 8]])) < 5e-3
    for _ in range(1000):  # 0.1 s
        mujoco.mj_step(model, data)
    assert np.max(np.abs(data.qpos[[0, 5, 10]] - theta)) < 1e-9


def test_home_option(tmp_path, robot):
    _export(tmp_path / "a.xml", [], "--home", "0.1,-0.05,0.65")
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "a.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    assert np.allclose(data.qpos[15:18], [0.1, -0.05, 0.65], rtol=0, atol=1e-15)
    assert np.allclose(data.qpos[[0, 5, 10]], robot.ik([0.1, -0.05, 0.65]), rtol=0, atol=1e-15)


def _refused(tmp_path, *argv, match):
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = _cli(*argv)
    assert code == 2 and out == "", (code, out, err)
    assert err.count("\n") == 1 and err.startswith("deltactl: error: "), err
    assert re.search(match, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written, no partial file


def test_existing_file_needs_force(tmp_path):
    path = tmp_path / "delta.xml"
    _export(path, [], "--home", "0.1,0,0.7")
    keep = path.read_text()
    _refused(tmp_path, "--out", path, match="already exists; pass --force")
    _refused(tmp_path, "--out", path, "--force", "--robot-param", "L2=0.1", match="cannot close its loops")
    assert path.read_text() == keep  # a refused robot leaves the old file alone
    _export(path, [], "--force")
    assert path.read_text().startswith("<!-- deltactl") and path.read_text() != keep
    other = tmp_path / "other.xml"
    other.write_text("keep")  # not written by export-mjcf: --force does not replace it
    _refused(tmp_path, "--out", other, "--force", match="not a file of `deltactl export-mjcf`")
    assert other.read_text() == "keep"


@pytest.mark.parametrize("where, match", [
    (".", "it is a folder"),
    ("missing/delta.xml", "does not exist"),
    ("file.txt/delta.xml", "is a file, not a folder"),
])
def test_bad_destinations(tmp_path, where, match):
    (tmp_path / "file.txt").write_text("x")
    _refused(tmp_path, "--out", tmp_path / where, "--force", match=match)


def test_unwritable_destination(tmp_path):
    """/proc refuses new files even to root (a chmod'ed folder would not stop root)."""
    code, out, err = _cli("--out", "/proc/deltactl-model.xml")
    assert code == 2 and out == "" and err.count("\n") == 1 and "/proc/deltactl-model.xml" in err, err
    assert not list(Path("/proc").glob(".deltactl-model.xml.*"))


@pytest.mark.parametrize("params, match", [
    (["L2=0.1"], "cannot close its loops with the platform at x = \\(0, 0, 0.7\\) m"),
    (["I1=0.005"], "I1=0.005 is below m1 \\(L1/2\\)\\^2"),
    (["L2=-1"], "L2=-1.0 must be positive"),
    (["L1=0.1", "L2=0.1"], "too short to close the loops"),
    (["mass=2"], "give NAME=VALUE"),
])
def test_invalid_robots(tmp_path, params, match):
    _refused(tmp_path, "--out", tmp_path / "delta.xml", *[a for p in params for a in ("--robot-param", p)],
             match=match)


def test_home_near_a_singularity_or_out_of_reach(tmp_path):
    _refused(tmp_path, "--out", tmp_path / "d.xml", "--home", "0,0,2", match="cannot close its loops")
    near = [a for p in ROBOTS["low-gravity"] for a in ("--robot-param", p)]
    _refused(tmp_path, "--out", tmp_path / "d.xml", *near, match="within 0.05 of a singularity .* x = \\(0, 0, 0.7\\)")
    _refused(tmp_path, "--out", tmp_path / "d.xml", "--home", "0,0", match="three numbers")


def test_out_is_required(tmp_path):
    _refused(tmp_path, match="--out")
