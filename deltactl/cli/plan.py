"""``deltactl plan``: a minimum-time pick-and-place cycle under the robot's limits, verified, written whole.

::

    deltactl plan [--pick X,Y,Z] [--place X,Y,Z] [--lift M] [--payload KG] [--torque-limit NM]
                  [--speed-limit RAD_S] [--jerk-limit RAD_S3] [--method {optimal,polynomial,cycloidal}]
                  [--robot {paper,industrial}] --out DIR [--force] [--report]

Every value is checked before any work; the plan is computed and verified before the folder
is staged, so a refused or failed plan writes nothing.  Errors are one line on stderr, exit
code 2 (:mod:`deltactl.cli`).
"""

import argparse
from pathlib import Path

from deltactl.cli.options import ROBOT_HELP, number, robot_preset
from deltactl.errors import InvalidInput
from deltactl.planning.task import DEFAULT_TORQUE_MARGIN

__all__ = ["COMMANDS", "add_parser", "run"]

#: The subcommands this module handles.
COMMANDS = ("plan",)


def _point(text):
    """``X,Y,Z`` (m)."""
    parts = text.split(",")
    try:
        vals = tuple(float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a point X,Y,Z: give three numbers in m, e.g. "
                                         "-0.1525,0,0.7") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} has {len(vals)} numbers: give three, X,Y,Z in m")
    return vals


def add_parser(sub):
    """Add ``plan`` to ``sub`` (the result of ``add_subparsers``)."""
    from deltactl.planning import METHODS
    p = sub.add_parser("plan", help="plan a minimum-time pick-and-place cycle under the robot's limits",
                       description="The cycle pick -> place -> pick over the lift height (default the standard "
                       "25/305/25 mm cycle), planned against the robot's torque limit with its compiled model, "
                       "verified on the compiled plant, written as DIR/trajectory.csv (1 kHz), DIR/plan.json and "
                       "DIR/figure.png.")
    a = p.add_argument
    a("--pick", type=_point, metavar="X,Y,Z", help="pick point, m (default: the standard cycle's, on the robot's "
      "working plane: -0.1525,0,0.7 for the paper's robot, -0.1525,0,1.1 for the industrial)")
    a("--place", type=_point, metavar="X,Y,Z", help="place point, m (default: the standard cycle's, 0.1525,0,z on "
      "the same working plane)")
    a("--lift", type=number, default=0.025, metavar="M", help="height the path clears at both ends, m (default "
      "0.025)")
    a("--payload", type=number, default=None, metavar="KG",
      help="mass carried by the platform, kg (default the robot's: 0 for the presets)")
    a("--torque-limit", type=number, metavar="NM", help="joint torque limit, N m (default the robot's: 400 for "
      "the industrial; an estimated 40 for the paper's robot, which has none)")
    a("--torque-margin", type=number, default=DEFAULT_TORQUE_MARGIN, metavar="F",
      help=f"fraction of the torque limit kept free for the controller's feedback, 0 <= F < 1 "
           f"(default {DEFAULT_TORQUE_MARGIN:g}: about 89 %% of the minimum-time rate on the "
           "standard cycle; 0: minimum time)")
    a("--speed-limit", type=number, metavar="RAD_S", help="joint rate limit, rad/s (default none)")
    a("--jerk-limit", type=number, metavar="RAD_S3", help="joint jerk limit, rad/s^3 (default none)")
    a("--method", choices=METHODS, default="optimal",
      help="optimal: minimum time by IPOPT on the compiled model (default); polynomial or cycloidal: the path "
           "time-scaled by that law, shortest duration by bisection")
    a("--robot", default="paper", metavar="NAME|FILE", help=ROBOT_HELP)
    a("--model", metavar="FILE", help="plan on this robot file instead (what the controllers "
      "believe, e.g. identify's robot.toml); the pick and place defaults stay --robot's")
    a("--out", required=True, metavar="DIR", help="plan folder")
    a("--force", action="store_true", help="replace a plan already in --out (only files deltactl wrote)")
    a("--report", action="store_true", help="also write --out/report.html")


def _refuse_other_kind(dest):
    """A folder holding another command's results is refused by name."""
    for marker, command in (("metrics.json", "simulate"), ("comparison.json", "compare"), ("sweep.json", "sweep")):
        if (dest / marker).exists():
            raise InvalidInput(f"{dest} holds the results of `deltactl {command}`; choose another --out")


def _summary(plan, dest, args):
    """The lines printed after a plan is written."""
    rec, task = plan.record(), plan.task
    lines = [f"plan: {plan.method}, {task.robot} robot, {task.payload:g} kg: cycle {plan.cycle_time_s:.3f} s, "
             f"{plan.picks_per_minute:.1f} picks/min -> {dest}"]
    best = plan.best_baseline
    lines.append(f"baselines: polynomial {plan.baselines['polynomial'].duration:.3f} s, cycloidal "
                 f"{plan.baselines['cycloidal'].duration:.3f} s; speed-up over {best}: "
                 f"{rec['speedup_over_best_baseline']:.2f}x")
    if plan.solver:
        s = plan.solver
        lines.append(f"IPOPT: {s['iterations']} iterations, {s['solve_time_s']:.2f} s; return leg: {s['return_leg']}")
    v = plan.verification
    rep = v["replay"]
    lines.append(f"verified: open-loop replay within {max(rep['leg_max_error_m']):.2g} m per leg, "
                 f"{rep['cycle_max_error_m']:.2g} m over the cycle; torques within "
                 f"{task.limits.torque:.4g} N m ({100 * task.torque_margin:g} % of the "
                 f"{task.params.torque_limit:g} N m limit kept free; peak "
                 f"{100 * v['margins']['torque_Nm']:.2f} % below); lift clearance kept at all "
                 f"{v['samples']} samples")
    params = [f"--robot-param payload={task.payload:g}"] if args.payload is not None else []
    if task.params.torque_limit != robot_preset(args.robot).params.torque_limit:
        params.append(f"--robot-param torque_limit={task.params.torque_limit:g}")
    model = ["--model", args.model] if args.model else []
    lines.append(" ".join(["track it: deltactl simulate --robot", args.robot, *model, *params,
                           "--trajectory",
                           str(dest / "trajectory.csv"), f"--duration {plan.cycle_time_s:.3f} --controller nnsmc"]))
    return lines


def _planned_robot(args):
    """The robot the plan is for: ``--robot``'s preset, with ``--model``'s parameters if given."""
    import dataclasses

    pre = robot_preset(args.robot)
    if args.model is None:
        return pre
    return dataclasses.replace(pre, params=robot_preset(args.model).params, file=args.model)


def run(args, stdout, stderr):
    """Carry out a parsed ``plan``; print what was written; return the exit code."""
    from deltactl.fileio import StagedFolder
    from deltactl.planning import make_task, plan_cycle
    from deltactl.planning.output import PLAN_LAYOUT, write_plan_files
    from deltactl.progress import Progress

    task = make_task(_planned_robot(args), pick=args.pick, place=args.place, lift=args.lift,
                     payload=args.payload, torque_limit=args.torque_limit,
                     speed_limit=args.speed_limit, jerk_limit=args.jerk_limit,
                     torque_margin=args.torque_margin)
    staged = StagedFolder(Path(args.out), PLAN_LAYOUT)
    _refuse_other_kind(staged.dest)
    staged.check(args.force)  # before any work: nothing of a refused plan is computed or written
    plan = plan_cycle(task, args.method, progress=Progress("plan", stderr))
    with staged:
        write_plan_files(staged.path, plan)
        staged.commit()
    for line in _summary(plan, staged.dest, args):
        print(line, file=stdout)
    if args.report:
        from deltactl.visual.report import write_report

        print(f"report: {write_report(staged.dest)}", file=stdout)
    return 0
