"""The visual subcommands of ``deltactl``: ``animate`` and ``report``.

::

    deltactl animate DIR [--out FILE.gif|FILE.mp4] [--fps N] [--speed F]
                         [--frame S --out FILE.png]
    deltactl report  DIR [--no-animation]

:func:`add_parsers` registers them and :func:`run` carries them out; errors are
:class:`~deltactl.errors.InvalidInput` (one line on stderr, exit code 2).
"""

__all__ = ["COMMANDS", "add_parsers", "run"]

from deltactl.cli.options import number

#: The subcommands this module handles.
COMMANDS = ("animate", "report")


def add_parsers(sub):
    """Add ``animate`` and ``report`` to ``sub`` (the result of ``add_subparsers``)."""
    a = sub.add_parser("animate", help="animate a simulate or compare results folder (GIF or MP4)",
                       description="The robot in 3-D as the compiled model places it (one panel per "
                       "controller for a compare folder), the desired and travelled paths, and the "
                       "joint torques as bars.")
    a.add_argument("dir", metavar="DIR", help="results folder of `deltactl simulate` or `deltactl compare`")
    a.add_argument("--out", metavar="FILE", help="FILE.gif or FILE.mp4 (default DIR/animation.gif); "
                   "FILE.png with --frame")
    a.add_argument("--fps", type=number, default=30.0, help="frames per second (default 30; GIF at most 50)")
    a.add_argument("--speed", type=number, default=1.0,
                   help="simulated seconds per second of playback (default 1, real time)")
    a.add_argument("--frame", type=number, metavar="S", help="write only the frame at simulated time S (s) "
                   "as a PNG")
    r = sub.add_parser("report", help="write DIR/report.html, one self-contained page of a results folder",
                       description="Options, versions, metrics, figures and the animation of a simulate, "
                       "compare, sweep or plan folder in one HTML file with everything embedded.")
    r.add_argument("dir", metavar="DIR", help="results folder of deltactl")
    r.add_argument("--no-animation", action="store_true",
                   help="leave the animation out (and do not make DIR/animation.gif)")


def run(args, stdout=None, stderr=None):
    """Carry out a parsed ``animate`` or ``report`` command; print what was written; return the exit code."""
    if args.command == "animate":
        from deltactl.progress import Progress
        from deltactl.visual.animation import animate

        info = animate(args.dir, out=args.out, fps=args.fps, speed=args.speed, frame=args.frame,
                       progress=Progress("animate", stderr))
        print(f"animation: {info.path} ({info.frames} frame{'s' if info.frames > 1 else ''} of "
              f"{info.size[0]} x {info.size[1]} px; drawing {info.draw_s:.2f} s, "
              f"encoding {info.encode_s:.2f} s)", file=stdout)
    elif args.command == "report":
        from deltactl.identification import output  # noqa: F401  (registers the identification page)
        from deltactl.visual.report import write_report

        path = write_report(args.dir, animation=not args.no_animation)
        print(f"report: {path} ({path.stat().st_size / 1e6:.2f} MB)", file=stdout)
    return 0
