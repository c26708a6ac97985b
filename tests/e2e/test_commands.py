"""The installed command as a user runs it, in subprocesses: ``python -m deltactl`` and the ``deltactl``
console script write the same files, bit for bit; Ctrl-C on a long run leaves nothing behind."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests import ROOT

#: The console script installed beside this interpreter (``pip install -e .`` in the venv).
CONSOLE = Path(sys.executable).with_name("deltactl")


def run(cmd, cwd, check=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    if check is not None:
        assert proc.returncode == check, proc.stderr
    return proc


def no_partial_files(d):
    return not any(".partial-" in p.name for p in Path(d).rglob("*"))


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """The paper's study (`compare`, its defaults) by ``python -m deltactl`` into a/, by ``deltactl`` into b/."""
    assert CONSOLE.is_file(), f"no console script {CONSOLE}: install the package (make test does)"
    base = tmp_path_factory.mktemp("compare")
    t0 = time.perf_counter()
    run([sys.executable, "-m", "deltactl", "compare", "--out", "a"], cwd=base, check=0)
    elapsed = time.perf_counter() - t0
    run([str(CONSOLE), "compare", "--out", "b"], cwd=base, check=0)
    return base, elapsed


def test_compare_writes_every_file(compared):
    base, _ = compared
    a = base / "a"
    for f in ("comparison.json", "comparison.md", "comparison.png"):
        assert (a / f).stat().st_size > 0
    for c in ("ctc", "smc", "nnsmc"):
        for f in ("metrics.json", "trajectory.csv", "figure.png"):
            assert (a / c / f).stat().st_size > 0
    table = json.loads((a / "comparison.json").read_text())
    assert list(table) == ["ctc", "smc", "nnsmc"]
    for c, entry in table.items():
        m = json.loads((a / c / "metrics.json").read_text())
        assert entry["rms_joint_error_rad"] == m["rms_joint_error_rad"]
        assert m["complete"] is True
        assert m["options"]["controller"] == c and m["options"]["mismatch"] == 1.3
        assert len(m["source_hash"]) == 64 and m["deltactl_version"]
    assert table["ctc"]["rms_joint_error_rad"] > table["smc"]["rms_joint_error_rad"]
    md = (a / "comparison.md").read_text()
    assert "rms_joint_error_rad" in md and "NN-SMC" in md
    assert no_partial_files(base)


def test_compare_is_bitwise_reproducible(compared):
    base, _ = compared
    for c in ("ctc", "smc", "nnsmc"):
        a, b = base / "a" / c, base / "b" / c
        assert (a / "trajectory.csv").read_bytes() == (b / "trajectory.csv").read_bytes()
        ma, mb = (json.loads((x / "metrics.json").read_text()) for x in (a, b))
        ma.pop("wall_time_s")
        mb.pop("wall_time_s")
        assert ma == mb


def test_console_script_reports_errors_in_one_line(tmp_path):
    proc = run([str(CONSOLE), "simulate", "--controller", "ctc", "--Kp", "-5", "--out", "r"], cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("deltactl: error: ") and "Kp" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_ctrl_c_during_a_long_simulation(tmp_path):
    """SIGINT while the loop runs (a 60-s run cannot finish first): exit 130, one line, nothing written."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # the child starts with SIGINT's default action even if this process ignores it (a background
    # job of a script): Python then turns SIGINT into KeyboardInterrupt, as in a terminal
    proc = subprocess.Popen([sys.executable, "-m", "deltactl", "simulate", "--controller", "ctc", "--duration",
                             "60", "--out", "r"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 60
        while not any(p.name.startswith(".r.partial-") for p in tmp_path.iterdir()):  # the run has started
            assert proc.poll() is None and time.time() < deadline, proc.stderr.read() if proc.poll() else ""
            time.sleep(0.01)
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()
    assert no_partial_files(tmp_path) and not list(tmp_path.iterdir())
