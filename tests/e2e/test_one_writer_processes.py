"""Two ``deltactl`` processes on one folder, and signals: the installed command as a user runs it.

- a second writer of a folder (``compare``, ``sweep``) is refused with exit code 2 in one
  line naming the first's pid and command, and the first's results are whole;
- SIGTERM (or SIGHUP) mid-run exits with 128 + the signal after removing what was staged:
  no hidden ``.NAME.partial-*`` folder, no lock file, the previous results untouched;
- a grown sweep stopped by SIGTERM leaves a summary that says it is partial.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

COMMAND = [sys.executable, "-m", "deltactl"]


def start(args, cwd):
    return subprocess.Popen(
        COMMAND + [str(a) for a in args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(condition, proc, timeout=90.0):
    """Poll ``condition()`` until true; fail if ``proc`` ends first or the time runs out."""
    t_end = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the process ended first ({proc.returncode}): {proc.communicate()}")
        assert time.monotonic() < t_end, "timed out"
        time.sleep(0.02)


def staged(folder, name):
    return [p for p in Path(folder).iterdir() if p.name.startswith(f".{name}.partial-")]


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--duration", "1.5", "--controllers", "ctc,smc"],
        [
            "sweep",
            "--samples",
            "4",
            "--scheduler",
            "serial",
            "--duration",
            "0.3",
            "--controllers",
            "ctc",
            "--no-progress",
        ],
    ],
)
def test_a_second_writer_is_refused_and_the_first_completes(tmp_path, command, robot):
    first = start(command + ["--out", "X"], tmp_path)
    # the first is writing: its staged folder (compare) or its samples (sweep) are there
    wait_for(lambda: staged(tmp_path, "X") or (tmp_path / "X" / "samples.csv").exists(), first)
    second = start(command + ["--out", "X"], tmp_path)
    out, err = second.communicate(timeout=120)
    assert second.returncode == 2, err
    lines = err.strip().splitlines()
    assert (
        len(lines) == 1 and f"pid {first.pid}" in lines[0] and f"deltactl {command[0]}" in lines[0]
    ), err
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    if command[0] == "sweep":
        rows = (tmp_path / "X" / "samples.csv").read_text().strip().split("\n")[1:]
        assert len(rows) == 4 and len({r.split(",")[0] for r in rows}) == 4  # each sample once
    else:
        assert (tmp_path / "X" / "comparison.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X"]  # the lock file is gone too


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_mid_run_leaves_no_staged_folder(tmp_path, signum, robot):
    proc = start(["compare", "--duration", "30", "--controllers", "ctc", "--out", "R"], tmp_path)
    wait_for(lambda: staged(tmp_path, "R") and (staged(tmp_path, "R")[0] / "ctc").exists(), proc)
    time.sleep(0.5)  # inside the run
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and "interrupted" in err
    assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())


def test_sigterm_keeps_the_previous_results_whole(tmp_path, robot):
    first = start(
        ["simulate", "--controller", "ctc", "--duration", "0.05", "--out", "R"], tmp_path
    )
    assert first.wait(timeout=120) == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "R").iterdir()}
    proc = start(
        ["simulate", "--controller", "ctc", "--duration", "30", "--out", "R", "--force"], tmp_path
    )
    wait_for(lambda: staged(tmp_path, "R"), proc)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 143
    assert {p.name: p.read_bytes() for p in (tmp_path / "R").iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]


def test_a_grown_sweep_stopped_by_sigterm_says_its_summary_is_partial(tmp_path, robot):
    args = [
        "sweep",
        "--scheduler",
        "serial",
        "--duration",
        "0.05",
        "--h",
        "1e-3",
        "--controllers",
        "ctc",
        "--batch-size",
        "1",
        "--no-progress",
        "--out",
        "S",
    ]
    small = start(args + ["--samples", "3"], tmp_path)
    assert small.wait(timeout=120) == 0, small.communicate()
    grown = start(args + ["--samples", "100000"], tmp_path)
    csv = tmp_path / "S" / "samples.csv"
    wait_for(lambda: csv.read_text().count("\n") > 8, grown)
    grown.send_signal(signal.SIGTERM)
    out, err = grown.communicate(timeout=60)
    assert grown.returncode == 143, err
    rows = csv.read_text().count("\n") - 1
    summary = (tmp_path / "S" / "summary.md").read_text()
    assert "Partial" in summary and "3 samples x 1" not in summary, summary
    report = subprocess.run(
        COMMAND + ["report", "S"], cwd=tmp_path, capture_output=True, text=True
    )
    assert report.returncode == 0, report.stderr
    page = (tmp_path / "S" / "report.html").read_text()
    assert "Partial" in page and rows > 3
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]
