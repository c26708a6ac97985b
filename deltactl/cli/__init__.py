"""The ``deltactl`` command line: one module per group of commands, one error policy for all.

Errors the user can act on (:class:`deltactl.errors.DeltactlError`, a usage error, or an
``OSError`` on a path the user gave) print one line on stderr and exit with code 2;
anything else is a bug and keeps its traceback (exit code 1).  Ctrl-C exits with 130.
A closed stdout (``deltactl compare | head``) does not stop the work.
"""

import os
import sys
from pathlib import Path

from deltactl._version import __version__
from deltactl.cli.options import Parser, UsageError
from deltactl.errors import DeltactlError

__all__ = ["main"]


def _parser():
    from deltactl.cli import identify as identify_commands
    from deltactl.cli import mjcf as mjcf_command
    from deltactl.cli import plan as plan_command
    from deltactl.cli import robot as robot_command
    from deltactl.cli import run as run_commands
    from deltactl.cli import sweep as sweep_command
    from deltactl.cli import visual

    ap = Parser(prog="deltactl", description="Delta robot controllers: the paper's study and beyond.")
    ap.add_argument("--version", action="version", version=f"deltactl {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser)
    run_commands.add_commands(sub)
    sweep_command.add_command(sub)
    visual.add_parsers(sub)
    mjcf_command.add_parser(sub)
    identify_commands.add_parsers(sub)
    plan_command.add_parser(sub)
    robot_command.add_parser(sub)
    return ap


def _dispatch(args, stdout, stderr):
    if args.command in ("simulate", "compare"):
        from deltactl.cli.run import run

        return run(args, stdout, stderr)
    if args.command == "sweep":
        from deltactl.cli.sweep import run

        return run(args, stdout, stderr)
    if args.command in ("animate", "report"):
        from deltactl.cli.visual import run

        return run(args, stdout, stderr)
    if args.command in ("excite", "identify"):
        from deltactl.cli.identify import run

        return run(args, stdout, stderr)
    if args.command == "plan":
        from deltactl.cli.plan import run

        return run(args, stdout, stderr)
    if args.command == "robot":
        from deltactl.cli.robot import run

        return run(args, stdout, stderr)
    if args.command == "export-mjcf":
        from deltactl.cli.mjcf import run

        return run(args, stdout, stderr)
    raise AssertionError(args.command)


def _user_paths(args):
    """Paths the user named on the command line (an OSError on one of them is the user's to fix)."""
    out = []
    for key in ("out", "trajectory", "log", "validate", "dir", "robot", "model"):
        v = getattr(args, key, None)
        if v:
            out.append(os.path.abspath(v))
    return out


def _on_user_path(exc, args):
    """Whether ``exc`` names a path the user gave, a file under it, or its staged copy (``.NAME.partial-*``)."""
    names = [f for f in (exc.filename, getattr(exc, "filename2", None)) if f]
    for name in names:
        name = os.path.abspath(os.fsdecode(name))
        for p in _user_paths(args):
            staged = (f".{Path(p).name}.partial-", f".{Path(p).name}.old-")
            if name == p or name.startswith(p.rstrip(os.sep) + os.sep) or \
                    any(part.startswith(staged) for part in Path(name).parts):
                return True
    return False


def main(argv=None, stdout=None, stderr=None):
    """Entry point of the ``deltactl`` command; returns the exit code."""
    stdout, stderr = stdout or sys.stdout, stderr or sys.stderr
    args = None
    try:
        args = _parser().parse_args(argv)
        return _dispatch(args, stdout, stderr)
    except UsageError as exc:
        print(f"deltactl: error: {exc}", file=stderr)
        return 2
    except DeltactlError as exc:
        print(f"deltactl: error: {exc}", file=stderr)
        return 2
    except OSError as exc:
        if isinstance(exc, BrokenPipeError) or args is None or not _on_user_path(exc, args):
            raise
        print(f"deltactl: error: {exc.filename}: {exc.strerror or exc}", file=stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def console_main():
    """The console script: :func:`main`, with a closed stdout pipe tolerated at exit."""
    code = main()
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    sys.exit(code)
