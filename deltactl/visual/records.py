"""The records of a results folder read back (``metrics.json``, ``comparison.json``,
``plan.json``), validated like user input: every field the animation and the report use has
the type they need, a name never leads outside its folder, and a ``trajectory.csv`` holds the
rows its record says it has.

Each problem is an :class:`~deltactl.errors.InvalidInput` naming the file and the field.
"""

import json
import math
import re
from pathlib import Path

from deltactl.contract import METRIC_KEYS
from deltactl.errors import InvalidInput

__all__ = [
    "read_json",
    "run_record",
    "plan_record",
    "comparison_names",
    "expected_rows",
    "check_rows",
]

#: A run's folder name in a ``compare`` folder: one path component, no dots or separators.
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
#: Fields of a run's record the visual tools read, and what they must be (each may be None).
_NUMBER, _TEXT = "a number", "text"
_FIELDS = {
    **{k: _NUMBER for k in METRIC_KEYS},
    "message": _TEXT,
    "deltactl_version": _TEXT,
    "source_hash": _TEXT,
    "casadi_version": _TEXT,
    "samples": "a whole number",
}
_OPTIONS = {"controller": _TEXT, "duration": _NUMBER, "output_rate": _NUMBER}


def read_json(path):
    """The JSON of ``path``, or a one-line :class:`InvalidInput` saying why not."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InvalidInput(
            f"{path} is missing: animate takes a folder written by `deltactl simulate` "
            "or `deltactl compare`"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InvalidInput(
            f"{path} cannot be read as JSON ({exc}); rerun the simulation"
        ) from None


def _is(value, what):
    if value is None:
        return True
    if what == _NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if what == _TEXT:
        return isinstance(value, str)
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def run_record(record, path):
    """``record`` (a run's ``metrics.json``, or an entry of ``comparison.json``), field by field.

    Parameters
    ----------
    record : object
        The parsed JSON.
    path : path-like
        The file it came from, for the messages.

    Returns
    -------
    dict
        ``record`` itself, now known to be a dict whose used fields have their types.
    """
    again = "rerun `deltactl simulate` or `deltactl compare`"
    if not isinstance(record, dict):
        raise InvalidInput(f"{path} is not a run's record (a JSON object); {again}")
    for key, what in _FIELDS.items():
        if not _is(record.get(key), what):
            raise InvalidInput(f"{path}: {key} is {record[key]!r}, not {what}; {again}")
    if not isinstance(record.get("complete", True), bool):
        raise InvalidInput(
            f"{path}: complete is {record['complete']!r}, not true or false; {again}"
        )
    options = record.get("options", {})
    if not isinstance(options, dict):
        raise InvalidInput(f"{path}: options is {options!r:.40}, not a table of options; {again}")
    for key, what in _OPTIONS.items():
        if not _is(options.get(key), what):
            raise InvalidInput(
                f"{path}: options.{key} is {options[key]!r:.40}, not {what}; {again}"
            )
    if not isinstance(options.get("params", {}), dict):
        raise InvalidInput(
            f"{path}: options.params is not a table of the robot's parameters; {again}"
        )
    return record


#: Fields of ``plan.json`` the visual tools read, and what they must be.
_PLAN_FIELDS = {"method": _TEXT, "cycle_time_s": _NUMBER, "output_rate_Hz": _NUMBER}


def plan_record(record, path):
    """A ``plan.json`` checked field by field (see :func:`run_record`); its rows are
    ``round(cycle_time_s output_rate_Hz) + 1`` (:func:`expected_rows`)."""
    again = "rerun `deltactl plan`"
    if not isinstance(record, dict):
        raise InvalidInput(f"{path} is not a plan's record (a JSON object); {again}")
    for key, what in _PLAN_FIELDS.items():
        if not _is(record.get(key), what):
            raise InvalidInput(f"{path}: {key} is {record[key]!r:.40}, not {what}; {again}")
    if not isinstance(record.get("params", {}), dict):  # absent: refused where it is needed
        raise InvalidInput(f"{path}: params is not a table of the robot's parameters; {again}")
    return record


def comparison_names(table, folder):
    """The runs ``comparison.json``'s ``table`` names, each a plain folder name in ``folder``."""
    path = Path(folder) / "comparison.json"
    if not isinstance(table, dict) or not table:
        raise InvalidInput(f"{path} names no controllers; rerun `deltactl compare`")
    root = Path(folder).resolve()
    for name in table:
        inside = _NAME.match(name) and (Path(folder) / name).resolve().parent == root
        if not inside:
            raise InvalidInput(
                f"{path} names the run {name!r}, which is not a folder inside {folder}; "
                "rerun `deltactl compare`"
            )
    return list(table)


def expected_rows(record):
    """Rows a run's ``trajectory.csv`` has by its record: ``samples`` of a run that stopped,
    ``floor(duration output_rate) + 1`` of a complete one; None if the record does not say."""
    if record.get("complete") is False:
        return record.get("samples")
    if "cycle_time_s" in record:  # a plan
        span = (record.get("cycle_time_s") or 0.0) * (record.get("output_rate_Hz") or 0.0)
        return round(span) + 1 if math.isfinite(span) and span > 0 else None
    options = record.get("options") or {}
    duration, rate = options.get("duration"), options.get("output_rate")
    if (
        duration is None
        or rate is None
        or not (math.isfinite(duration * rate) and duration * rate >= 0)
    ):
        return None
    return math.floor(duration * rate + 1e-6) + 1


def check_rows(record, rows, csv_path):
    """Refuse a ``trajectory.csv`` of ``rows`` rows, shorter or longer than its record says."""
    want = expected_rows(record)
    if want is not None and rows != want:
        cut = "cut short" if rows < want else "longer than its run"
        raise InvalidInput(
            f"{csv_path} has {rows} samples where its record says {want}: it is {cut}; "
            "rerun the command that wrote it"
        )
