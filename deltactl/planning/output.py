"""The plan folder: ``trajectory.csv`` (1 kHz), ``plan.json`` and ``figure.png``, written whole or not at all.

The folder is staged beside its destination and swapped in whole
(:class:`deltactl.fileio.StagedFolder` with :data:`PLAN_LAYOUT`), like a run's folder: an
error never leaves half a plan, and ``--force`` replaces only the files a plan writes.
``trajectory.csv`` has the columns :data:`PLAN_CSV_COLUMNS`; its ``t, x, y, z``
columns make it a trajectory for ``deltactl simulate --trajectory``.
"""

from pathlib import Path

import numpy as np

from deltactl.fileio import Layout, atomic_write
from deltactl.jsonio import dumps
from deltactl.planning.verify import samples
from deltactl.visual.results import VISUAL_FILES

__all__ = ["PLAN_LAYOUT", "PLAN_FILES", "PLAN_CSV_COLUMNS", "write_plan_files", "plan_samples", "provenance"]

#: Columns of a plan's ``trajectory.csv`` (docs/conventions.md): time, platform point, joint angles, rates,
#: accelerations and torques (s, m, rad, rad/s, rad/s^2, N m).
PLAN_CSV_COLUMNS = ("t", "x", "y", "z", "theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3",
                    "ddtheta1", "ddtheta2", "ddtheta3", "u1", "u2", "u3")

PLAN_FILES = ("plan.json", "trajectory.csv", "figure.png")
#: A ``plan`` results folder.
PLAN_LAYOUT = Layout(PLAN_FILES + VISUAL_FILES, marker="plan.json", command="plan")


def plan_samples(plan):
    """The written samples: ``(t, x, theta, dtheta, ddtheta, u)`` at 1 kHz (s, m, rad, rad/s, rad/s^2, N m)."""
    t, th, dth, ddth, u = samples(plan.cycle)
    return t, plan.cycle.robot.fk(th), th, dth, ddth, u


def provenance(robot):
    """The code that made a plan (as ``metrics.json`` records it for a run)."""
    from deltactl._version import __version__
    from deltactl.jsonio import versions

    man = robot.library.manifest
    return {"deltactl_version": __version__, "source_hash": man["source_hash"],
            "casadi_version": man["casadi_version"], "c_sha256": robot.library.c_sha256,
            "versions": versions()}


def _csv(data):
    lines = [",".join(PLAN_CSV_COLUMNS)]
    lines += [",".join(f"{v:.17g}" for v in row) for row in data]
    return "\n".join(lines) + "\n"


def write_plan_files(folder, plan):
    """Write ``trajectory.csv``, ``figure.png`` and ``plan.json`` of ``plan`` into ``folder``."""
    from deltactl.planning.figure import plot_plan

    folder = Path(folder)
    s = plan_samples(plan)
    atomic_write(folder / "trajectory.csv", _csv(np.column_stack(s)))
    base = plan.baselines[plan.best_baseline]
    theta_b = base.joints(np.linspace(0.0, base.starts[1], 400))[0]
    plot_plan(plan, s, plan.cycle.robot.fk(theta_b), folder / "figure.png")
    rec = plan.record()
    rec.update(provenance(plan.cycle.robot))
    atomic_write(folder / "plan.json", dumps(rec, indent=2) + "\n")
