"""Progress of the commands that take more than a few seconds, on a terminal only.

``excite``, ``plan``, ``identify``, ``animate`` and ``report`` (also through ``compare --report``
and ``plan --report``) print a line per stage, and a tqdm bar where the work counts steps, on
stderr when it is a terminal; nothing otherwise (a pipe, a file, a test), so what a script
captures is unchanged.  ``DELTACTL_PROGRESS=1`` forces the progress on, ``=0`` off.
"""

import os
import sys
import time

__all__ = ["Progress", "QUIET"]


def _wanted(stream):
    forced = os.environ.get("DELTACTL_PROGRESS", "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (OSError, ValueError):  # a closed or detached stream
        return False


class Progress:
    """Stage lines and bars of one command on ``stream``.

    Parameters
    ----------
    command : str
        Prefix of every line (``"plan"``: ``plan: IPOPT, minimum time (2.1 s)``).
    stream : file, optional
        Where to write (default ``sys.stderr`` at the time of the call).
    enabled : bool, optional
        Show it (default: only when ``stream`` is a terminal, or as ``DELTACTL_PROGRESS`` says).
    """

    def __init__(self, command, stream=None, enabled=None):
        self.command = command
        self.stream = sys.stderr if stream is None else stream
        self.enabled = _wanted(self.stream) if enabled is None else bool(enabled)
        self._t0 = time.perf_counter()

    def stage(self, text):
        """One line: the stage starting now, with the seconds since the command started."""
        if self.enabled:
            print(f"{self.command}: {text} ({time.perf_counter() - self._t0:.1f} s)", file=self.stream,
                  flush=True)

    def bar(self, total, desc, unit="it"):
        """A tqdm bar of ``total`` steps (a context manager; ``update(n)`` advances it)."""
        from tqdm import tqdm

        return tqdm(total=total, desc=f"{self.command}: {desc}", unit=unit, file=self.stream,
                    disable=not self.enabled, leave=False, dynamic_ncols=True, mininterval=0.2)


#: Progress that shows nothing (the default of the library functions).
QUIET = Progress("", enabled=False)
