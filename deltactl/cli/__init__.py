"""The ``deltactl`` command line: one module per group of commands, one error policy for all.

Errors the user can act on (:class:`deltactl.errors.DeltactlError`, a usage error, or an
``OSError`` on a path the user gave) print one line on stderr and exit with code 2;
anything else is a bug and keeps its traceback (exit code 1).  Ctrl-C exits with 130, SIGTERM
with 143 and SIGHUP with 129, after removing what the command staged.  An output another
process is writing is refused (:data:`WRITES`, :func:`deltactl.fileio.writer_lock`).
A closed stdout (``deltactl compare | head``) does not stop the work.
"""

import contextlib
import os
import re
import signal
import sys
import threading
from pathlib import Path

from deltactl._version import __version__
from deltactl.cli.held_warnings import held_warnings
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


#: What each command writes (the argument naming it): the one-writer lock is held on it while the
#: command runs.  ``animate`` and ``report`` write into DIR (``animate --out`` elsewhere too);
#: ``robot show`` writes nothing but its standard output.
WRITES = {"simulate": ("out",), "compare": ("out",), "sweep": ("out",), "plan": ("out",),
          "identify": ("out",), "excite": ("out",), "export-mjcf": ("out",),
          "animate": ("dir", "out"), "report": ("dir",), "robot": ()}


def _locked_dispatch(args, stdout, stderr):
    """:func:`_dispatch` holding the writer lock of every output of the command."""
    from deltactl.fileio import writer_lock

    where = getattr(args, "dir", None)
    where = f" {where}" if where else f" --out {args.out}" if getattr(args, "out", None) else ""
    command = f"deltactl {args.command}{where}"
    with contextlib.ExitStack() as stack:
        for key in WRITES[args.command]:
            if getattr(args, key, None):
                stack.enter_context(writer_lock(getattr(args, key), command))
        return _dispatch(args, stdout, stderr)


@contextlib.contextmanager
def _signals_unwind():
    """SIGTERM and SIGHUP raise :class:`~deltactl.errors.Terminated` in the main thread while
    inside, so that staged folders and temporary files are removed as on Ctrl-C."""
    from deltactl.errors import Terminated

    def handler(signum, frame):
        Terminated.received = signum
        raise Terminated(signum)

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _user_paths(args):
    """Paths the user named on the command line (an OSError on one of them is the user's to fix)."""
    out = []
    for key in ("out", "trajectory", "log", "validate", "dir", "robot", "model"):
        v = getattr(args, key, None)
        if v:
            out += {os.path.abspath(v), os.path.realpath(v)}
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
    from deltactl.errors import Terminated

    stdout, stderr = stdout or sys.stdout, stderr or sys.stderr
    args, Terminated.received = None, None
    try:
        with held_warnings(stderr), _signals_unwind():  # a refused command prints one line, no warning
            args = _parser().parse_args(argv)
            return _locked_dispatch(args, stdout, stderr)
    except UsageError as exc:
        print(f"deltactl: error: {exc}", file=stderr)
        return 2
    except DeltactlError as exc:
        print(f"deltactl: error: {exc}", file=stderr)
        return 2
    except OSError as exc:
        if isinstance(exc, BrokenPipeError) or args is None or not _on_user_path(exc, args):
            raise
        print(f"deltactl: error: {public_name(exc.filename)}: {exc.strerror or exc}", file=stderr)
        return 2
    except KeyboardInterrupt as exc:
        return 128 + (getattr(exc, "signum", None) or Terminated.received or signal.SIGINT)
    except Exception:
        if Terminated.received is None:  # else the signal's exception was turned into this one
            raise
        print("deltactl: interrupted by a signal; nothing half-written is left", file=stderr)
        return 128 + Terminated.received
    finally:  # the signal stopped this command, not what the process (a caller of main) runs next
        Terminated.received = None


_STAGED = re.compile(r"^\.(.+?)\.(?:partial|old)-[^/]*$|^\.(.+?)\.[^./]+\.partial(?:\.\w+)?$")


def public_name(path):
    """``path`` as the user knows it: a staged copy (``.NAME.partial-x1/f``) or a temporary file
    (``.f.x1.partial``) named by the final path (``NAME/f``, ``f``)."""
    parts = Path(os.fsdecode(path)).parts
    out = []
    for part in parts:
        m = _STAGED.match(part)
        out.append(next(g for g in m.groups() if g) if m else part)
    return str(Path(*out)) if out else str(path)


def console_main():
    """The console script: :func:`main`, with a closed stdout pipe tolerated at exit."""
    code = main()
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    sys.exit(code)
