"""Peak memory of every command on the options that used to make it grow (``make memory``).

Each case runs ``deltactl ...`` in a fresh process and prints its peak resident set (the
``ru_maxrss`` of the waited-for child); the bound is 500 MB for every one.  A case given a
time limit is stopped there (its memory is bounded while it runs, the work itself is long):
``--h 1e-12`` over 0.3 s is 3e11 RK4 steps.  A 0.1 s delay makes CTC diverge: that case
ends with exit code 2 and the samples before the divergence kept.  Run from bench/
(``make memory``); writes into
a temporary folder and exits 1 if a case exceeds the bound or fails.
"""

import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BOUND_MB = 500
DELTACTL = [sys.executable, "-m", "deltactl"]


def peak(args, limit=None):
    """``(peak RSS MB, exit code or "stopped", wall s)`` of ``deltactl args``, a fresh process."""
    code = (
        "import resource, subprocess, sys\n"
        f"try:\n    rc = subprocess.run({DELTACTL + args!r}, timeout={limit!r}, "
        "stdout=subprocess.DEVNULL).returncode\n"
        "except subprocess.TimeoutExpired:\n    rc = 'stopped'\n"
        "print(rc, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    return int(out[-1]) / 1024, out[-2], time.perf_counter() - t0


def identify_log(tmp, rows=1_000_000):
    """A ``rows``-row log: a designed (periodic) excitation repeated, its model torques logged."""
    exc = tmp / "excitation.csv"
    subprocess.run(DELTACTL + ["excite", "--out", str(exc)], check=True, stdout=subprocess.DEVNULL)
    data = np.loadtxt(exc, delimiter=",", skiprows=1)[
        :-1
    ]  # one period (the last row is the first again)
    names = open(exc).readline().strip().split(",")
    cols = [names.index(c) for c in ("theta1", "theta2", "theta3", "u1", "u2", "u3")]
    reps = -(-rows // len(data))
    block = np.tile(data[:, cols], (reps, 1))[:rows]
    dt = data[1, 0] - data[0, 0]
    log = tmp / "log.csv"
    np.savetxt(
        log,
        np.column_stack([np.arange(rows) * dt, block]),
        delimiter=",",
        fmt="%.10g",
        header="t,theta1,theta2,theta3,u1,u2,u3",
        comments="",
    )
    return log


def cases(tmp):
    run300 = tmp / "run300"
    yield (
        "simulate ctc --duration 100 --output-rate 0.01",
        [
            "simulate",
            "--controller",
            "ctc",
            "--duration",
            "100",
            "--output-rate",
            "0.01",
            "--out",
            str(tmp / "a"),
        ],
        None,
    )
    yield (
        "simulate --mode sampled --duration 20 --output-rate 0.05",
        [
            "simulate",
            "--controller",
            "nnsmc",
            "--mode",
            "sampled",
            "--duration",
            "20",
            "--output-rate",
            "0.05",
            "--out",
            str(tmp / "b"),
        ],
        None,
    )
    yield (
        "simulate --duration 0.001 --h 1e-9 (1e6 steps per output sample)",
        [
            "simulate",
            "--controller",
            "ctc",
            "--duration",
            "0.001",
            "--h",
            "1e-9",
            "--out",
            str(tmp / "c"),
        ],
        None,
    )
    yield (
        "simulate --duration 0.3 --h 1e-12 (stopped after 120 s)",
        [
            "simulate",
            "--controller",
            "ctc",
            "--duration",
            "0.3",
            "--h",
            "1e-12",
            "--out",
            str(tmp / "d"),
        ],
        120,
    )
    yield (
        "simulate --mode sampled --control-rate 10000 --delay 1000 (diverges)",
        [
            "simulate",
            "--controller",
            "ctc",
            "--mode",
            "sampled",
            "--control-rate",
            "10000",
            "--delay",
            "1000",
            "--out",
            str(tmp / "e"),
        ],
        None,
    )
    yield (
        "simulate --duration 300 --report (the report and its 9,001-frame GIF)",
        ["simulate", "--controller", "ctc", "--duration", "300", "--report", "--out", str(run300)],
        None,
    )
    yield (
        "animate of the 300 s run (MP4, --fps 10)",
        ["animate", str(run300), "--out", str(tmp / "a300.mp4"), "--fps", "10"],
        None,
    )
    yield "report of the 300 s run (its animation made above)", ["report", str(run300)], None
    yield (
        "identify of a 1e6-row log",
        ["identify", str(identify_log(tmp)), "--out", str(tmp / "ident")],
        None,
    )


def main():
    worst, failed = 0.0, []
    with tempfile.TemporaryDirectory() as folder:
        for name, args, limit in cases(Path(folder)):
            mb, rc, wall = peak(args, limit)
            worst = max(worst, mb)
            ok = mb < BOUND_MB and rc in ("0", "stopped") or "(diverges)" in name and rc == "2"
            print(
                f"{name:66s} peak RSS {mb:6.0f} MB  exit {rc:>7s}  {wall:6.0f} s  "
                f"{'ok' if ok else 'FAIL'}",
                flush=True,
            )
            if not ok:
                failed.append(name)
    print(f"largest peak {worst:.0f} MB (bound {BOUND_MB} MB); this process {_self_mb():.0f} MB")
    return 1 if failed else 0


def _self_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


if __name__ == "__main__":
    sys.exit(main())
