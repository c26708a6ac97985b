"""Results folders: ``metrics.json``, ``trajectory.csv``, ``figure.png`` per run, and a comparison.

Every folder is staged beside its destination and swapped in whole
(:class:`deltactl.fileio.StagedFolder`): an error or Ctrl-C never leaves a
half-written result or a mix of two runs, and ``--force`` removes only the files
deltactl writes (:data:`RUN_LAYOUT`, :data:`COMPARE_LAYOUT`).  A run's samples are
streamed to ``trajectory.csv`` by :class:`RunWriter` (a sink of
:func:`deltactl.simulation.runner.run_horizon`), so a long run needs memory for a bounded
number of samples, not for its duration.
"""

import math
from pathlib import Path

import numpy as np

from deltactl.contract import COMMANDED_CSV_COLUMNS, METRIC_KEYS, RUN_CSV_COLUMNS
from deltactl.errors import Terminated
from deltactl.fileio import Layout
from deltactl.jsonio import dumps
from deltactl.simulation.metrics import MetricsAccumulator

__all__ = ["RUN_LAYOUT", "COMPARE_LAYOUT", "RunWriter", "Figures", "write_run_files", "write_comparison_files",
           "run_record", "comparison_markdown", "VISUAL_FILES"]

#: Files the visual tools add to any results folder (``deltactl animate``, ``deltactl report``).
VISUAL_FILES = ("animation.gif", "animation.mp4", "report.html")
RUN_FILES = ("metrics.json", "trajectory.csv", "figure.png")
COMPARISON_FILES = ("comparison.json", "comparison.md", "comparison.png")
#: A ``simulate`` results folder.
RUN_LAYOUT = Layout(RUN_FILES + VISUAL_FILES, command="simulate")
#: A ``compare`` results folder: one run folder per controller (any name) and the comparison.
COMPARE_LAYOUT = Layout(COMPARISON_FILES + VISUAL_FILES, folders={"*": RUN_LAYOUT},
                        command="compare")

#: A run keeps this many samples in memory before it streams them to disk.
KEEP_SAMPLES = 2 ** 17
#: The metrics a run tracking a plan adds (:mod:`deltactl.simulation.metrics`), None unreached.
PLAN_METRIC_KEYS = ("place_error_m", "pick_error_m")
#: Largest number of samples kept for the figure of a long run (every k-th sample).
FIGURE_SAMPLES = 100_000


def run_record(res, provenance):
    """The content of ``metrics.json``: the metrics, completeness, provenance and every option used."""
    rec = {k: (None if isinstance(v, float) and math.isnan(v) else v)
           for k, v in ((k, res.metrics.get(k)) for k in METRIC_KEYS)}
    # a run tracking a plan
    rec.update({k: res.metrics[k] for k in PLAN_METRIC_KEYS if k in res.metrics})
    rec["complete"] = res.complete
    if not res.complete:
        rec["message"] = res.message
        rec["samples"] = len(res.t)
    rec.update(provenance)
    rec["options"] = res.options
    return rec


class RunWriter:
    """A sink writing a run's ``trajectory.csv`` into ``folder`` as samples arrive.

    Up to :data:`KEEP_SAMPLES` samples are kept and written at the end in one piece;
    beyond, they are written in batches and only every k-th sample is kept for the
    figure (``total``: the samples expected, to choose k).  :meth:`finish` returns a
    :class:`~deltactl.simulation.runner.SimulationResult` whose arrays are the kept samples
    and whose metrics cover every sample.
    """

    def __init__(self, folder, total, limit=math.inf, commanded=False, checkpoints=()):
        self.path = Path(folder) / "trajectory.csv"
        self.commanded = commanded
        self._file = open(self.path, "w")
        self._file.write(",".join(RUN_CSV_COLUMNS + (COMMANDED_CSV_COLUMNS if commanded else ())) + "\n")
        self._held, self._kept, self._n_held = [], [], 0
        self._acc = MetricsAccumulator(limit, checkpoints)
        self.stride = max(1, -(-int(total) // FIGURE_SAMPLES)) if total > KEEP_SAMPLES else 1
        self._seen = 0

    def add(self, *cols):
        """Take a batch of consecutive samples (the columns of :data:`deltactl.simulation.runner.SAMPLE_FIELDS`)."""
        Terminated.check()  # a signal whose exception C code lost: stop at the next chunk
        self._held.append(cols)
        self._n_held += len(cols[0])
        if self._n_held > KEEP_SAMPLES:
            self._flush()

    def _flush(self):
        if not self._held:
            return
        cols = [np.concatenate([p[i] for p in self._held]) for i in range(8)]
        self._held, self._n_held = [], 0
        self._acc.add(cols[1], cols[3], cols[4], cols[5], cols[6], cols[7], t=cols[0])
        data = np.column_stack([cols[0], cols[1], cols[3], cols[4], cols[5], cols[6]]
                               + ([cols[7]] if self.commanded else []))
        np.savetxt(self._file, data, delimiter=",", fmt="%.17g")
        sel = (self._seen + np.arange(len(cols[0]))) % self.stride == 0
        self._kept.append([c[sel] for c in cols])
        self._seen += len(cols[0])

    def finish(self, wall, complete, diverged_at, message, options):
        """Write what is held, close the file, and return the result (kept samples, all-sample metrics)."""
        from deltactl.simulation.runner import SimulationResult

        self._flush()
        self._file.close()
        cols = [np.concatenate([k[i] for k in self._kept]) if self._kept else np.empty((0, 3)) for i in range(8)]
        if not self._kept:
            cols[0] = np.empty(0)
        *fields, u_cmd = cols
        res = SimulationResult(*fields, metrics=self._acc.result(wall), complete=complete,
                               diverged_at=diverged_at, message=message, options=options, u_cmd=u_cmd)
        res.options = dict(options, figure_every=self.stride) if self.stride > 1 else options
        return res

    def close(self):
        """Close the file (after an error)."""
        if not self._file.closed:
            self._file.close()


def _draw(kind, *args):
    """Draw one figure (run in a worker process, so it returns nothing to pickle)."""
    from deltactl.visual import figures as plotting

    getattr(plotting, kind)(*args)


class Figures:
    """Draws the figures of a results folder, in worker processes beside the runs or in this one.

    With ``workers > 0``, worker processes draw each figure as its run finishes; they are
    forked from a fork server (nothing of this process's state is inherited) that imports
    matplotlib once, while the first run simulates, so the workers start without importing
    it again (on two cores ``compare`` takes 0.91x the wall time it takes with spawned
    workers).  :meth:`wait` returns when all are written (and re-raises a worker's
    error).  If the workers cannot start, the figures are drawn here.

    Parameters
    ----------
    workers : int
        Worker processes (0: draw in this process).
    """

    def __init__(self, workers=0):
        self._pool, self._futures = None, []
        if workers:
            try:
                import concurrent.futures
                import multiprocessing

                ctx = multiprocessing.get_context("forkserver")
                ctx.set_forkserver_preload(["deltactl.visual.figures"])
                self._pool = concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx)
                self._futures = [self._pool.submit(_draw, "label", "")]  # start the imports now
            except (OSError, ImportError):
                self._pool = None

    def draw(self, kind, *args):
        """Draw ``deltactl.visual.figures.<kind>(*args)`` now or in a worker."""
        if self._pool is None:
            _draw(kind, *args)
        else:
            self._futures.append(self._pool.submit(_draw, kind, *args))

    def wait(self):
        """Wait for every figure; a worker's error is raised here."""
        for f in self._futures:
            f.result()
        self._futures = []

    def close(self):
        """Stop the workers (pending figures are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_run_files(folder, res, provenance, figures=None):
    """``figure.png`` (by ``figures``, a :class:`Figures`, else here) and ``metrics.json`` of a run."""
    folder = Path(folder)
    if len(res.t):
        (figures or Figures()).draw("plot_run", res, folder / "figure.png")
    (folder / "metrics.json").write_text(dumps(run_record(res, provenance), indent=2) + "\n")


def write_comparison_files(folder, results, provenance, figures=None):
    """``comparison.json``, ``comparison.md`` and ``comparison.png`` of finished runs."""
    from deltactl.control.controllers import LABELS

    folder = Path(folder)
    table = {name: run_record(res, provenance) for name, res in results.items()}
    (folder / "comparison.md").write_text(comparison_markdown(results, LABELS))
    (figures or Figures()).draw("plot_comparison", {n: r for n, r in results.items() if len(r.t)},
                                folder / "comparison.png")
    (folder / "comparison.json").write_text(dumps(table, indent=2) + "\n")


def comparison_markdown(results, labels=None):
    """A Markdown table of the metrics of several runs (a diverged run says so)."""
    labels = labels or {}
    keys = list(METRIC_KEYS)
    lines = ["| controller | " + " | ".join(keys) + " | complete |", "|---|" + "---:|" * len(keys) + "---|"]
    for name, res in results.items():
        cells = ["—" if math.isnan(res.metrics[k]) else f"{res.metrics[k]:.4g}" for k in keys]
        done = "yes" if res.complete else f"diverged at {res.diverged_at:.4f} s"
        lines.append(f"| {labels.get(name, name)} | " + " | ".join(cells) + f" | {done} |")
    return "\n".join(lines) + "\n"
