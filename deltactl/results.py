"""Write results folders whole or not at all: ``metrics.json``, ``trajectory.csv``, ``figure.png``.

Every folder is built under a temporary name beside its destination and renamed
when complete, so an error or Ctrl-C never leaves a half-written result.
"""

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .metrics import METRIC_KEYS

__all__ = ["RUN_FILES", "write_run", "write_comparison", "check_out_dir", "run_record", "ResultsExist"]

RUN_FILES = ("metrics.json", "trajectory.csv", "figure.png")
COMPARISON_FILES = ("comparison.json", "comparison.md", "comparison.png")
CSV_COLUMNS = ("t,theta1,theta2,theta3,theta_d1,theta_d2,theta_d3,x,y,z,x_d,y_d,z_d,u1,u2,u3")


class ResultsExist(ValueError):
    """The output folder already holds results and overwriting was not asked for."""


def _holds_results(d):
    d = Path(d)
    if not d.is_dir():
        return False
    if any((d / f).exists() for f in RUN_FILES + COMPARISON_FILES):
        return True
    return any((c / "metrics.json").exists() for c in d.iterdir() if c.is_dir())


def check_out_dir(out, force):
    """Refuse a folder holding results (unless ``force``) or one that cannot be written."""
    out = Path(out)
    if _holds_results(out) and not force:
        raise ResultsExist(f"{out} already holds results; choose another --out or pass --force")
    if out.exists() and not out.is_dir():
        raise ValueError(f"cannot write results to {out}: it is a file, not a folder")
    parent = out if out.is_dir() else out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"cannot write results to {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write results to {out}: {parent} is not writable")


def run_record(res, provenance):
    """The content of ``metrics.json``: the metrics, completeness and every option used."""
    rec = {k: res.metrics.get(k) for k in METRIC_KEYS}
    rec["complete"] = res.complete
    if not res.complete:
        rec["message"] = res.message
        rec["samples"] = len(res.t)
    rec.update(provenance)
    rec["options"] = res.options
    return rec


def _write_run_files(d, res, provenance, figure):
    d = Path(d)
    data = np.column_stack([res.t, res.theta, res.theta_d, res.x, res.x_d, res.u])
    np.savetxt(d / "trajectory.csv", data, delimiter=",", fmt="%.17g", header=CSV_COLUMNS, comments="")
    if figure:
        from .plotting import plot_run

        plot_run(res, d / "figure.png")
    (d / "metrics.json").write_text(json.dumps(run_record(res, provenance), indent=2) + "\n")


def _staging(dest):
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.partial-", dir=dest.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; results are ordinary folders
    return tmp


def _commit_dir(tmp, dest):
    """Move the complete staging folder ``tmp`` to ``dest`` (replacing its result files)."""
    dest = Path(dest)
    if not dest.exists():
        os.replace(tmp, dest)
        return
    names = sorted(p.name for p in Path(tmp).iterdir())
    # metrics.json last: a folder with metrics.json is a complete one.
    for name in sorted(names, key=lambda n: n == "metrics.json"):
        target = dest / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(Path(tmp) / name, target)
    Path(tmp).rmdir()


def write_run(dest, res, provenance, figure=True):
    """Write one run's folder atomically; return its path."""
    tmp = _staging(dest)
    try:
        _write_run_files(tmp, res, provenance, figure)
        _commit_dir(tmp, dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return Path(dest)


def write_comparison(out, results, provenance):
    """``comparison.json``, ``comparison.md`` and ``comparison.png`` for finished runs."""
    from .plotting import LABELS, plot_comparison

    out = Path(out)
    tmp = _staging(out / "comparison")
    try:
        table = {name: run_record(res, provenance) for name, res in results.items()}
        (tmp / "comparison.json").write_text(json.dumps(table, indent=2) + "\n")
        (tmp / "comparison.md").write_text(comparison_markdown(results, LABELS))
        plot_comparison(results, tmp / "comparison.png")
        for name in ("comparison.md", "comparison.png", "comparison.json"):  # the json marks completeness
            os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def comparison_markdown(results, labels=None):
    """A Markdown table of the metrics of several runs."""
    labels = labels or {}
    keys = list(METRIC_KEYS)
    lines = ["| controller | " + " | ".join(keys) + " |", "|---|" + "---:|" * len(keys)]
    for name, res in results.items():
        cells = [f"{res.metrics[k]:.4g}" for k in keys]
        lines.append(f"| {labels.get(name, name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
