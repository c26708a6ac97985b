"""The ``deltactl export-mjcf`` command: the robot as a MuJoCo model (MJCF), ready to load.

::

    deltactl export-mjcf --out FILE [--robot-param NAME=VALUE ...] [--home X,Y,Z] [--force]

The model is :func:`deltactl.model.mjcf.mjcf_xml`'s closed-loop MJCF of the robot, with a
keyframe ``home`` at rest on the loop-closure manifold; the file is written atomically.
Errors are :class:`~deltactl.errors.InvalidInput` (one line on stderr, exit code 2).
"""

import argparse
import math

from deltactl.cli.options import ROBOT_HELP, robot_params, robot_preset
from deltactl.contract import PARAM_NAMES

__all__ = ["COMMANDS", "add_parser", "run"]

#: The subcommands this module handles.
COMMANDS = ("export-mjcf",)


def _point(text):
    """``X,Y,Z`` (m)."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a point X,Y,Z") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: give three numbers X,Y,Z (m)")
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite: give three finite "
                                         "numbers X,Y,Z (m)")
    return tuple(vals)


def add_parser(sub):
    """Add ``export-mjcf`` to ``sub`` (the result of ``add_subparsers``)."""
    e = sub.add_parser("export-mjcf", help="write the robot as a MuJoCo model (MJCF) with its closed loops",
                       description="The robot's rigid bodies, joints and loop-closure constraints as MJCF, "
                       "validated against the compiled model, with a keyframe 'home' at rest.")
    e.add_argument("--out", metavar="FILE", required=True, help="the MJCF file to write (its folder must exist)")
    e.add_argument("--robot-param", metavar="NAME=VALUE", action="append", default=[],
                   help=f"change one of the robot's parameters ({', '.join(PARAM_NAMES)}; SI units); repeatable")
    e.add_argument("--robot", default="paper", metavar="NAME|FILE", help=ROBOT_HELP)
    e.add_argument("--home", type=_point, default=(0.0, 0.0, 0.7), metavar="X,Y,Z",
                   help="platform point of the keyframe 'home', m (default 0,0,0.7: the paper's start)")
    e.add_argument("--force", action="store_true", help="replace FILE if it exists")


def run(args, stdout=None, stderr=None):
    """Carry out a parsed ``export-mjcf``; print what was written; return the exit code."""
    from deltactl.model.mjcf import export_mjcf

    params = robot_params(args.robot_param, base=robot_preset(args.robot).params)
    path, theta = export_mjcf(args.out, params, home=args.home, force=args.force)
    print(f"mjcf: {path} ({path.stat().st_size} bytes; keyframe home: theta = "
          f"{', '.join(f'{t:.4f}' for t in theta)} rad)", file=stdout)
    return 0
