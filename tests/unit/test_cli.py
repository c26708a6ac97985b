"""The command line in-process (``deltactl.cli.main(argv)``): what each command writes, and what bad input gets.

``main`` returns the exit code and prints errors on stderr, so each case is one call
(``capsys`` reads stderr).  The subprocess runs of the installed command (compare's
files and reproducibility, Ctrl-C on a long run) are in ``tests/e2e``.
"""

import json
import shutil

import numpy as np
import pytest

from deltactl.cli import main
from deltactl.jsonio import limit
from tests import ROOT, seed_cache
from tests.sweep_support import without_builds


def cli(args, capsys, code=None):
    """``main(args)`` -> (exit code, stderr); ``code`` asserts the exit code."""
    rc = main([str(a) for a in args])
    err = capsys.readouterr().err
    if code is not None:
        assert rc == code, err
    return rc, err


def assert_one_line_error(rc, err, *words):
    assert rc == 2, (rc, err)
    lines = without_builds(err.strip().splitlines())  # a first-use build may announce itself first
    assert len(lines) == 1, err
    assert lines[0].startswith("deltactl: error: ")
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


def no_partial_files(d):
    return not any(".partial-" in p.name for p in d.rglob("*"))


@pytest.fixture
def here(tmp_path, monkeypatch):
    """Run in a fresh folder, with the session's generated model and cache."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DELTACTL_GENERATED_DIR", raising=False)
    return tmp_path


def metrics(folder):
    return json.loads((folder / "metrics.json").read_text())


def test_force_overwrites(here, capsys):
    cli(["simulate", "--controller", "ctc", "--duration", "0.1", "--out", "r"], capsys, 0)
    before = (here / "r" / "metrics.json").read_bytes()
    rc, err = cli(["simulate", "--controller", "ctc", "--duration", "0.1", "--out", "r"], capsys)
    assert_one_line_error(rc, err, "already holds results", "--force")
    assert (here / "r" / "metrics.json").read_bytes() == before
    rc, err = cli(["compare", "--duration", "0.1", "--out", "r"], capsys)  # nor by another command
    assert_one_line_error(rc, err, "r")
    assert (here / "r" / "metrics.json").read_bytes() == before
    cli(["simulate", "--controller", "ctc", "--duration", "0.2", "--out", "r", "--force"], capsys, 0)
    assert metrics(here / "r")["options"]["duration"] == 0.2
    assert no_partial_files(here)


def test_compare_into_a_simulate_folder_says_what_it_holds(here, capsys):
    cli(["simulate", "--controller", "ctc", "--duration", "0.05", "--out", "r"], capsys, 0)
    rc, err = cli(["compare", "--duration", "0.05", "--out", "r", "--force"], capsys)
    assert rc == 2 and "did not write" not in err and "holds the results of `deltactl simulate`" in err, err
    cli(["compare", "--duration", "0.05", "--out", "c"], capsys, 0)
    rc, err = cli(["simulate", "--controller", "ctc", "--duration", "0.05", "--out", "c", "--force"], capsys)
    assert rc == 2 and "holds the results of `deltactl compare`" in err, err


def test_simulate_options_reach_the_run(here, capsys):
    cli(["simulate", "--controller", "smc", "--duration", "0.1", "--switching", "arctan", "--no-disturbance",
         "--mismatch", "1.1", "--Ks", "20,25,30", "--out", "r"], capsys, 0)
    o = metrics(here / "r")["options"]
    assert o["gains"]["switching"] == "arctan" and o["gains"]["Ks"] == [20.0, 25.0, 30.0]
    assert o["disturbance"] == 0.0 and o["mismatch"] == 1.1 and o["duration"] == 0.1
    assert o["model_params"]["m1"] == pytest.approx(1.1 * o["params"]["m1"])


def test_nnsmc_options_reach_the_run(here, capsys):
    cli(["simulate", "--controller", "nnsmc", "--duration", "0.05", "--eta", "0", "--gamma", "0",
         "--rbf-width", "1,2,4", "--nn-form", "textbook", "--mode", "sampled", "--control-rate", "500",
         "--out", "r"], capsys, 0)
    o = metrics(here / "r")["options"]
    assert o["gains"]["eta"] == 0.0 and o["gains"]["gamma"] == 0.0 and o["gains"]["rbf_width"] == [1.0, 2.0, 4.0]
    assert o["gains"]["form"] == "textbook" and o["mode"] == "sampled" and o["control_rate"] == 500.0


def test_adapt_limit_reaches_the_run(here, capsys):
    cli(["simulate", "--controller", "actc", "--duration", "0.05", "--adapt-limit", "inf", "--out", "r"], capsys, 0)
    written = metrics(here / "r")["options"]["gains"]["adapt_limit"]
    assert written is None and limit(written) == float("inf")  # strict JSON: null is no limit
    cli(["simulate", "--controller", "actc", "--duration", "0.05", "--robot-param", "torque_limit=5",
         "--adapt-limit", "3.5", "--out", "s"], capsys, 0)
    assert metrics(here / "s")["options"]["gains"]["adapt_limit"] == 3.5


def test_trajectory_csv_matches_metrics(here, capsys):
    cli(["simulate", "--controller", "smc", "--duration", "0.2", "--out", "r"], capsys, 0)
    data = np.loadtxt(here / "r" / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape == (201, 16)
    m = metrics(here / "r")
    e = data[:, 1:4] - data[:, 4:7]
    assert np.sqrt(np.mean(e ** 2)) == pytest.approx(m["rms_joint_error_rad"], rel=1e-12)
    assert np.max(np.abs(data[:, 13:16])) == pytest.approx(m["max_abs_torque_Nm"], rel=1e-12)
    assert m["complete"] is True and len(m["source_hash"]) == 64 and m["deltactl_version"]


def _write_csv(path, rows, header=True):
    text = ("t,x,y,z\n" if header else "") + "\n".join(",".join(str(v) for v in r) for r in rows)
    path.write_text(text + ("\n" if rows else ""))
    return path


def _circle_rows(n=400, rate=200.0, z=0.7):
    t = np.arange(n) / rate
    return np.column_stack([t, 0.1 * np.sin(t), 0.1 * (1 - np.cos(t)), z + 0 * t]).tolist()


BAD_CLI = {
    "unknown controller": (["simulate", "--controller", "pid"], ["invalid choice"]),
    "negative gain": (["simulate", "--controller", "ctc", "--Kp", "-5"], ["Kp", "positive"]),
    "gain of another controller": (["simulate", "--controller", "smc", "--Kp", "5"], ["--Kp", "ctc"]),
    "zero adapt limit": (["simulate", "--controller", "actc", "--adapt-limit", "0"], ["adapt_limit", "positive"]),
    "per-joint adapt limit": (["simulate", "--controller", "actc", "--adapt-limit", "1,2,3"],
                              ["adapt_limit", "a number"]),
    "two-valued gain": (["simulate", "--controller", "ctc", "--Kd", "1,2"], ["three"]),
    "zero step": (["simulate", "--controller", "ctc", "--h", "0"], ["h=0"]),
    "negative duration": (["simulate", "--controller", "ctc", "--duration", "-1"], ["duration"]),
    "NaN duration": (["simulate", "--controller", "ctc", "--duration", "nan"], ["duration"]),
    "Inf mismatch": (["simulate", "--controller", "ctc", "--mismatch", "inf"], ["mismatch"]),
    "zero mismatch": (["compare", "--mismatch", "0"], ["mismatch"]),
    "non-numeric": (["simulate", "--controller", "ctc", "--duration", "two"], ["not a number"]),
    "duration not a multiple of h": (["simulate", "--controller", "ctc", "--duration", "0.00015"],
                                     ["multiple"]),
    "stiff arctan": (["simulate", "--controller", "smc", "--switching", "arctan", "--arctan-c", "1000"],
                     ["too stiff"]),
    "missing CSV": (["simulate", "--controller", "ctc", "--trajectory", "nope.csv"], ["does not exist"]),
    "unknown option": (["compare", "--speed", "3"], ["unrecognized"]),
    "zero length": (["compare", "--robot-param", "L1=0"], ["L1", "positive"]),
    "negative mass": (["simulate", "--controller", "smc", "--robot-param", "m2=-0.1"], ["m2", "positive"]),
    "zero inertia": (["simulate", "--controller", "smc", "--robot-param", "I2=0"], ["I2", "positive"]),
    "NaN parameter": (["simulate", "--controller", "smc", "--robot-param", "mP=nan"], ["mP", "not finite"]),
    "loops cannot close": (["compare", "--robot-param", "L2=0.1", "--robot-param", "L1=0.05"],
                           ["L2", "too short to close the loops"]),
    "unknown parameter": (["compare", "--robot-param", "mass=3"], ["NAME=VALUE"]),
    "robot whose workspace misses the circle": (["compare", "--robot-param", "L2=0.5"],
                                                ["singularity at t = 0.0873 s"]),
}


@pytest.mark.parametrize("case", list(BAD_CLI))
def test_bad_cli_input_gets_one_line_and_exit_2(here, capsys, case):
    args, words = BAD_CLI[case]
    assert_one_line_error(*cli([*args, "--out", "r"], capsys), *words)
    assert not (here / "r").exists()


BAD_CSV = {
    "empty": ([], ["empty"]),
    "too few rows": (_circle_rows(5), ["at least"]),
    "unsorted": ([[0.0, 0, 0, 0.7], [0.1, 0, 0, 0.7], [0.05, 0, 0, 0.7]] + _circle_rows(10)[3:],
                 ["not increasing"]),
    "non-numeric": ([[0.0, 0, 0, 0.7], [0.005, "abc", 0, 0.7]] + _circle_rows(10)[2:], ["non-numeric"]),
    "NaN cell": ([[0.0, 0, 0, 0.7], [0.005, "nan", 0, 0.7]] + _circle_rows(10)[2:], ["NaN"]),
    "uneven rate": ([[0.0, 0, 0, 0.7], [0.003, 0, 0, 0.7]] + _circle_rows(10)[2:], ["fixed rate"]),
    "outside the workspace": ([[k * 0.01, 0.1, 0, 1.2] for k in range(300)],
                              ["leaves the workspace at t = 0.0000 s"]),
    "through a singularity": ([[k * 0.01, 0, 0, 0.7 + 0.0019 * k] for k in range(300)],
                              ["singularity at t = "]),
    "too short": (_circle_rows(50), ["covers t"]),
}


@pytest.mark.parametrize("case", list(BAD_CSV))
def test_bad_trajectory_csv(here, capsys, case):
    rows, words = BAD_CSV[case]
    _write_csv(here / "traj.csv", rows)
    rc, err = cli(["simulate", "--controller", "ctc", "--trajectory", "traj.csv", "--out", "r"], capsys)
    assert_one_line_error(rc, err, "traj.csv" if case not in ("outside the workspace", "through a singularity")
                          else "trajectory", *words)
    assert not (here / "r").exists()


def test_csv_trajectory_runs(here, capsys):
    _write_csv(here / "traj.csv", _circle_rows(500))
    cli(["simulate", "--controller", "ctc", "--trajectory", "traj.csv", "--out", "r", "--no-disturbance",
         "--mismatch", "1", "--duration", "2"], capsys, 0)
    m = metrics(here / "r")
    assert m["max_platform_error_m"] < 1e-6 and m["options"]["trajectory"]["type"] == "csv"


def test_results_folder_that_cannot_be_written(here, capsys):
    (here / "afile").write_text("x")
    rc, err = cli(["simulate", "--controller", "ctc", "--out", "afile/r"], capsys)
    assert_one_line_error(rc, err, "cannot write results", "not a folder")


def test_diverging_run_keeps_samples_marked_incomplete(here, capsys):
    rc, err = cli(["simulate", "--controller", "ctc", "--Kp", "100000", "--Kd", "50000", "--out", "r"], capsys)
    assert_one_line_error(rc, err, "diverged at t = ", "marked incomplete")
    m = metrics(here / "r")
    assert m["complete"] is False and "diverged" in m["message"]
    data = np.loadtxt(here / "r" / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(data) == m["samples"] and np.all(np.isfinite(data))


def test_robot_param_reaches_the_plant_and_the_model(here, capsys):
    cli(["simulate", "--controller", "ctc", "--duration", "0.1", "--robot-param", "mP=0.5",
         "--robot-param", "damping=0.02", "--out", "r"], capsys, 0)
    o = metrics(here / "r")["options"]
    assert o["params"]["mP"] == 0.5 and o["params"]["damping"] == 0.02
    assert o["model_params"]["mP"] == pytest.approx(0.65)


# -- the generated model: stale, missing, damaged, disagreeing, no compiler ------------------------------


def test_stale_generated_code_is_refused(here, capsys, monkeypatch):
    repo = here / "repo"
    shutil.copytree(ROOT / "derive", repo / "derive", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "generated", repo / "generated")
    with open(repo / "derive" / "parameters.py", "a") as f:
        f.write("# changed\n")
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(repo / "generated"))
    assert_one_line_error(*cli(["simulate", "--controller", "ctc", "--out", "r"], capsys), "stale", "make derive")


def test_missing_generated_code_is_refused(here, capsys, monkeypatch):
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(here / "nowhere"))
    assert_one_line_error(*cli(["compare", "--out", "r"], capsys), "missing", "make derive")
    assert not (here / "r").exists()


def _generated_copy(folder):
    gen = folder / "generated"  # no derive/ beside it: trusted like an installed package
    shutil.copytree(ROOT / "generated", gen)
    return gen


def test_no_compiler_when_one_is_needed(here, capsys, monkeypatch):
    gen = _generated_copy(here)
    empty = here / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(gen))
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(here / "cache"))
    assert_one_line_error(*cli(["compare", "--out", "r"], capsys), "no C compiler")


def test_damaged_cached_library_is_rebuilt(here, capsys, monkeypatch, robot, fake_compiler):
    gen = _generated_copy(here)
    cache = seed_cache(here / "cache", robot.library)
    lib = cache / robot.library.path.name
    lib.write_bytes(b"not a shared library")
    (cache / (lib.name + ".sha256")).write_text("0" * 64 + "\n")  # a digest it does not match
    cc, log = fake_compiler(here)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(gen))
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(cache))
    cli(["simulate", "--controller", "ctc", "--duration", "0.1", "--out", "r"], capsys, 0)
    assert log.read_text() == "built\n"  # rebuilt once, not loaded
    assert lib.read_bytes() == robot.library.path.read_bytes()


def test_library_disagreeing_with_its_manifest(here, capsys, monkeypatch):
    gen = _generated_copy(here)
    man = json.loads((gen / "manifest.json").read_text())
    man["functions"]["mass_matrix"]["check"]["outputs"][0][0] *= 1.001
    (gen / "manifest.json").write_text(json.dumps(man))
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(gen))
    assert_one_line_error(*cli(["compare", "--out", "r"], capsys), "mass_matrix disagrees with its manifest")


# -- Ctrl-C in compare ------------------------------------------------------------------------------------


def _interrupt_second(monkeypatch):
    from deltactl.cli import run as run_module

    real, calls = run_module._run_one, []

    def interrupt_second(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(run_module, "_run_one", interrupt_second)


def test_ctrl_c_during_compare_keeps_finished_controllers(here, monkeypatch, capsys):
    """Interrupted in the second controller: in a new folder the first is kept whole, nothing else."""
    _interrupt_second(monkeypatch)
    rc, err = cli(["compare", "--out", "r", "--duration", "0.1"], capsys)
    assert rc == 130
    assert "interrupted during smc" in err and "kept finished results" in err and "ctc" in err
    assert sorted(p.name for p in (here / "r").iterdir()) == ["ctc"]
    assert all((here / "r" / "ctc" / f).exists() for f in ("metrics.json", "trajectory.csv", "figure.png"))
    assert no_partial_files(here)


def test_ctrl_c_during_forced_compare_leaves_previous_results(here, monkeypatch, capsys):
    cli(["compare", "--out", "r", "--duration", "0.1"], capsys, 0)
    before = {p.relative_to(here): p.read_bytes() for p in (here / "r").rglob("*") if p.is_file()}
    _interrupt_second(monkeypatch)
    rc, err = cli(["compare", "--out", "r", "--duration", "0.1", "--force", "--mismatch", "1.0",
                   "--no-disturbance"], capsys)
    assert rc == 130 and "left unchanged" in err
    after = {p.relative_to(here): p.read_bytes() for p in (here / "r").rglob("*") if p.is_file()}
    assert after == before
    assert no_partial_files(here)
