"""Every JSON file deltactl writes is strict JSON: no Infinity, no NaN (docs/conventions.md, "Files").

The commands run with the small settings of their own tests, on the cases that hold infinite
values (no torque limit, the adaptive CTC's ``adapt_limit``) and missing ones (a diverged run).
"""

import json
import math

import numpy as np
import pytest

from deltactl.cli import main
from deltactl.jsonio import dumps, finite, limit, versions

from .test_identification_cli import synthetic, trajectory, write_log  # noqa: F401  (trajectory: a fixture)


def _refuse(name):
    raise ValueError(f"not strict JSON: {name}")


def strict(path):
    """``path`` parsed by a strict parser (``Infinity``, ``-Infinity``, ``NaN`` raise)."""
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=_refuse)


def run(capsys, *args):
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    return code, err


@pytest.mark.timeout(300)  # seven commands: 20 s on an idle 2-core machine, over 100 s on a loaded one
def test_every_written_json_is_strict(tmp_path, capsys, trajectory):  # noqa: F811
    short = ("--duration", "0.02")
    assert run(capsys, "simulate", "--controller", "actc", *short, "--out", tmp_path / "sim")[0] == 0
    assert run(capsys, "compare", "--controllers", "ctc,actc", *short, "--out", tmp_path / "cmp")[0] == 0
    # a run that diverges: its metrics are missing values
    code, err = run(capsys, "simulate", "--controller", "ctc", "--Kp", "1e9", "--duration", "0.05",
                    "--out", tmp_path / "div")
    assert code != 0 and "diverged" in err, err
    # sampled mode: the scalar engine, no first-use compile of the lockstep actc loop (12 s of CPU)
    assert run(capsys, "sweep", "--no-progress", "--samples", 2, "--controllers", "actc", "--scheduler", "serial",
               "--mode", "sampled", "--duration", "0.05", "--out", tmp_path / "sw")[0] == 0
    assert run(capsys, "plan", "--method", "cycloidal", "--out", tmp_path / "plan")[0] == 0
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    assert run(capsys, "identify", log, "--out", tmp_path / "id")[0] == 0

    written = sorted(tmp_path.rglob("*.json"))
    names = {p.relative_to(tmp_path).as_posix() for p in written}
    assert {"sim/metrics.json", "cmp/comparison.json", "cmp/actc/metrics.json", "div/metrics.json",
            "sw/sweep.json", "plan/plan.json", "id/identified.json"} <= names, names
    for path in written:
        strict(path)
    sim = strict(tmp_path / "sim" / "metrics.json")
    # the values that were infinite are null, and read back as no limit
    assert sim["options"]["params"]["torque_limit"] is None
    assert limit(sim["options"]["params"]["torque_limit"]) == math.inf
    div = strict(tmp_path / "div" / "metrics.json")
    assert div["complete"] is False
    for rec in (sim, div, *strict(tmp_path / "cmp" / "comparison.json").values(),
                strict(tmp_path / "sw" / "sweep.json"), strict(tmp_path / "plan" / "plan.json"),
                strict(tmp_path / "id" / "identified.json")):
        assert rec["versions"] == versions()
    # the report shows them
    assert run(capsys, "report", tmp_path / "sim", "--no-animation")[0] == 0
    assert f"numpy (versions)</td><td>{np.__version__}" in (tmp_path / "sim" / "report.html").read_text()
    # animate reads a null torque limit back
    assert run(capsys, "animate", tmp_path / "sim", "--frame", "0.01", "--out", tmp_path / "f.png")[0] == 0


def test_non_finite_values_are_written_as_null():
    rec = {"a": math.inf, "b": [-math.inf, 1.5, float("nan")], "c": np.float64("nan"), "d": np.array([1.0, np.inf]),
           "e": (np.int64(3), "x", None, True)}
    assert json.loads(dumps(rec), parse_constant=_refuse) == {
        "a": None, "b": [None, 1.5, None], "c": None, "d": [1.0, None], "e": [3, "x", None, True]}
    assert finite({"x": 2.0}) == {"x": 2.0}
    assert limit(None) == math.inf and limit(400.0) == 400.0
    v = versions()
    assert set(v) == {"python", "numpy", "scipy", "casadi", "matplotlib", "deltactl", "git"}
    assert v["numpy"] == np.__version__


def test_an_older_sweep_json_with_infinity_still_resumes(tmp_path, capsys):
    """A sweep.json written before strict JSON (``Infinity``) resumes with the same options."""
    args = ("sweep", "--no-progress", "--samples", 1, "--controllers", "actc", "--scheduler", "serial",
            "--mode", "sampled", "--duration", "0.05", "--out", tmp_path / "sw")  # sampled: no lockstep compile
    assert run(capsys, *args)[0] == 0
    meta = tmp_path / "sw" / "sweep.json"
    rec = strict(meta)
    assert rec["gains"]["actc"]["adapt_limit"] is None
    rec["gains"]["actc"]["adapt_limit"] = math.inf
    meta.write_text(json.dumps(rec))  # Python's default: Infinity
    code, err = run(capsys, *args[:3], 2, *args[4:])
    assert code == 0, err


@pytest.mark.parametrize("text", ["Infinity", "-Infinity", "NaN"])
def test_the_strict_parser_refuses_the_constants(text):
    with pytest.raises(ValueError, match="not strict JSON"):
        json.loads(f'{{"x": {text}}}', parse_constant=_refuse)
