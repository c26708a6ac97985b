"""Monte-Carlo robustness sweeps: every controller on every sampled model error, payload and disturbance.

Each sample ``i`` draws, from ``numpy.random.default_rng([seed, i])`` and in this
order, five mismatch factors (m1, m2, mP, I1, I2, independently uniform in the
mass-mismatch range; the controllers' model parameter is the paper robot's times
its factor), a disturbance scale (uniform; it multiplies the paper's joint
disturbance ``[sin 20t, cos 20t, sin 20t]`` N m) and a payload (uniform, kg; added
to the robot's platform mass mP, unknown to the controllers).  A sample's draws
therefore depend only on ``seed`` and ``i``, never on how the work is split.
Every controller runs every sample (a paired comparison).

The work goes out in batches of samples (all controllers per sample), handed out
lazily (a sweep of 10^8 samples holds one batch at a time), to a Dask cluster:
by default a :class:`distributed.LocalCluster` with one single-threaded worker
process per core, or an existing cluster given by its scheduler address (its
workers must be able to import ``deltactl``), or in-process
(``scheduler="serial"``).  Every wait on a scheduler is bounded
(:class:`Timeouts`: 10 s to connect, 10 s for its answer, 30 s for a worker).
Each worker process loads the compiled model and builds the
:class:`~deltactl.simulation.horizon.Horizon` once.  Workers of an existing cluster run
about 20 % faster when started with ``MALLOC_MMAP_THRESHOLD_=33554432`` in their
environment (see :data:`MALLOC_MMAP_THRESHOLD`; LocalClusters made here get it).

Output folder ``DIR`` (it may hold nothing else; results of ``simulate`` or
``compare`` there are refused):

``sweep.json``
    The sweep's options (and the model's source hash); a rerun with the same
    ``DIR`` must give the same options.
``samples.csv``
    One row per sample and controller (:data:`CSV_COLUMNS`), appended a whole
    batch at a time (one write, then fsync), so an interrupted sweep resumes by
    rerunning the same command: samples already in the file are skipped.  Rows
    of a diverged run hold the metrics of the samples before the divergence,
    ``diverged = 1`` and ``diverged_at_s``.
``summary.md``, ``summary.png``
    Regenerated from all rows at the end: median, 5th/95th percentile and worst
    case of every metric per controller (a diverged run counts as worse than any
    finite value), the fraction of samples each controller wins on RMS joint
    error, and the distributions.

Modules: :mod:`.draws` (a sample's draws and a batch's runs), :mod:`.store` (the
folder, ``samples.csv`` and resume), :mod:`.record` (``sweep.json``),
:mod:`.execution` and :mod:`.probe` (serial, LocalCluster, scheduler), :mod:`.summary`
(statistics and Markdown), :func:`deltactl.sweep.figure.plot_sweep` (``summary.png``), :mod:`.runner`
(:func:`run_sweep`).
"""

from deltactl.sweep.draws import DRAW_COLUMNS, draw_sample, run_batch, warm
from deltactl.sweep.execution import DEFAULT_TIMEOUTS, MALLOC_MMAP_THRESHOLD, Timeouts, local_client
from deltactl.sweep.options import parse_range
from deltactl.sweep.runner import DEFAULT_BATCH_SIZE, run_sweep
from deltactl.sweep.store import CSV_COLUMNS, SWEEP_FILES, read_samples
from deltactl.sweep.summary import summarize

__all__ = [
    "run_sweep", "run_batch", "draw_sample", "parse_range", "read_samples", "summarize", "local_client",
    "Timeouts", "DEFAULT_TIMEOUTS", "CSV_COLUMNS", "DRAW_COLUMNS", "SWEEP_FILES", "DEFAULT_BATCH_SIZE",
    "MALLOC_MMAP_THRESHOLD", "warm",
]
_warm = warm  # the name bench/bench_sweep.py uses
