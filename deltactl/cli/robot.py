"""``deltactl robot show``: a robot as a robot file (TOML), to keep beside the robot and edit.

::

    deltactl robot show [--robot NAME|FILE] [--robot-param NAME=VALUE ...]

It prints the file on stdout (``deltactl robot show --robot industrial > mine.toml``); reading
it back with ``--robot mine.toml`` gives the same robot, sensing and conditions exactly.
"""

from deltactl.cli.options import ROBOT_HELP, robot_params

__all__ = ["COMMANDS", "add_parser", "run"]

#: The subcommands this module handles.
COMMANDS = ("robot",)


def add_parser(sub):
    """Add ``robot`` (with its action ``show``) to ``sub`` (the result of ``add_subparsers``)."""
    r = sub.add_parser("robot", help="robot files: print a robot as one (robot show)")
    actions = r.add_subparsers(dest="action", required=True, parser_class=type(r))
    s = actions.add_parser(
        "show",
        help="print a robot file (TOML) of a preset or of a file's robot",
        description="The robot's parameters (SI units), its preset and its [sensing] "
        "table as a robot file on stdout; keep it beside the robot, edit it, and give it to "
        "any command as --robot FILE.",
    )
    s.add_argument("--robot", default="paper", metavar="NAME|FILE", help=ROBOT_HELP)
    s.add_argument(
        "--robot-param",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        help="change one of the robot's parameters (SI units); repeatable",
    )


def run(args, stdout=None, stderr=None):
    """Print the robot file of ``args.robot``; return the exit code."""
    import dataclasses

    from deltactl.simulation.robot_spec import robot_preset, robot_toml

    pre = robot_preset(args.robot)
    pre = dataclasses.replace(pre, params=robot_params(args.robot_param, base=pre.params))
    stdout.write(robot_toml(pre))
    return 0
