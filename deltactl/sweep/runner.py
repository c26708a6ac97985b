"""``run_sweep``: check the options and the folder, run the batches still to run, write the summary."""

import contextlib
import functools
import importlib
import math
import sys
import threading
import time
from pathlib import Path

from deltactl.contract import SHARED
from deltactl.control.controllers import make_controller
from deltactl.errors import InvalidInput, SchedulerError, Terminated
from deltactl.fileio import writer_lock
from deltactl.model.params import Params
from deltactl.simulation.lockstep import LANES
from deltactl.sweep import execution, store
from deltactl.sweep.draws import REAL_RANGES, batches, horizon_for
from deltactl.sweep.options import parse_controllers, parse_range, parse_scheduler, seconds
from deltactl.sweep.summary import mark_running, summarize, write_summary
from deltactl.validation import choice, integer, positive

__all__ = ["run_sweep", "DEFAULT_BATCH_SIZE", "tail_batch_size"]

#: Largest number of samples in one batch (each batch runs every controller on each of its samples):
#: eight lockstep groups of deltactl.simulation.lockstep.LANES = 4 lanes.
DEFAULT_BATCH_SIZE = 32
_DRAWS = ("numpy.random.default_rng([seed, sample]): uniform factors of m1, m2, mP, I1, I2, "
          "then the disturbance scale, the payload (kg), the Coulomb friction (N m), the rotor inertia "
          "(kg m^2) and the angle noise (rad)")


def _options(samples, controllers, mass_mismatch, disturbance_scale, payload, seed, scheduler, duration, h,
             batch_size, workers, max_batches, timeouts, real=None, mode="continuous", control_rate=1000.0):
    """Every option checked and converted (one-line InvalidInput otherwise), as a dict."""
    real = {k: parse_range(v, k.replace("_", " "), 0.0) for k, v in (real or {}).items()}
    unknown = set(real) - set(REAL_RANGES)
    if unknown:
        raise InvalidInput(f"no sweep range {', '.join(sorted(unknown))}; choose from {', '.join(REAL_RANGES)}")
    real = {k: real.get(k, (0.0, 0.0)) for k in REAL_RANGES}
    mode = choice(mode, "mode", ("continuous", "sampled"))
    if real["noise"][1] > 0 and mode != "sampled":
        raise InvalidInput("a noise range needs the sampled mode (--mode sampled): the law sees measurements there")
    opt = dict(**real, mode=mode, control_rate=positive(control_rate, "control_rate"),
        samples=integer(samples, "samples", minimum=1), controllers=parse_controllers(controllers),
        mass_mismatch=parse_range(mass_mismatch, "mass mismatch", 0.0, strict=True),
        disturbance_scale=parse_range(disturbance_scale, "disturbance scale", 0.0),
        payload=parse_range(payload, "payload", 0.0), seed=integer(seed, "seed", minimum=0),
        duration=seconds(duration, "duration"), h=seconds(h, "h"),
        batch_size=None if batch_size is None else integer(batch_size, "batch size", minimum=1),
        workers=None if workers is None else integer(workers, "workers", minimum=1),
        max_batches=None if max_batches is None else integer(max_batches, "max_batches", minimum=0),
        scheduler=parse_scheduler(scheduler), timeouts=execution.as_timeouts(timeouts))
    if opt["workers"] is not None and opt["scheduler"] is not None:
        where = opt["scheduler"] if isinstance(opt["scheduler"], str) else "given as a Client"
        raise InvalidInput(f"workers applies to the LocalCluster the sweep starts, not to scheduler {where!r}")
    return opt


def _record(opt):
    """The sweep's config (what a worker needs) and its record (``sweep.json``)."""
    from deltactl._version import __version__
    from deltactl.jsonio import versions

    robot, _ = horizon_for(opt["duration"], opt["h"], opt["mode"], opt["control_rate"])  # checked before any worker
    config = {"controllers": list(opt["controllers"]),
              **{k: list(opt[k]) for k in ("mass_mismatch", "disturbance_scale", "payload", *REAL_RANGES)},
              "seed": opt["seed"], "duration": opt["duration"], "h": opt["h"], "mode": opt["mode"],
              "control_rate": opt["control_rate"]}
    record = {**config, "samples": opt["samples"],
              "gains": {name: make_controller(name).describe() for name in opt["controllers"]},
              "source_hash": robot.library.manifest.get("source_hash"),
              "deltactl_version": __version__, "draws": _DRAWS, "versions": versions()}
    config["source_hash"] = record["source_hash"]  # workers check that they run the same model
    return config, record


def tail_batch_size(left, slots):
    """The next batch's size with ``left`` samples still to hand out on ``slots`` worker threads.

    About two batches a slot, at least :data:`~deltactl.simulation.lockstep.LANES` (or what is
    left) and at most :data:`DEFAULT_BATCH_SIZE`; above ``LANES`` a multiple of it, so every
    lockstep group of a batch is full (a batch of 25 would run 7 groups of 4 lanes, 28 lanes'
    work).  Sized anew for each batch, the batches shrink toward the end of a sweep (on two
    workers, 1,000 samples go out as 28 of 32, then 24, 20, 12, 12, 8 and seven of 4), so the
    last ones finish together instead of one worker running a whole batch while the other waits.
    """
    size = -(-left // (2 * slots))
    if size > LANES:
        size -= size % LANES
    return max(min(DEFAULT_BATCH_SIZE, size), min(left, LANES))


def _then(items, fn):
    """``items``, then ``fn()`` once they are all handed out."""
    yield from items
    fn()


def _import_figure_code():
    """Import what draws ``summary.png`` (matplotlib: about 0.5 s) on a thread of its own.

    Started when the last batch has been handed to the workers: the import then overlaps the
    last batches, when a core is about to fall idle, instead of following them.
    """
    threading.Thread(target=importlib.import_module, args=("deltactl.sweep.figure",), daemon=True,
                     name="deltactl-figure-import").start()


def _results(stack, opt, config, client, done):
    """The iterator of ``(batch, rows)``, lazily over the samples not in ``done``."""
    if client is None:
        size = opt["batch_size"] or DEFAULT_BATCH_SIZE
        results = execution.serial_batches(config, batches(opt["samples"], done, size))
    else:
        slots = max(1, sum(client.nthreads(callback_timeout=opt["timeouts"].handshake).values()))
        size = opt["batch_size"] or functools.partial(tail_batch_size, slots=slots)
        handed = _then(batches(opt["samples"], done, size), _import_figure_code)
        results = execution.dask_batches(client, config, handed, opt["timeouts"])
    stack.callback(results.close)
    return results


def _progress(stack, opt, done, run, progress):
    """The tqdm bar on stderr (shown only on a terminal, and only if there is work to do)."""
    from tqdm import tqdm

    return stack.enter_context(tqdm(
        total=opt["samples"], initial=len(done), unit="sample", desc="sweep", file=sys.stderr,
        disable=None if progress and run else True, dynamic_ncols=True, smoothing=0.05))


def _run(out, opt, config, record, progress):
    """Run the batches still to run; return (samples done, samples run now, seconds running)."""
    csv_path = out / "samples.csv"
    done = store.prepare(out, record, write=False)  # refuse a conflicting folder before any work
    run = opt["max_batches"] != 0 and len(done) < opt["samples"]
    new, run_s = 0, 0.0
    with contextlib.ExitStack() as stack:
        client = None
        if run and opt["scheduler"] != "serial":
            client = stack.enter_context(execution.dask_client(opt["scheduler"], opt["workers"], opt["timeouts"]))
        done = store.prepare(out, record, write=True)
        if not run:
            return done, new, run_s
        mark_running(out, done, record)  # the old summary describes fewer rows than will be there
        results = _results(stack, opt, config, client, done)
        bar = _progress(stack, opt, done, run, progress)
        t_run = time.perf_counter()
        try:
            for k, (batch, rows) in enumerate(results, 1):
                Terminated.check()  # a signal whose exception C code lost
                store.append_rows(csv_path, rows)
                done.update(batch)
                new += len(batch)
                bar.update(len(batch))
                if opt["max_batches"] is not None and k >= opt["max_batches"]:
                    break
        except SchedulerError as exc:
            n = len(done)
            raise SchedulerError(f"{exc}; {csv_path} keeps the {n} sample{'s' * (n != 1)} done: rerun the "
                                 "same command to resume") from exc
        run_s = time.perf_counter() - t_run
    return done, new, run_s


def run_sweep(out, samples=1000, controllers=("ctc", "smc", "nnsmc"), mass_mismatch=(0.7, 1.3),
              disturbance_scale=(0.0, 2.0), payload=(0.0, 0.5), seed=0, scheduler=None, duration=2.0,
              h=1e-4, batch_size=None, workers=None, progress=True, max_batches=None, timeouts=None,
              coulomb_friction=(0.0, 0.0), rotor_inertia=(0.0, 0.0), noise=(0.0, 0.0), mode="continuous",
              control_rate=1000.0, model=None):
    """Run (or resume) a Monte-Carlo sweep into the folder ``out``; return its summary.

    Parameters
    ----------
    out : str or path
        Results folder: absent, empty, or holding the same sweep (resumed).
    samples : int
        Number of samples (>= 1); every controller runs each.  A resumed sweep
        may grow (never shrink).  Samples are handed out a batch at a time, so
        10^8 costs no more memory than 10.
    controllers : str or sequence of str
        Names from ``ctc``, ``smc``, ``nnsmc`` (a string separates them by commas).
    mass_mismatch : (lo, hi) or "lo:hi"
        Range of the model factors of m1, m2, mP, I1, I2 (dimensionless, > 0); with ``model``,
        of the robot's factors.
    model : Params, optional
        The controllers' model, fixed (``--model``; recorded in ``sweep.json`` as ``model``,
        ``null`` for an infinite limit): the factors then draw robots around the paper's.
    disturbance_scale : (lo, hi) or "lo:hi"
        Range of the scale of the joint disturbance ``[sin 20t, cos 20t, sin 20t]``
        N m (dimensionless, >= 0).
    payload : (lo, hi) or "lo:hi"
        Range of the extra platform mass of the robot, kg (>= 0).
    coulomb_friction, rotor_inertia, noise : (lo, hi) or "lo:hi"
        Ranges of the robot's Coulomb friction (N m), rotor inertia (kg m^2) and the angle
        noise (rad; sampled mode only), all unknown to the controllers (default none).
    mode : {"continuous", "sampled"}
        Where the law runs (default continuous); ``control_rate`` (Hz) in sampled mode.
    seed : int
        Seed of every draw (>= 0).
    scheduler : None, "local", "serial", str or distributed.Client
        None/"local": a new LocalCluster, ``workers`` single-threaded processes;
        "serial": in this process, without Dask; an address
        (``tcp://host:8786``): an existing cluster; a Client: use it as it is.
    duration : float
        Simulated time of each run (s).
    h : float
        RK4 step (s); ``duration`` must be a multiple of it.
    batch_size : int, optional
        Samples per batch (default: up to :data:`DEFAULT_BATCH_SIZE`, fewer for
        short sweeps so that every worker gets work).  Results do not depend on it.
    workers : int, optional
        Worker processes of the LocalCluster (default: one per core).
    progress : bool
        Show a tqdm progress bar on stderr (only when it is a terminal).
    max_batches : int, optional
        Stop after this many batches (a partial sweep, resumed by the next call).
    timeouts : None, float, dict or Timeouts, optional
        Bounds on the waits for a scheduler (s): ``connect`` (default 10),
        ``handshake`` (10) and ``workers`` (30); one number sets all three.  See
        :class:`~deltactl.sweep.execution.Timeouts`.

    Returns
    -------
    dict
        ``out``, ``samples``, ``done`` (samples in samples.csv), ``new`` (run by
        this call), ``complete``, ``elapsed_s`` (s, the whole call), ``run_s`` (s,
        from the first batch sent to the last written), ``files``, and the
        statistics of :func:`~deltactl.sweep.summary.summarize`.

    Raises
    ------
    InvalidInput
        One line, for invalid options, or a folder that is not this sweep's.
    FolderBusy
        If another process is running a sweep (or any deltactl command) into ``out``.
    SchedulerError
        One line, for a scheduler that cannot be reached, does not answer, has
        no workers in time, or loses them; and for a batch that fails on the
        cluster (the finished batches stay in ``samples.csv``).
    """
    t0 = time.perf_counter()
    opt = _options(samples, controllers, mass_mismatch, disturbance_scale, payload, seed, scheduler, duration, h,
                   batch_size, workers, max_batches, timeouts,
                   dict(coulomb_friction=coulomb_friction, rotor_inertia=rotor_inertia, noise=noise), mode,
                   control_rate)
    config, record = _record(opt)
    if model is not None:
        if not isinstance(model, Params):
            raise InvalidInput("model must be a deltactl.Params (the controllers' model)")
        differ = [n for n in SHARED if getattr(model, n) != getattr(Params.paper(), n)]
        if differ:
            raise InvalidInput(f"the sweep's robots are the paper's: the model must share their "
                               f"geometry, gravity and drive; its {', '.join(differ)} differ")
        values = {k: (v if math.isfinite(v) else None) for k, v in model.as_dict().items()}
        config["model"] = record["model"] = values
    out = Path(out)
    with writer_lock(out, f"deltactl sweep --out {out}"):  # one sweep at a time appends here
        _build_lockstep(config)
        done, new, run_s = _run(out, opt, config, record, progress)
        complete = len(done) == opt["samples"]
        csv_path = out / "samples.csv"
        if complete:
            store.sort_rows(csv_path)
        table = store.read_samples(csv_path)
        summary = summarize(table, opt["controllers"])
        write_summary(out, summary, table, record, complete)
    summary.update(out=str(out), samples=opt["samples"], done=len(done), new=new, complete=complete,
                   elapsed_s=time.perf_counter() - t0, run_s=run_s,
                   files=[str(out / f) for f in store.SWEEP_FILES])
    return summary


def _build_lockstep(config):
    """Compile the lockstep loops the batches will use here, once, before any worker needs them."""
    if config.get("engine", "lockstep") == "lockstep":
        from deltactl.model.library import load_library
        from deltactl.simulation.lockstep import lockstep_loop

        for name in config["controllers"]:
            lockstep_loop(load_library(), name, mode=config.get("mode", "continuous"))
