"""One writer per output, and what a failure leaves behind: the lock of ``deltactl.fileio``,
links as ``--out``, ``--force`` on another command's files, temporary names in messages.

Two processes of the command line on one folder, and signals, are in
``tests/e2e/test_one_writer_processes.py``.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from deltactl.cli import WRITES, _parser, public_name
from deltactl.errors import FolderBusy, InvalidInput
from deltactl.fileio import StagedFolder, lock_file, writer_lock
from tests import ROOT
from tests.unit.test_cli import assert_one_line_error, cli, no_partial_files

HOLDER = textwrap.dedent("""
    import sys, time
    from deltactl.fileio import writer_lock
    with writer_lock(sys.argv[1], "deltactl compare --out X"):
        print("held", flush=True)
        time.sleep(60)
""")


@pytest.fixture
def holder(tmp_path):
    """``holder(path)``: a process holding the writer lock of ``path`` (killed at the end)."""
    procs = []

    def start(path):
        p = subprocess.Popen(
            [sys.executable, "-c", HOLDER, str(path)], stdout=subprocess.PIPE, text=True
        )
        procs.append(p)
        assert p.stdout.readline().strip() == "held"
        return p

    yield start
    for p in procs:
        p.kill()
        p.wait()


def test_a_second_writer_is_refused_naming_the_first(tmp_path, holder):
    dest = tmp_path / "out"
    p = holder(dest)
    with pytest.raises(FolderBusy) as exc:
        with writer_lock(dest, "deltactl sweep"):
            pass
    msg = str(exc.value)
    assert f"pid {p.pid}" in msg and "`deltactl compare --out X`" in msg and str(dest) in msg
    assert "\n" not in msg


def test_the_lock_of_a_killed_owner_is_taken_over_and_removed(tmp_path, holder):
    dest = tmp_path / "out"
    p = holder(dest)
    p.kill()  # SIGKILL: no cleanup runs, the lock file stays with its dead pid
    p.wait()
    assert lock_file(dest).read_text().split("\n")[0] == str(p.pid)
    with writer_lock(dest, "deltactl compare"):
        assert lock_file(dest).read_text().split("\n")[0] == str(os.getpid())
    assert not lock_file(dest).exists()


def test_the_lock_is_reentrant_in_one_process_and_leaves_nothing(tmp_path):
    dest = tmp_path / "out"
    with writer_lock(dest, "deltactl compare"):
        with writer_lock(dest, "deltactl report"):  # compare --report
            assert lock_file(dest).exists()
        assert lock_file(dest).exists()
    assert list(tmp_path.iterdir()) == []


def test_a_link_shares_its_targets_lock(tmp_path, holder):
    target = tmp_path / "target"
    target.mkdir()
    (tmp_path / "link").symlink_to(target)
    holder(target)
    with pytest.raises(FolderBusy):
        with writer_lock(tmp_path / "link"):
            pass


def test_every_command_that_writes_holds_the_lock():
    """A new subcommand must say what it writes (and so be locked), or this fails."""
    sub = next(a for a in _parser()._actions if a.dest == "command")
    assert set(sub.choices) == set(WRITES)


def test_the_command_line_refuses_a_locked_out(tmp_path, holder, capsys):
    dest = tmp_path / "r"
    p = holder(dest)
    for argv in (
        ["simulate", "--controller", "ctc", "--duration", "0.01"],
        ["compare", "--duration", "0.01"],
        ["sweep", "--samples", "1", "--scheduler", "serial"],
        ["excite"],
        ["export-mjcf"],
        ["plan"],
        ["identify", tmp_path / "log.csv"],
    ):
        rc, err = cli(argv + ["--out", dest], capsys)
        assert_one_line_error(rc, err, f"pid {p.pid}", "deltactl compare")
    assert not dest.exists()
    for argv in (["animate", dest], ["report", dest]):
        rc, err = cli(argv, capsys)
        assert_one_line_error(rc, err, f"pid {p.pid}")


def test_a_link_as_out_is_followed_and_kept(tmp_path, capsys):
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    args = ["simulate", "--controller", "ctc", "--duration", "0.02", "--out", link]
    cli(args, capsys, code=0)
    cli(args + ["--force"], capsys, code=0)  # the exchange with existing results
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert (target / "metrics.json").is_file() and (target / "trajectory.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"] and no_partial_files(
        tmp_path
    )


def test_force_replaces_only_a_file_of_the_same_command(tmp_path, capsys):
    run = tmp_path / "run"
    cli(["simulate", "--controller", "ctc", "--duration", "0.02", "--out", run], capsys, code=0)
    before = (run / "trajectory.csv").read_bytes()
    rc, err = cli(
        ["excite", "--out", run / "trajectory.csv", "--force", "--max-iter", "1"], capsys
    )
    assert_one_line_error(rc, err, "results folder", "metrics.json")
    assert (run / "trajectory.csv").read_bytes() == before
    mine = tmp_path / "mine.csv"
    mine.write_text("t,x,y,z\n0,0,0,0.7\n1,0,0,0.7\n")
    rc, err = cli(["excite", "--out", mine, "--force", "--max-iter", "1"], capsys)
    assert_one_line_error(rc, err, "not a file of `deltactl excite`")
    xml = tmp_path / "model.xml"
    xml.write_text("<mujoco/>\n")
    rc, err = cli(["export-mjcf", "--out", xml, "--force"], capsys)
    assert_one_line_error(rc, err, "not a file of `deltactl export-mjcf`")
    assert xml.read_text() == "<mujoco/>\n"
    xml.unlink()
    cli(["export-mjcf", "--out", xml], capsys, code=0)
    cli(["export-mjcf", "--out", xml, "--force"], capsys, code=0)  # its own file


def test_another_commands_folder_is_named_not_called_foreign(tmp_path):
    """An animated run (animation.gif) given to identify --force: the run is named, not a file."""
    from deltactl.identification.output import IDENTIFY_LAYOUT

    (tmp_path / "metrics.json").write_text("{}")
    (tmp_path / "figure.png").write_bytes(b"")
    (tmp_path / "animation.gif").write_bytes(b"")
    with pytest.raises(InvalidInput, match="holds the results of `deltactl simulate`"):
        StagedFolder(tmp_path, IDENTIFY_LAYOUT).check(force=True)


def test_messages_name_the_destination_not_the_temporary_names(tmp_path, capsys):
    assert public_name("/a/.r.partial-x1y2/ctc/figure.png") == "/a/r/ctc/figure.png"
    assert public_name("/a/.metrics.json.k2_8a.partial") == "/a/metrics.json"
    assert public_name("/a/.animation.gif.8kx.partial.gif") == "/a/animation.gif"
    assert public_name("/a/.r.old-abc/results") == "/a/r/results"
    assert public_name("/a/b.csv") == "/a/b.csv"
    rc, err = cli(
        ["simulate", "--controller", "ctc", "--duration", "0.01", "--out", "/proc/e7"], capsys
    )
    assert_one_line_error(rc, err, "/proc/e7")
    assert "partial" not in err


def test_a_failed_cache_build_leaves_no_temporary_file(
    tmp_path, fake_compiler, monkeypatch, robot
):
    from deltactl.model import build, library

    cc, _ = fake_compiler(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    real = os.replace

    def failing(a, b):
        if str(b).endswith(".so"):
            raise OSError(28, "No space left on device", str(b))
        return real(a, b)

    monkeypatch.setattr(build.os, "replace", failing)
    cache = tmp_path / "cache"
    with pytest.raises(Exception, match="No space left"):
        library.build_shared_library(ROOT / "generated" / "deltactl_model_robot.c", cache)
    # the unit's object, compiled and verified, stays cached; nothing half-written does
    left = sorted(p.name for p in cache.iterdir())
    assert not [n for n in left if n.startswith("tmp") or n.endswith(".so")], left
    objects = [p for p in cache.iterdir() if p.suffix == ".o"]
    assert all(build.verified(o) for o in objects) and len(left) == 2 * len(objects), left


def test_report_marks_a_summary_of_other_rows_partial(tmp_path, capsys):
    out = tmp_path / "s"
    cli(
        [
            "sweep",
            "--samples",
            "2",
            "--scheduler",
            "serial",
            "--duration",
            "0.02",
            "--h",
            "1e-3",
            "--controllers",
            "ctc",
            "--out",
            out,
            "--no-progress",
        ],
        capsys,
        code=0,
    )
    summary = (out / "summary.md").read_text()
    assert "Computed from 2 rows of samples.csv" in summary
    cli(["report", out], capsys, code=0)
    assert "Partial" not in (out / "report.html").read_text()
    with open(out / "samples.csv", "a") as f:  # rows a later, stopped run appended
        f.write((out / "samples.csv").read_text().split("\n")[1] + "\n")
    time.sleep(0.01)
    cli(["report", out], capsys, code=0)
    page = (out / "report.html").read_text()
    assert "Partial</strong>: summary.md describes 2 rows, samples.csv holds 3" in page


def _swallowing_command(then):
    """A command whose SIGTERM exception is lost in "C code" (as CasADi may), then ``then()``."""

    def dispatch(args, stdout, stderr):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        except BaseException:  # noqa: B036 - what C code does to the exception
            pass
        return then()

    return dispatch


def test_a_signal_whose_exception_is_lost_still_stops_the_command(tmp_path, monkeypatch, capsys):
    from deltactl import cli as cli_module
    from deltactl.errors import Terminated

    def loop():
        for _ in range(100):
            Terminated.check()  # a long loop's check
            time.sleep(0.01)
        return 0

    monkeypatch.setattr(cli_module, "_dispatch", _swallowing_command(loop))
    assert cli_module.main(["report", str(tmp_path)]) == 143

    def converted():
        raise SystemError("DM.__array__ returned a result with an exception set")

    monkeypatch.setattr(cli_module, "_dispatch", _swallowing_command(converted))
    assert cli_module.main(["report", str(tmp_path)]) == 143
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["deltactl: interrupted by a signal; nothing half-written is left"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    # the signal stopped that command, not what the process runs next (a sweep, another main)
    assert Terminated.received is None
    Terminated.check()
