"""Statistics of a sweep's rows and the files that show them: ``summary.md`` and ``summary.png``.

A diverged run (or a NaN metric) counts as ``inf``: worse than any finite value.
"""

import math
from pathlib import Path

import numpy as np

from deltactl.contract import METRIC_KEYS
from deltactl.fileio import atomic_write

__all__ = ["summarize", "markdown", "write_summary", "mark_running", "cell", "label", "ROWS_LINE"]

#: The line of ``summary.md`` that names the rows it describes (``deltactl report`` checks it).
ROWS_LINE = "Computed from {} rows of samples.csv"


def label(name):
    """The controller's name as the figures show it (``NN-SMC``)."""
    from deltactl.visual.figures import label as plot_label

    return plot_label(name)


def _quantile(sorted_vals, p):
    """Linear-interpolation quantile of sorted values that may hold +inf (diverged)."""
    n = len(sorted_vals)
    pos = p * (n - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, n - 1)
    frac = pos - lo
    a, b = sorted_vals[lo], sorted_vals[hi]
    if frac == 0 or a == b:
        return float(a)
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return float(a + (b - a) * frac)


def _stats(values, samples):
    """Median, 5th/95th percentile and worst of ``values`` (inf = diverged), and the worst's sample."""
    order = np.argsort(values, kind="stable")
    s = values[order]
    return {"median": _quantile(s, 0.5), "p5": _quantile(s, 0.05), "p95": _quantile(s, 0.95),
            "worst": float(s[-1]), "worst_sample": int(samples[order[-1]])}


def summarize(table, controllers):
    """Statistics of a sweep's rows.

    Parameters
    ----------
    table : dict of numpy.ndarray
        As :func:`~deltactl.sweep.store.read_samples` returns it.
    controllers : sequence of str

    Returns
    -------
    dict
        ``samples_summarised``, ``no_winner`` (samples where every controller
        diverged) and ``controllers``: per controller ``runs``, ``diverged``
        (counts), ``win_fraction`` (share of samples with the smallest RMS joint
        error, ties split) and ``metrics``: per metric ``median``, ``p5``,
        ``p95``, ``worst`` (the metric's unit; ``inf`` is a diverged run) and
        ``worst_sample``.
    """
    samples = np.unique(table["sample"])
    rms = np.full((len(samples), len(controllers)), np.inf)
    per = {}
    for j, name in enumerate(controllers):
        sel = table["controller"] == name
        div = table["diverged"][sel]
        entry = {"diverged": int(div.sum()), "runs": int(sel.sum()), "metrics": {}}
        for key in METRIC_KEYS:
            v = table[key][sel].copy()
            v[div | np.isnan(v)] = np.inf
            if not len(v):
                continue
            entry["metrics"][key] = _stats(v, table["sample"][sel])
            if key == "rms_joint_error_rad":
                rms[np.searchsorted(samples, table["sample"][sel]), j] = v
        per[name] = entry
    best = rms.min(axis=1, keepdims=True)
    winners = (rms == best) & np.isfinite(best)
    share = winners / np.maximum(winners.sum(axis=1, keepdims=True), 1)
    n = max(len(samples), 1)
    for j, name in enumerate(controllers):
        per[name]["win_fraction"] = float(share[:, j].sum() / n)
    return {"controllers": per, "no_winner": int((~np.isfinite(best)).sum()),
            "samples_summarised": int(len(samples))}


def cell(v):
    """A statistic as the tables show it: four significant digits, or *diverged* for ``inf``."""
    return "diverged" if not math.isfinite(v) else f"{v:.4g}"


def _range_text(r, unit=""):
    """``U(lo, hi)`` with ``unit``, or the single value of a range with lo == hi."""
    return f"{r[0]:g}{unit}" if r[0] == r[1] else f"U({r[0]:g}, {r[1]:g}){unit}"


def _mode_text(record):
    """``continuous mode`` or ``sampled at N Hz`` (with the angle noise drawn)."""
    if record.get("mode", "continuous") != "sampled":
        return "continuous mode"
    return (f"sampled at {record['control_rate']:g} Hz, angle noise "
            f"{_range_text(record.get('noise', [0, 0]), ' rad')}")


def _setup_lines(record):
    """The bullet list of what the sweep drew and ran (``summary.md``'s opening)."""
    return [
        f"- Controllers' model: the paper's m1, m2, mP, I1, I2, each x an independent factor "
        f"{_range_text(record['mass_mismatch'])}.",
        f"- Robot: the paper's, platform mass mP + payload {_range_text(record['payload'], ' kg')}, "
        f"Coulomb friction {_range_text(record.get('coulomb_friction', [0, 0]), ' N m')}, rotor inertia "
        f"{_range_text(record.get('rotor_inertia', [0, 0]), ' kg m^2')} (unknown to the controllers).",
        f"- Joint disturbance: {_range_text(record['disturbance_scale'])} x [sin 20t, cos 20t, sin 20t] N m.",
        f"- Paper's circle, {record['duration']:g} s, RK4 h = {record['h']:g} s, {_mode_text(record)}, "
        f"default gains; seed {record['seed']}.",
        "- A diverged run counts as worse than any finite value (shown as *diverged*).",
    ]


def markdown(summary, record, complete):
    """``summary.md``: the setup, wins and divergences, and each controller's statistics.

    Parameters
    ----------
    summary : dict
        From :func:`summarize`.
    record : dict
        The sweep's record (its options and ``samples``).
    complete : bool
        False marks the summary partial (rerun the command to finish).
    """
    n = summary["samples_summarised"]
    names = list(summary["controllers"])
    lines = [f"# Monte-Carlo sweep: {n} samples x {len(names)} controllers", ""]
    if not complete:
        lines += [f"**Partial**: {n} of {record['samples']} samples done; rerun the same command to finish.", ""]
    runs = sum(e["runs"] for e in summary["controllers"].values())
    lines += [f"{ROWS_LINE.format(runs)} ({n} samples x {len(names)} controllers).", ""]
    lines += _setup_lines(record) + [
        "", "## Wins on RMS joint error, and divergences", "",
        "| controller | wins (fraction of samples with the smallest rms_joint_error_rad) | diverged runs |",
        "|---|---:|---:|",
    ]
    for name in names:
        e = summary["controllers"][name]
        lines.append(f"| {label(name)} | {e['win_fraction']:.3f} | {e['diverged']} of {e['runs']} |")
    if summary["no_winner"]:
        k = summary["no_winner"]
        lines += ["", f"{k} sample{'s have' if k > 1 else ' has'} no winner (every controller diverged)."]
    for name in names:
        lines += ["", f"## {label(name)}", "",
                  "| metric | median | 5th percentile | 95th percentile | worst (sample) |",
                  "|---|---:|---:|---:|---:|"]
        for key, st in summary["controllers"][name]["metrics"].items():
            lines.append(f"| {key} | {cell(st['median'])} | {cell(st['p5'])} | {cell(st['p95'])} | "
                         f"{cell(st['worst'])} (#{st['worst_sample']}) |")
    return "\n".join(lines) + "\n"


def plot_sweep(table, controllers, path):
    """``summary.png``: :func:`deltactl.sweep.figure.plot_sweep` (imported when drawn: matplotlib is heavy)."""
    from deltactl.sweep.figure import plot_sweep as draw

    return draw(table, controllers, path)


def mark_running(out, done, record):
    """Before new rows are appended: ``summary.md`` says the sweep is under way, and
    ``summary.png`` goes (a stopped sweep never leaves a summary of fewer rows than it holds)."""
    out = Path(out)
    text = (f"# Monte-Carlo sweep: running\n\n**Partial**: the sweep is running or was "
            f"interrupted with {len(done)} of {record['samples']} samples summarised before it; "
            "samples.csv holds the rows done. Rerun the same command to finish and summarise "
            "them.\n")
    atomic_write(out / "summary.md", text)
    (out / "summary.png").unlink(missing_ok=True)


def write_summary(out, summary, table, record, complete):
    """Write ``summary.md`` and ``summary.png`` into the folder ``out``, each whole or not at all."""
    out = Path(out)
    atomic_write(out / "summary.md", markdown(summary, record, complete))
    plot_sweep(table, list(summary["controllers"]), out / "summary.png")  # written atomically
