"""``deltactl sweep``: its options (:func:`add_command`) and the command (:func:`run`); the work is
in :mod:`deltactl.sweep`."""

import contextlib
import logging
import math
import sys
from pathlib import Path

from deltactl.cli.options import integer, number

__all__ = ["add_command", "run"]


def add_command(sub):
    """Register ``sweep`` and its options on the argparse sub-parsers ``sub``."""
    from deltactl.sweep import DEFAULT_BATCH_SIZE, DEFAULT_TIMEOUTS

    parser = sub.add_parser("sweep", help="Monte-Carlo robustness sweep over model errors and disturbances")
    t = DEFAULT_TIMEOUTS
    a = parser.add_argument
    a("--samples", type=integer, default=1000, help="number of samples (default 1000)")
    a("--controllers", default="ctc,smc,nnsmc", help="comma-separated (default ctc,smc,nnsmc)")
    a("--mass-mismatch", default="0.7:1.3", metavar="LO:HI",
      help="range of each model factor of m1, m2, mP, I1, I2 (default 0.7:1.3)")
    a("--model", metavar="FILE", help="the controllers' model as a robot file, fixed for every "
      "sample; the --mass-mismatch factors then multiply the robot's masses and inertias instead")
    a("--disturbance-scale", default="0:2", metavar="LO:HI",
      help="range of the scale of [sin 20t, cos 20t, sin 20t] N m (default 0:2)")
    a("--payload", default="0:0.5", metavar="LO:HI",
      help="range of the extra platform mass, kg, unknown to the controllers (default 0:0.5)")
    a("--coulomb-friction", default="0:0", metavar="LO:HI",
      help="range of the robot's Coulomb friction, N m, unknown to the controllers (default none)")
    a("--rotor-inertia", default="0:0", metavar="LO:HI",
      help="range of the robot's rotor inertia, kg m^2, unknown to the controllers (default none)")
    a("--noise", default="0:0", metavar="LO:HI", help="range of the angle noise, rad (sampled mode; default none)")
    a("--mode", choices=("continuous", "sampled"), default="continuous",
      help="control law inside the ODE (default) or zero-order hold at --control-rate")
    a("--control-rate", type=number, default=None,
      help="sampled-mode control rate, Hz (default 1000)")
    a("--seed", type=integer, default=0, help="seed of every draw (default 0)")
    a("--scheduler", default=None, metavar="ADDRESS",
      help="Dask scheduler address (tcp://host:8786), 'serial' (in-process) or 'local' "
           "(default: a LocalCluster, one worker process per core)")
    a("--scheduler-timeout", type=number, default=None, metavar="S",
      help=f"bound on each wait for the scheduler: connecting, its answer, a worker (default "
           f"{t.connect:g}, {t.handshake:g} and {t.workers:g} s)")
    a("--workers", type=integer, default=None, help="LocalCluster worker processes (default: one per core)")
    a("--batch-size", type=integer, default=None,
      help=f"samples per batch (default: up to {DEFAULT_BATCH_SIZE})")
    a("--duration", type=number, default=2.0, help="simulated time of each run, s (default 2)")
    a("--h", type=number, default=1e-4, help="RK4 step, s (default 1e-4)")
    a("--out", default="sweep", help="results folder (default sweep); rerun to resume")
    a("--no-progress", action="store_true", help="no progress bar")
    a("--report", action="store_true", help="also write --out/report.html (one self-contained page)")


def _report(s, out):
    """Print the sweep's outcome: samples done, and per controller its RMS joint error, wins and divergences."""
    from deltactl.sweep.summary import cell, label

    print(f"{s['done']} samples ({s['new']} run now, {s['elapsed_s']:.1f} s) -> {s['out']}", file=out)
    for name, e in s["controllers"].items():
        m = e["metrics"].get("rms_joint_error_rad")
        if m is None:
            continue
        rad = [cell(m[k]) + (" rad" if math.isfinite(m[k]) else "") for k in ("median", "p95", "worst")]
        print(f"{label(name):8s} rms joint error median {rad[0]}, 95 % {rad[1]}, worst {rad[2]}; "
              f"wins {e['win_fraction']:.1%}; diverged {e['diverged']}", file=out)


@contextlib.contextmanager
def _quiet_dask(used):
    """Dask's own log lines off while the command runs: its errors reach the user as one line of ours."""
    if used:
        import distributed  # noqa: F401 - configures its loggers on import: do that first, then quiet them
    names = ["distributed"] + [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
    levels = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for n, level in levels.items():
            logging.getLogger(n).setLevel(level)


def run(args, stdout=None, stderr=None):
    """Run ``deltactl sweep`` with the parsed ``args``; print a short summary; return the exit code.

    On Ctrl-C the finished batches are kept and the interruption propagates.
    """
    from deltactl.sweep import parse_range, run_sweep

    stdout, stderr = stdout or sys.stdout, stderr or sys.stderr
    if args.control_rate is not None and args.mode != "sampled":
        from deltactl.errors import InvalidInput

        raise InvalidInput("--control-rate applies to the sampled mode; add --mode sampled")
    control_rate = 1000.0 if args.control_rate is None else args.control_rate
    model = None
    if args.model is not None:
        from deltactl.cli.options import robot_preset

        model = robot_preset(args.model).params
    try:
        ranges = dict(
            mass_mismatch=parse_range(args.mass_mismatch, "--mass-mismatch", 0.0, strict=True),
            disturbance_scale=parse_range(args.disturbance_scale, "--disturbance-scale", 0.0),
            payload=parse_range(args.payload, "--payload", 0.0),
            coulomb_friction=parse_range(args.coulomb_friction, "--coulomb-friction", 0.0),
            rotor_inertia=parse_range(args.rotor_inertia, "--rotor-inertia", 0.0),
            noise=parse_range(args.noise, "--noise", 0.0),
        )
        with _quiet_dask(used=str(args.scheduler).strip() != "serial"):
            s = run_sweep(args.out, samples=args.samples, controllers=args.controllers, seed=args.seed,
                          scheduler=args.scheduler, duration=args.duration, h=args.h,
                          batch_size=args.batch_size, workers=args.workers,
                          timeouts=args.scheduler_timeout, progress=not args.no_progress, mode=args.mode,
                          control_rate=control_rate, model=model, **ranges)
    except KeyboardInterrupt:
        print(f"deltactl: interrupted; finished batches are kept in {Path(args.out) / 'samples.csv'}; "
              "rerun the same command to resume", file=stderr)
        raise
    _report(s, stdout)
    if args.report:
        from deltactl.visual.report import write_report

        print(f"report: {write_report(args.out)}", file=stdout)
    return 0
