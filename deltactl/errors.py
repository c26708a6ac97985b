"""The errors deltactl raises, typed by what went wrong.

Catch :class:`DeltactlError` for everything deltactl reports on purpose; anything
else that escapes is a bug and keeps its traceback.  The command line turns a
``DeltactlError`` into one line on stderr and exit code 2.

- :class:`InvalidInput` (also a ``ValueError``): a value the user gave is wrong.
- :class:`InvalidType` (also a ``TypeError``): a value of the wrong kind.
- :class:`GeneratedCodeError` (also a ``RuntimeError``): the generated model is
  missing, stale, corrupted or cannot be built.
- :class:`SimulationDiverged` (also a ``RuntimeError``): a run blew up; it
  carries the samples computed before.
- :class:`PlanningError` (also a ``RuntimeError``): no motion was found that meets the
  limits, or a plan failed its verification.
- :class:`ResultsExist` (an ``InvalidInput``): the output folder holds results and
  overwriting was not asked for.
- :class:`FolderBusy` (an ``InvalidInput``): another process is writing the same output.
- :class:`Terminated` (a ``KeyboardInterrupt``): the process received SIGTERM or SIGHUP;
  it unwinds like Ctrl-C, so staged output is removed on the way out.
"""

__all__ = ["DeltactlError", "InvalidInput", "InvalidType", "GeneratedCodeError", "SimulationDiverged",
           "ResultsExist", "SchedulerError", "PlanningError", "FolderBusy", "Terminated"]


class DeltactlError(Exception):
    """Base of every error deltactl raises on purpose; its message is one line saying what to do."""


class InvalidInput(DeltactlError, ValueError):
    """A value given by the user is invalid (the message names it and says what is accepted)."""


class InvalidType(DeltactlError, TypeError):
    """A value given by the user has the wrong type."""


class GeneratedCodeError(DeltactlError, RuntimeError):
    """The generated model is missing, stale, corrupted or cannot be built."""


class ResultsExist(InvalidInput):
    """The output folder already holds results and overwriting was not asked for."""


class FolderBusy(InvalidInput):
    """Another process holds the one-writer lock of the output (the message names its pid)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that cleanup runs (``signum``)."""

    #: The signal received, once one is: raised inside C code (CasADi) the exception can be
    #: lost or turned into another, so long loops also call :meth:`check`.
    received = None

    def __init__(self, signum):
        super().__init__(f"signal {signum}")
        self.signum = signum

    @classmethod
    def check(cls):
        """Raise :class:`Terminated` if a signal was received (and its exception lost)."""
        if cls.received is not None:
            raise cls(cls.received)


class PlanningError(DeltactlError, RuntimeError):
    """No motion meets the limits, or a plan failed its verification (the message says which check)."""


class SchedulerError(DeltactlError, RuntimeError):
    """A Dask scheduler cannot be reached, does not answer in time, or has no workers."""


class SimulationDiverged(DeltactlError, RuntimeError):
    """The closed loop diverged; ``.result`` holds the samples computed before the failure."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result
