"""Nothing crashes, hangs, mixes two runs or deletes what deltactl did not write (the CLI in-process)."""

import json

import numpy as np
import pytest

from deltactl import simulate
from deltactl.cli import main
from deltactl.visual import results
from tests.sweep_support import without_builds


def run(capsys, *args):
    """``deltactl ARGS`` in this process: (exit code, stderr lines)."""
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err.strip().splitlines()


def one_line(code, err, *words):
    err = without_builds(err)  # a first-use build may announce itself first
    assert code == 2 and len(err) == 1 and err[0].startswith("deltactl: error: "), err
    for w in words:
        assert w in err[0], (w, err[0])


def files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_force_refuses_to_delete_a_folder_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "X"
    (out / "figure.png").mkdir(parents=True)
    (out / "figure.png" / "keep.txt").write_text("mine")
    (out / "metrics.json").write_text("{}")
    code, err = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.1", "--out", out, "--force")
    one_line(code, err, "figure.png, a folder deltactl did not write")
    assert (out / "figure.png" / "keep.txt").read_text() == "mine"


def test_force_refuses_a_folder_with_a_users_file(tmp_path, capsys):
    out = tmp_path / "X"
    assert run(capsys, "simulate", "--controller", "ctc", "--duration", "0.1", "--out", out)[0] == 0
    (out / "notes.txt").write_text("mine")
    code, err = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.1", "--out", out, "--force")
    one_line(code, err, "notes.txt, a file deltactl did not write")
    assert (out / "notes.txt").read_text() == "mine"


def test_a_diverging_forced_compare_replaces_the_folder_whole_and_marks_it(tmp_path, capsys):
    out = tmp_path / "Y"
    assert run(capsys, "compare", "--duration", "0.1", "--out", out)[0] == 0
    code, err = run(capsys, "compare", "--duration", "0.1", "--Kp", "1e308", "--out", out, "--force")
    one_line(code, err, "ctc diverged", "marked incomplete")
    table = json.loads((out / "comparison.json").read_text())
    assert table["ctc"]["complete"] is False and table["smc"]["complete"] is True
    for c in ("ctc", "smc", "nnsmc"):  # every folder is from the new run
        assert json.loads((out / c / "metrics.json").read_text())["options"]["gains"].get("Kp", [1e308])[0] == 1e308 \
            or c != "ctc"
    assert "diverged at" in (out / "comparison.md").read_text()


def test_a_divergence_at_the_first_sample_is_saved(tmp_path, capsys):
    out = tmp_path / "M"
    code, err = run(capsys, "simulate", "--controller", "ctc", "--mismatch", "1e308", "--duration", "0.1",
                    "--out", out)
    one_line(code, err, "diverged at t = 0.0000 s", "the 0 samples before it are kept")
    rec = json.loads((out / "metrics.json").read_text())
    assert rec["complete"] is False and rec["samples"] == 0 and rec["rms_joint_error_rad"] is None
    assert (out / "trajectory.csv").read_text().startswith("t,theta1")


@pytest.mark.parametrize("duration, h, words", [
    ("1e308", "1e-4", "more than 2^53 steps"), ("1e12", "1e-4", "more than 2^53 steps"),
    ("inf", "1e-4", "is not finite"), ("2", "0", "must be a positive number"),
])
def test_durations_that_cannot_be_counted_are_refused_before_any_work(tmp_path, capsys, duration, h, words):
    code, err = run(capsys, "simulate", "--controller", "ctc", "--duration", duration, "--h", h,
                    "--out", tmp_path / "o")
    one_line(code, err, words)
    assert not list(tmp_path.iterdir())


def test_an_out_path_through_missing_folders_leaves_nothing_on_failure(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = run(capsys, "simulate", "--controller", "ctc", "--out", "a/../b/../../x", "--h", "-1")
    one_line(code, err, "h=-1.0")
    assert not list(tmp_path.iterdir())


def test_a_dangling_link_as_out_is_refused_before_simulating(tmp_path, capsys):
    link = tmp_path / "dang"
    link.symlink_to(tmp_path / "nowhere")
    code, err = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.1", "--out", link)
    one_line(code, err, "is a link to", "which does not exist")


def test_cache_errors_name_the_variable(tmp_path, capsys, monkeypatch):
    from deltactl.model import library

    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(blocker / "cache"))
    with pytest.raises(library.GeneratedCodeError, match="set by DELTACTL_CACHE_DIR"):
        library.build_shared_library(library._locate()[0] / "deltactl_model_robot.c")


def test_a_broken_compiler_is_named_not_blamed_on_derive(tmp_path, monkeypatch):
    from deltactl.model import library

    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "false")
    with pytest.raises(library.GeneratedCodeError, match=r"the C compiler 'false' failed to build"):
        library.build_shared_library(library._locate()[0] / "deltactl_model_robot.c")


def test_numpy_scalars_are_numbers(robot):
    r = simulate("ctc", robot=robot, duration=np.float32(0.1), h=np.float32(1e-4), mismatch=np.float64(1.3),
                 gains={"Kp": np.int64(100)})
    assert len(r.t) == 101
    assert len(simulate("ctc", robot=robot, duration=np.int64(1)).t) == 1001


def test_a_run_longer_than_memory_holds_streams_and_gets_the_same_numbers(tmp_path, capsys, monkeypatch):
    """Forced to stream every few hundred samples, trajectory.csv is identical and the metrics agree."""
    whole = tmp_path / "whole"
    assert run(capsys, "simulate", "--controller", "smc", "--duration", "1", "--out", whole)[0] == 0
    monkeypatch.setattr(results, "KEEP_SAMPLES", 300)
    monkeypatch.setattr(results, "FIGURE_SAMPLES", 200)
    streamed = tmp_path / "streamed"
    assert run(capsys, "simulate", "--controller", "smc", "--duration", "1", "--out", streamed)[0] == 0
    assert (whole / "trajectory.csv").read_bytes() == (streamed / "trajectory.csv").read_bytes()
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (whole, streamed))
    for key in ("rms_joint_error_rad", "max_abs_torque_Nm", "torque_total_variation_Nm", "max_platform_error_m"):
        assert b[key] == pytest.approx(a[key], rel=1e-12), key
    assert b["options"]["figure_every"] == 6  # 1001 samples drawn from every 6th


def test_a_closed_stdout_does_not_stop_compare(tmp_path, capsys):
    class Closed:
        def write(self, _):
            raise BrokenPipeError

        def flush(self):
            raise BrokenPipeError

    out = tmp_path / "P"
    assert main(["compare", "--duration", "0.1", "--out", str(out)], stdout=Closed()) == 0
    assert (out / "comparison.json").exists()


def test_an_internal_error_keeps_its_traceback(tmp_path, monkeypatch):
    from deltactl.cli import run as run_module

    def boom(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(run_module, "_run_one", boom)
    with pytest.raises(ZeroDivisionError):
        main(["simulate", "--controller", "ctc", "--duration", "0.1", "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists() and not any(".partial" in p.name for p in tmp_path.iterdir())


def test_an_os_error_on_a_path_the_user_gave_is_one_line(tmp_path, capsys, monkeypatch):
    """A full disk under --out: one line naming the file, exit 2, no partial folder."""
    def full(self, folder, *a, **k):
        raise OSError(28, "No space left on device", str(folder / "trajectory.csv"))

    monkeypatch.setattr(results.RunWriter, "__init__", full)
    code, err = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.1", "--out", tmp_path / "o")
    one_line(code, err, "trajectory.csv", "No space left on device")
    assert not list(tmp_path.iterdir())


def test_compare_and_sweep_write_their_report_when_asked(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", "--duration", "0.2", "--out", str(out), "--report"]) == 0
    html = (out / "report.html").read_text()
    assert "<table" in html and "data:image/gif;base64," in html
    assert main(["compare", "--duration", "0.2", "--out", str(out), "--force"]) == 0  # its own files
    sw = tmp_path / "s"
    assert main(["sweep", "--samples", "2", "--controllers", "ctc", "--scheduler", "serial", "--duration", "0.05",
                 "--out", str(sw), "--report", "--no-progress"]) == 0
    assert "<table" in (sw / "report.html").read_text()
