"""``deltactl simulate`` (one controller) and ``deltactl compare`` (all three), written whole or not at all."""

import time
from pathlib import Path

import numpy as np

from deltactl._version import __version__
from deltactl.cli.options import (
    GAIN_OPTIONS,
    SENSING_OPTIONS,
    robot_params,
    robot_preset,
    tracking_options,
)
from deltactl.control.controllers import CONTROLLERS, PAPER_CONTROLLERS, make_controller
from deltactl.errors import InvalidInput, SimulationDiverged
from deltactl.fileio import StagedFolder
from deltactl.jsonio import versions
from deltactl.visual.results import (
    COMPARE_LAYOUT,
    RUN_LAYOUT,
    Figures,
    RunWriter,
    write_comparison_files,
    write_run_files,
)

__all__ = ["add_commands", "run"]


def add_commands(sub):
    """Register ``simulate`` and ``compare`` on the argparse sub-parsers ``sub``."""
    from deltactl.cli.options import add_run_options

    s = sub.add_parser("simulate", help="simulate one controller")
    s.add_argument("--controller", required=True, choices=tuple(CONTROLLERS))
    s.add_argument("--out", default="results", help="results folder (default results)")
    add_run_options(s)
    c = sub.add_parser("compare", help="simulate the controllers and compare them (the paper's three by default)")
    c.add_argument("--out", default="results", help="results folder (default results)")
    c.add_argument("--controllers", default=",".join(PAPER_CONTROLLERS), metavar="NAMES",
                   help=f"comma-separated, from {', '.join(CONTROLLERS)} (default {','.join(PAPER_CONTROLLERS)})")
    add_run_options(c)


def _names(text):
    """The controllers of ``compare --controllers`` (one-line error for an unknown or repeated one)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    for n in names:
        if n not in CONTROLLERS:
            raise InvalidInput(f"--controllers: unknown controller {n!r}; choose from {', '.join(CONTROLLERS)}")
    if not names or len(set(names)) != len(names):
        raise InvalidInput(f"--controllers {text!r}: give distinct names separated by commas, e.g. ctc,smc,nnsmc")
    return names


def _gains(args, controller, base):
    """The controller's gains: the preset's ``base``, then the command line's (another controller's is refused)."""
    kw = dict(base)
    for opt, (owners, field) in GAIN_OPTIONS.items():
        v = getattr(args, opt)
        if v is None:
            continue
        if controller in owners:
            kw[field] = v
        elif args.command == "simulate":
            raise InvalidInput(f"--{opt.replace('_', '-')} applies to {'/'.join(owners)}, not {controller}")
    if controller == "smc":
        kw.update(switching=args.switching, arctan_c=args.arctan_c)
    if controller == "nnsmc":
        kw["form"] = args.nn_form
    return kw


def _sensing(args, pre, mode):
    """The preset's sensing with the command line's changes; ideal in continuous mode."""
    import dataclasses

    from deltactl.control.sensing import Sensing

    given = {field: getattr(args, opt) for opt, field in SENSING_OPTIONS.items() if getattr(args, opt) is not None}
    if mode != "sampled":
        # --control-rate is the sampled mode's too: given (zero included), it is refused here
        named = [*given] + (["control_rate"] if args.control_rate is not None else [])
        if named:
            raise InvalidInput(f"--{named[0].replace('_', '-')} applies to the sampled mode; "
                               "add --mode sampled")
        return Sensing()
    return dataclasses.replace(pre.sensing, **given)


def _tracking(args, mode, sensing):
    """The tracking options of the command line, checked against the mode and the sensing."""
    tracking, given = tracking_options(args)
    if mode != "sampled" and given:
        raise InvalidInput(f"--{given[0].replace('_', '-')} applies to the sampled mode; "
                           "add --mode sampled")
    if args.observer_accel is not None and not tracking.observer:
        raise InvalidInput("--observer-accel sets the observer's gain: add --velocity-estimate observer")
    if tracking.observer and not sensing.measured:
        raise InvalidInput("--velocity-estimate observer estimates the rates from measured angles: "
                           "give the robot an encoder or angle noise (--encoder-counts, --noise)")
    return tracking


def _setup(args, names):
    """Validate every option, then build the robot, the horizon, the controllers and the run's conditions."""
    from deltactl.model.delta import Delta
    from deltactl.simulation.horizon import Horizon
    pre = robot_preset(args.robot)
    ctrls = {n: make_controller(n, _gains(args, n, pre.gains.get(n, {}))) for n in names}
    params = robot_params(args.robot_param, base=pre.params)
    model = controllers_model(args, pre, params)
    traj = pre.trajectory
    if args.trajectory:
        from deltactl.simulation.trajectory_csv import CsvTrajectory

        traj = CsvTrajectory(args.trajectory)
    mode = args.mode or pre.mode
    sensing = _sensing(args, pre, mode)
    robot = Delta(params)
    rate = pre.control_rate if args.control_rate is None else args.control_rate  # 0 is a value
    horizon = Horizon(robot, duration=args.duration, trajectory=traj, h=args.h, mode=mode,
                control_rate=rate, output_rate=args.output_rate)
    scale = pre.disturbance_scale if args.disturbance_scale is None else args.disturbance_scale
    dist = 0.0 if args.no_disturbance else scale
    return horizon, ctrls, model, dist, sensing


def controllers_model(args, pre, params):
    """The controllers' model: ``--model``'s robot file, or the preset's model of ``params`` x
    ``--mismatch``.


    Leaves ``args.mismatch`` as recorded: the factor used, or None with ``--model``.
    """
    if args.model is None:
        args.mismatch = 1.3 if args.mismatch is None else args.mismatch
        return pre.model_params(params, args.mismatch)
    if args.mismatch is not None:
        raise InvalidInput("--model gives the controllers' model: leave out --mismatch")
    return robot_preset(args.model).params


def provenance(robot):
    """What every ``metrics.json`` records of the code that made it."""
    man = robot.library.manifest
    return {"deltactl_version": __version__, "source_hash": man["source_hash"],
            "casadi_version": man["casadi_version"], "c_sha256": robot.library.c_sha256,
            "versions": versions()}


def _run_one(horizon, ctrl, model, dist, folder, prov, mismatch, sensing=None, figures=None,
             model_file=None, tracking=None):
    """Run one controller into ``folder`` (streamed; its figure by ``figures``); return its result."""
    from deltactl.simulation.runner import checkpoints, run_horizon

    folder.mkdir(exist_ok=True)
    params = horizon.robot.params
    writer = RunWriter(folder, horizon.n_out + 1, params.torque_limit,
                       commanded=np.isfinite(params.torque_limit)
                       or bool(sensing and sensing.delay), checkpoints=checkpoints(horizon))
    try:
        res = run_horizon(horizon, ctrl, model, disturbance=dist, sink=writer, sensing=sensing,
                          tracking=tracking)
    finally:
        writer.close()
    res.options["mismatch"] = mismatch
    if mismatch is None:
        res.options["model"] = model_file
    write_run_files(folder, res, prov, figures)
    return res


class _Printer:
    """Progress lines on stdout; a closed pipe (``| head``) silences them without stopping the work."""

    def __init__(self, out):
        self.out, self.closed = out, False

    def __call__(self, text):
        if self.closed:
            return
        try:
            print(text, file=self.out, flush=True)
        except BrokenPipeError:
            self.closed = True


def _line(name, res, dest):
    m = res.metrics
    if not res.complete:
        return f"{name:6s} {res.message} -> {dest} (marked incomplete)"
    return (f"{name:6s} rms joint error {m['rms_joint_error_rad']:.3e} rad, max |u| {m['max_abs_torque_Nm']:.2f} N m, "
            f"torque TV {m['torque_total_variation_Nm']:.4g} N m, sim {m['wall_time_s']:.3f} s -> {dest}")


def run(args, stdout, stderr):
    """Run ``simulate`` or ``compare`` with the parsed ``args``; return the exit code."""
    names = [args.controller] if args.command == "simulate" else _names(args.controllers)
    compare = args.command == "compare"
    staged = StagedFolder(Path(args.out), COMPARE_LAYOUT if compare else RUN_LAYOUT)
    _refuse_other_kind(staged.dest, compare)
    staged.check(args.force)  # before any work: nothing of a refused run is computed or written
    horizon, ctrls, model, dist, sensing = _setup(args, names)
    tracking = _tracking(args, horizon.mode, sensing)
    prov, say = provenance(horizon.robot), _Printer(stdout)
    results, current, t0 = {}, None, time.perf_counter()
    # compare draws its four figures in two worker processes while the runs go on
    with staged, Figures(workers=2 if compare else 0) as figures:
        try:
            for name in names:
                current = name
                folder = staged.path / name if compare else staged.path
                results[name] = res = _run_one(horizon, ctrls[name], model, dist, folder, prov, args.mismatch,
                                               sensing, figures, args.model, tracking)
                say(_line(name, res, staged.dest / name if compare else staged.dest))
            if compare:
                current = "the comparison files"
                write_comparison_files(staged.path, results, prov, figures)
            current = "the figures"
            figures.wait()
        except KeyboardInterrupt:
            figures.close()
            _interrupted(staged, results, current, compare, stderr)
            raise
        staged.commit()
    if compare:
        say(f"comparison: {staged.dest / 'comparison.md'}, {staged.dest / 'comparison.png'} "
            f"({time.perf_counter() - t0:.2f} s)")
    if args.report:
        from deltactl.visual.report import write_report

        say(f"report: {write_report(staged.dest)}")
    bad = [n for n, r in results.items() if not r.complete]
    if bad:
        raise SimulationDiverged(f"{', '.join(bad)} diverged ({results[bad[0]].message}); results in "
                                 f"{staged.dest} (marked incomplete)", results[bad[0]])
    return 0


def _refuse_other_kind(dest, compare):
    """A folder holding the other command's results is refused by name (not file by file)."""
    if not dest.is_dir():
        return
    if (dest / "plan.json").exists():
        raise InvalidInput(f"{dest} holds the results of `deltactl plan`; choose another --out")
    if compare and (dest / "metrics.json").exists():
        raise InvalidInput(f"{dest} holds the results of `deltactl simulate`; compare writes one folder per "
                           "controller there: choose another --out")
    runs = any((c / "metrics.json").exists() for c in dest.iterdir() if c.is_dir())
    if not compare and ((dest / "comparison.json").exists() or runs):
        raise InvalidInput(f"{dest} holds the results of `deltactl compare`; choose another --out")


def _interrupted(staged, results, current, compare, stderr):
    """Ctrl-C: keep previous results untouched; in a new folder keep the finished controllers."""
    if staged.dest.exists() or not results or not compare:
        what = "left unchanged" if staged.dest.exists() else "not written"
        print(f"deltactl: interrupted during {current}; {staged.dest} {what}", file=stderr)
        return
    keep = [n for n in results]
    for entry in staged.path.iterdir():
        if entry.name not in keep:
            import shutil

            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    staged.commit()
    print(f"deltactl: interrupted during {current}; kept finished results in {staged.dest}: "
          f"{', '.join(keep)} (no comparison written)", file=stderr)
