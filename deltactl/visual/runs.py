"""Runs read back from results folders, validated, for the animation and the report.

- :func:`read_run`, :func:`find_runs`: the runs of a ``deltactl simulate`` folder (one),
  a ``deltactl compare`` folder (one per controller) or a ``deltactl plan`` folder (the
  planned motion, drawn as a run that follows its plan exactly), validated; every problem
  is an :class:`~deltactl.errors.InvalidInput` naming the file.
- :func:`read_json`: a JSON file, or an ``InvalidInput`` saying why not (from
  :mod:`deltactl.visual.records`, which validates the records).
"""

import dataclasses
from pathlib import Path

import numpy as np

from deltactl.contract import PARAM_NAMES, RUN_CSV_COLUMNS
from deltactl.control.controllers import LABELS
from deltactl.errors import InvalidInput
from deltactl.jsonio import limit
from deltactl.model.params import Params
from deltactl.visual.records import (
    check_rows,
    comparison_names,
    plan_record,
    read_json,
    run_record,
)

__all__ = ["Run", "read_json", "read_run", "read_plan", "find_runs", "LABELS"]

#: The columns of a plan's trajectory.csv the visual tools read.
PLAN_COLUMNS = ("t", "theta1", "theta2", "theta3", "x", "y", "z", "u1", "u2", "u3")


@dataclasses.dataclass
class Run:
    """One run read from a results folder.

    Attributes
    ----------
    label : str
        Panel title (the controller's label).
    t : ndarray, shape (N,)
        Sample times (s), increasing.
    theta : ndarray, shape (N, 3)
        Joint angles (rad).
    x_d : ndarray, shape (N, 3)
        Desired platform point (m).
    u : ndarray, shape (N, 3)
        Joint torques (N m).
    params : Params
        The robot the run simulated.
    """

    label: str
    t: np.ndarray
    theta: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    params: Params


def _params(record, path):
    given = (record.get("options") or {}).get("params") if isinstance(record, dict) else None
    if not isinstance(given, dict):
        raise InvalidInput(f"{path} has no options.params (the robot's parameters); rerun the simulation")
    try:
        kept = {k: v for k, v in given.items() if k in PARAM_NAMES}
        if "torque_limit" in kept:  # written as null for no limit (docs/conventions.md, "Files")
            kept["torque_limit"] = limit(kept["torque_limit"])
        return Params(**kept)
    except (InvalidInput, TypeError) as exc:
        raise InvalidInput(f"{path}: options.params is not a valid robot: {exc}") from None


def _read_csv(path, columns=RUN_CSV_COLUMNS, kind="run"):
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            header = f.readline().strip().split(",")
            data = np.loadtxt(f, delimiter=",", ndmin=2)
    except FileNotFoundError:
        raise InvalidInput(f"{path} is missing: animate takes a folder written by `deltactl simulate` "
                           "or `deltactl compare`") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidInput(f"{path} is not a numeric CSV ({str(exc).splitlines()[0]}); rerun the simulation") \
            from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise InvalidInput(f"{path} lacks the column {missing[0]} (a {kind}'s trajectory.csv has "
                           f"{','.join(columns)})")
    if data.shape[0] < 1 or data.shape[1] != len(header):
        raise InvalidInput(f"{path} has no samples or rows of the wrong length; rerun the simulation")
    if not np.all(np.isfinite(data)):
        raise InvalidInput(f"{path} holds non-finite values; rerun the simulation")
    cols = {c: data[:, header.index(c)] for c in columns}
    if np.any(np.diff(cols["t"]) <= 0):
        raise InvalidInput(f"{path}: the times t are not increasing")
    return cols


def read_run(folder, label=None):
    """Read the run in ``folder`` (``metrics.json`` and ``trajectory.csv``).

    Raises
    ------
    InvalidInput
        If a file is missing or corrupt, or the robot's parameters are absent.
    """
    folder = Path(folder)
    record = run_record(read_json(folder / "metrics.json"), folder / "metrics.json")
    params = _params(record, folder / "metrics.json")
    c = _read_csv(folder / "trajectory.csv")
    check_rows(record, len(c["t"]), folder / "trajectory.csv")
    name = (record.get("options") or {}).get("controller")
    stack = lambda *n: np.column_stack([c[k] for k in n])  # noqa: E731
    return Run(label=label or LABELS.get(name, name or folder.name), t=c["t"],
               theta=stack("theta1", "theta2", "theta3"), x_d=stack("x_d", "y_d", "z_d"),
               u=stack("u1", "u2", "u3"), params=params)


def read_plan(folder):
    """The planned motion in a ``plan`` folder (``plan.json`` and ``trajectory.csv``) as a :class:`Run`.

    The path drawn as desired is the plan's platform path; the robot is drawn from its joint angles.
    """
    folder = Path(folder)
    record = plan_record(read_json(folder / "plan.json"), folder / "plan.json")
    params = _params({"options": {"params": record.get("params")}}, folder / "plan.json")
    c = _read_csv(folder / "trajectory.csv", PLAN_COLUMNS, "plan")
    check_rows(record, len(c["t"]), folder / "trajectory.csv")
    stack = lambda *n: np.column_stack([c[k] for k in n])  # noqa: E731
    return Run(label=f"plan: {record.get('method', 'cycle')}", t=c["t"], theta=stack("theta1", "theta2", "theta3"),
               x_d=stack("x", "y", "z"), u=stack("u1", "u2", "u3"), params=params)


def find_runs(folder):
    """The runs of a ``simulate`` folder (one), a ``compare`` folder (one per controller, in order) or a
    ``plan`` folder (one)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InvalidInput(f"{folder} is not a folder: give a results folder of `deltactl simulate`, "
                           "`deltactl compare` or `deltactl plan`")
    if (folder / "plan.json").exists():
        return [read_plan(folder)]
    if (folder / "metrics.json").exists() or (folder / "trajectory.csv").exists():
        return [read_run(folder)]
    if (folder / "comparison.json").exists():
        names = comparison_names(read_json(folder / "comparison.json"), folder)
        return [read_run(folder / name, LABELS.get(name, name)) for name in names]
    raise InvalidInput(f"{folder} is not a results folder of `deltactl simulate` or `deltactl compare` "
                       "(it has no metrics.json or comparison.json)")
