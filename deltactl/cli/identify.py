"""``deltactl excite`` and ``deltactl identify``: an excitation trajectory, and a robot's base parameters from a log.

::

    deltactl excite   --out traj.csv [--period S] [--harmonics K] [--robot paper|industrial]
                      [--robot-param NAME=VALUE] [--speed-limit RAD_S] [--torque-limit NM] [--seed N]
                      [--max-iter N] [--force]
    deltactl identify LOG.csv [--validate LOG2.csv] [--out DIR] [--cutoff HZ] [--torques {held,sampled}]
                      [--robot paper|industrial] [--robot-param NAME=VALUE] [--force]

:func:`add_parsers` registers them and :func:`run` carries them out; errors are
:class:`~deltactl.errors.InvalidInput` (one line on stderr, exit code 2, nothing written).
The work is in :mod:`deltactl.identification`.
"""

import os
from pathlib import Path

from deltactl.cli.options import integer, number

__all__ = ["COMMANDS", "add_parsers", "run"]

#: The subcommands this module handles.
COMMANDS = ("excite", "identify")


#: Files of results folders an excitation must not replace (nor be written beside, by their name).
_RESULT_FILES = ("trajectory.csv", "samples.csv", "figure.png")


def _robot_options(p, what):
    p.add_argument("--robot", default="paper", metavar="NAME|FILE",
                   help=f"the robot whose {what}: a preset (paper, default; industrial: the "
                        "Autonox24 RL5 Delta) or a robot file (TOML; deltactl robot show)")
    p.add_argument("--robot-param", action="append", default=[], metavar="NAME=VALUE",
                   help="change one of the robot's parameters (repeatable)")
    p.add_argument("--force", action="store_true", help="replace an existing output")


def add_parsers(sub):
    """Add ``excite`` and ``identify`` to ``sub`` (the result of ``add_subparsers``)."""
    e = sub.add_parser("excite", help="design an excitation trajectory for identification (a CSV deltactl can run)",
                       description="A periodic joint trajectory (a Fourier series per joint, starting and ending "
                       "at rest) inside the workspace, within speed and torque limits, minimising the condition "
                       "number of the stacked base regressor; written at 1 kHz with the columns "
                       "t,x,y,z,theta1..3,dtheta1..3,ddtheta1..3,u1..3.")
    e.add_argument("--out", required=True, metavar="FILE", help="the trajectory CSV to write")
    e.add_argument("--period", type=number, default=5.0, help="period of the series, s (default 5)")
    e.add_argument("--harmonics", type=integer, default=5, help="harmonics per joint (default 5)")
    e.add_argument("--speed-limit", type=number, default=None, metavar="RAD_S",
                   help="joint speed limit, rad/s (default 3)")
    e.add_argument("--torque-limit", type=number, default=None, metavar="NM",
                   help="joint torque limit of the nominal model, N m (default 3/4 of the robot's limit, or "
                        "4x its gravity torque at home without one)")
    e.add_argument("--seed", type=integer, default=0, help="seed of the random start (default 0)")
    e.add_argument("--max-iter", type=integer, default=60, help="optimiser iterations at most (default 60)")
    _robot_options(e, "nominal model gives the torques")
    i = sub.add_parser("identify", help="identify a robot's six base parameters from a log of joints and torques",
                       description="Weighted least squares on zero-phase filtered logs "
                       "(columns t,theta1,theta2,theta3,u1,u2,u3; s, rad, N m); writes DIR/identified.json, "
                       "DIR/identified.md and DIR/figure.png.")
    i.add_argument("log", metavar="LOG.csv", help="the log to identify from")
    i.add_argument("--validate", metavar="LOG2.csv", help="a second log to compare the model's torques on")
    i.add_argument("--out", default="identified", metavar="DIR", help="results folder (default identified)")
    i.add_argument("--cutoff", type=number, default=None, metavar="HZ",
                   help="cut-off of the zero-phase filter, Hz (default 30)")
    i.add_argument("--torques", choices=("held", "sampled"), default="held",
                   help="held: each torque acts until the next sample (a drive's command; default); "
                        "sampled: the torques are values at the sample times")
    _robot_options(i, "geometry and drive are used")


def _preset(args):
    """``--robot``'s preset with ``--robot-param``'s changes."""
    import dataclasses

    from deltactl.cli.options import robot_params, robot_preset

    pre = robot_preset(args.robot)
    return dataclasses.replace(pre, params=robot_params(args.robot_param, base=pre.params))


def _robot(args):
    from deltactl.model.delta import Delta

    return Delta(_preset(args).params)


def _excite(args, stdout, stderr):
    from deltactl.errors import InvalidInput
    from deltactl.fileio import RESULT_MARKERS, replaceable_file
    from deltactl.identification.excitation import CSV_COLUMNS, design_excitation, write_csv
    from deltactl.progress import Progress

    out = Path(args.out)
    if out.is_dir():
        raise InvalidInput(f"--out {out} is a folder; give a file name such as traj.csv")
    if not out.parent.is_dir():
        raise InvalidInput(f"cannot write {out}: the folder {out.parent} does not exist")
    if not os.access(out.parent, os.W_OK | os.X_OK):  # refused before the optimisation
        raise InvalidInput(f"cannot write {out}: the folder {out.parent} is not writable")
    held = [m for m in RESULT_MARKERS if (out.parent / m).is_file()]
    if held and (out.exists() or out.name in _RESULT_FILES):
        raise InvalidInput(f"{out.parent} is a results folder (it holds {held[0]}); write the "
                           "excitation elsewhere")
    header = ",".join(CSV_COLUMNS)
    out = replaceable_file(out, args.force, lambda line: line == header, "deltactl excite")
    e = design_excitation(_robot(args), period=args.period, harmonics=args.harmonics, speed_limit=args.speed_limit,
                          torque_limit=args.torque_limit, seed=args.seed, max_iter=args.max_iter,
                          progress=Progress("excite", stderr))
    write_csv(out, e)
    print(f"excitation: {out} ({e.trajectory.period:g} s at 1 kHz, {e.trajectory.harmonics} harmonics, "
          f"{e.iterations} iterations)\n"
          f"condition number of the stacked base regressor: {e.condition:.3g} (random feasible trajectories of "
          f"the same class: median {e.random_median:.3g} of {len(e.random_conditions)})\n"
          f"peak speed {max(e.peak_speed):.3g} of {e.speed_limit:g} rad/s, peak torque {max(e.peak_torque):.3g} "
          f"of {e.torque_limit:.3g} N m, smallest singularity measure {e.min_singularity:.3f}", file=stdout)


def _identify(args, stdout, stderr):
    from deltactl.fileio import StagedFolder
    from deltactl.identification.estimate import identify
    from deltactl.identification.logs import DEFAULT_CUTOFF, read_log
    from deltactl.identification.output import IDENTIFY_LAYOUT, write_identification
    from deltactl.model.delta import Delta
    from deltactl.progress import Progress

    StagedFolder(Path(args.out), IDENTIFY_LAYOUT).check(args.force)  # before any work
    cutoff = DEFAULT_CUTOFF if args.cutoff is None else args.cutoff
    pre = _preset(args)
    robot, say = Delta(pre.params), Progress("identify", stderr).stage
    say(f"reading {args.log}" + (f" and {args.validate}" if args.validate else ""))
    log = read_log(args.log, cutoff)
    validate = read_log(args.validate, cutoff) if args.validate else None
    say("filtering and weighted least squares")
    ident = identify(log, robot, validate=validate, cutoff=cutoff, held=args.torques == "held")
    say("writing identified.json, identified.md, the figure and robot.toml")
    dest = write_identification(args.out, ident, log, validate, args.robot, force=args.force,
                                robot=pre)
    more = (", robot.toml" if (dest / "robot.toml").exists()
            else " (no robot.toml: see identified.md)")
    print(f"identified: {dest / 'identified.json'}, identified.md, figure.png{more}", file=stdout)
    for name, e in ident.base_parameters().items():
        print(f"  {name:17s} {e['value']:12.6g} ± {e['std']:.3g}", file=stdout)
    val = "" if ident.validation_rms is None else f", validation RMS {ident.validation_rms:.4g} N m"
    print(f"  residual RMS {ident.residual_rms:.4g} N m{val}", file=stdout)


def run(args, stdout=None, stderr=None):
    """Carry out a parsed ``excite`` or ``identify`` command; print what was written; return the exit code."""
    if args.command == "excite":
        _excite(args, stdout, stderr)
    else:
        _identify(args, stdout, stderr)
    return 0
