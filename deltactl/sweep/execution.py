"""Where the batches run: in this process, on a new LocalCluster, or on a Dask scheduler's workers.

Every wait on a scheduler is bounded (:class:`Timeouts`): reaching it, its
answer to a first request, workers to appear, and, during the sweep, workers to
come back after the last one left.  Each bound ends in a one-line
:class:`~deltactl.errors.SchedulerError` naming the address and what to check.
"""

import asyncio
import concurrent.futures
import contextlib
import dataclasses
import os
import queue as _queue
import time

from deltactl.errors import DeltactlError, InvalidInput, SchedulerError
from deltactl.sweep.draws import run_batch
from deltactl.sweep.probe import probe_scheduler
from deltactl.validation import positive

__all__ = ["Timeouts", "DEFAULT_TIMEOUTS", "as_timeouts", "MALLOC_MMAP_THRESHOLD", "local_client", "cpu_count",
           "dask_client", "serial_batches", "dask_batches"]


@dataclasses.dataclass(frozen=True)
class Timeouts:
    """Bounds on the waits for a Dask scheduler (s).

    Attributes
    ----------
    connect : float
        Reaching the scheduler's address (default 10 s; refused connections are retried until then).
    handshake : float
        The scheduler's answer once connected, and to each request during the sweep (default 10 s).
    workers : float
        At least one worker: at the start, and again whenever every worker has left (default 30 s).
    """

    connect: float = 10.0
    handshake: float = 10.0
    workers: float = 30.0


DEFAULT_TIMEOUTS = Timeouts()


def as_timeouts(value):
    """:class:`Timeouts` from None (the defaults), one number (s, every bound) or a dict / Timeouts.

    Raises
    ------
    InvalidInput
        A bound that is not a positive number, or an unknown key.
    """
    if value is None:
        return DEFAULT_TIMEOUTS
    if isinstance(value, Timeouts):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        names = [f.name for f in dataclasses.fields(Timeouts)]
        unknown = [k for k in value if k not in names]
        if unknown:
            raise InvalidInput(f"timeouts: unknown bound {unknown[0]!r}; give any of {', '.join(names)}")
        return Timeouts(**{k: positive(v, f"timeouts[{k!r}]") for k, v in value.items()})
    t = positive(value, "scheduler timeout")
    return Timeouts(t, t, t)


#: glibc's mmap threshold set in LocalCluster workers (bytes).  Dask starts workers with
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which also freezes the mmap threshold at 128 kB: every
#: multi-MB array of a run is then mmapped and unmapped, ~20,000 page faults and ~20 % of the
#: run's time.  With 32 MB (glibc's maximum) the arrays come from the heap.
MALLOC_MMAP_THRESHOLD = 32 * 1024 * 1024


def cpu_count():
    """Cores this process may run on (at least 1)."""
    count = getattr(os, "process_cpu_count", os.cpu_count)()
    return max(1, count or 1)


@contextlib.contextmanager
def local_client(workers=None):
    """A ``distributed.Client`` of a new LocalCluster for sweeps; closes both on exit.

    Parameters
    ----------
    workers : int, optional
        Single-threaded worker processes (default one per core).  The cluster has
        no dashboard (its scheduler's HTTP routes take a free port) nor worker
        profiler, logs at ERROR level (stopping a sweep early cancels tasks
        without printing them) and :data:`MALLOC_MMAP_THRESHOLD` in the workers'
        environment.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    key = "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_"
    # No statistical profiler in the workers: it samples their threads every 10 ms, CPU the
    # batches would use, for a dashboard the cluster does not have.
    with dask.config.set({key: MALLOC_MMAP_THRESHOLD, "distributed.worker.profile.enabled": False}):
        # No dashboard; the scheduler's HTTP routes on a free port (by default they take 8787 and
        # warn when another cluster holds it).
        cluster = LocalCluster(n_workers=workers or cpu_count(), threads_per_worker=1, processes=True,
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        yield client


def _wait_for_workers(client, address, timeouts):
    """Wait up to ``timeouts.workers`` s for a worker; a one-line SchedulerError otherwise."""
    try:
        client.wait_for_workers(1, timeout=timeouts.workers)
    except (TimeoutError, OSError):
        raise SchedulerError(f"scheduler at {address} has no workers (waited {timeouts.workers:g} s); "
                             f"start workers with `dask worker {address}`") from None


@contextlib.contextmanager
def dask_client(scheduler, workers=None, timeouts=DEFAULT_TIMEOUTS):
    """A ``distributed.Client`` with at least one worker; the caller's, or one this function closes.

    Parameters
    ----------
    scheduler : None, str or distributed.Client
        None: a new LocalCluster of ``workers`` processes (:func:`local_client`);
        an address: that scheduler, checked first within ``timeouts``
        (:func:`~deltactl.sweep.probe.probe_scheduler`); a Client: used as it is.
    workers : int, optional
        LocalCluster worker processes.
    timeouts : Timeouts

    Raises
    ------
    SchedulerError
        The scheduler cannot be reached, does not answer, or has no workers in time.
    """
    from distributed import Client

    if scheduler is None:
        with local_client(workers) as client:
            yield client
        return
    if isinstance(scheduler, Client):
        _wait_for_workers(client=scheduler, address=scheduler.scheduler.address, timeouts=timeouts)
        yield scheduler
        return
    probe_scheduler(scheduler, timeouts.connect, timeouts.handshake)
    try:
        client = Client(scheduler, timeout=f"{timeouts.connect}s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise SchedulerError(f"cannot connect to the Dask scheduler at {scheduler}: {first}") from None
    with client:
        _wait_for_workers(client, scheduler, timeouts)
        yield client


def serial_batches(config, batches):
    """Yield ``(batch, rows)`` for each batch, run in this process (:func:`~deltactl.sweep.draws.run_batch`)."""
    for batch in batches:
        yield batch, run_batch(config, batch)


def _describe(batch):
    """``sample 3``, ``samples 40-59`` or ``4 samples from 3 to 9``: a batch (ascending indices) for messages."""
    if len(batch) == 1:
        return f"sample {batch[0]}"
    if batch[-1] - batch[0] == len(batch) - 1:
        return f"samples {batch[0]}-{batch[-1]}"
    return f"{len(batch)} samples from {batch[0]} to {batch[-1]}"


def _outcome(fut, batch, address, timeout):
    """The rows of a finished future (fetched within ``timeout`` s), or the one-line error of a failed one."""
    if fut.status == "finished":
        try:
            return fut.result(timeout=timeout)
        except (OSError, TimeoutError, asyncio.CancelledError, concurrent.futures.CancelledError) as exc:
            raise SchedulerError(f"lost the connection to the scheduler at {address} while fetching the rows of "
                                 f"{_describe(batch)} ({type(exc).__name__}); check that the scheduler and its "
                                 "workers are still running") from None
    if fut.status == "cancelled":
        if fut.client.status != "running":
            raise SchedulerError(f"lost the connection to the scheduler at {address} during the batch of "
                                 f"{_describe(batch)}; check that the scheduler is still running")
        raise SchedulerError(f"the batch of {_describe(batch)} was cancelled by the scheduler at {address} "
                             "(was the cluster restarted?)")
    exc = fut.exception()
    if isinstance(exc, DeltactlError):
        raise exc  # already one line saying what to do (e.g. a worker with another compiled model)
    first = (str(exc).strip().splitlines() or [""])[0]
    raise SchedulerError(f"the batch of {_describe(batch)} failed on the cluster at {address} "
                         f"({type(exc).__name__}{': ' + first if first else ''})") from exc


class _Watch:
    """Checks, between batches, that the scheduler answers and has had a worker recently."""

    def __init__(self, client, address, timeouts, poll):
        self.client, self.address, self.timeouts, self.poll = client, address, timeouts, poll
        self.seen = self.checked = time.monotonic()

    def __call__(self):
        now = time.monotonic()
        if now - self.checked < self.poll:
            return
        self.checked = now
        try:
            n = len(self.client.nthreads(callback_timeout=self.timeouts.handshake))
        except (TimeoutError, OSError) as exc:
            raise SchedulerError(f"lost the scheduler at {self.address}: no answer within "
                                 f"{self.timeouts.handshake:g} s ({type(exc).__name__})") from None
        if n:
            self.seen = now
        elif now - self.seen > self.timeouts.workers:
            raise SchedulerError(f"scheduler at {self.address} has had no workers for "
                                 f"{self.timeouts.workers:g} s (they left during the sweep); start workers "
                                 f"with `dask worker {self.address}`")


def dask_batches(client, config, batches, timeouts=DEFAULT_TIMEOUTS, fn=run_batch, poll=1.0):
    """Yield ``(batch, rows)`` as batches finish on ``client``'s workers, about two per worker thread queued.

    Parameters
    ----------
    client : distributed.Client
    config : dict
        The sweep's options, as :func:`~deltactl.sweep.draws.run_batch` takes them.
    batches : iterator of list of int
        Consumed lazily: only the batches in flight exist at a time.
    timeouts : Timeouts
        ``handshake`` bounds each request to the scheduler, ``workers`` the time
        without any worker.
    fn : callable
        ``fn(config, batch) -> rows``, run on the workers.
    poll : float
        Seconds between checks of the scheduler while no batch finishes.

    Raises
    ------
    SchedulerError
        A batch failed or was cancelled, the scheduler stopped answering, or no
        worker was left for ``timeouts.workers``; the batches yielded before are
        unaffected.  A :class:`~deltactl.errors.DeltactlError` raised on a worker
        is re-raised as it is.
    """
    address = client.scheduler.address
    slots = max(1, sum(client.nthreads(callback_timeout=timeouts.handshake).values()))
    pending, queue, finished = {}, iter(batches), _queue.SimpleQueue()

    def submit(batch):
        fut = client.submit(fn, config, batch, pure=False)
        pending[fut] = batch
        fut.add_done_callback(finished.put)  # called from another thread when it finishes, errs or is cancelled

    watch = _Watch(client, address, timeouts, poll)
    for batch in (b for _, b in zip(range(2 * slots), queue)):
        submit(batch)
    try:
        while pending:
            try:
                fut = finished.get(timeout=poll)
            except _queue.Empty:
                watch()
                continue
            batch = pending.pop(fut)
            rows = _outcome(fut, batch, address, timeouts.handshake)
            nxt = next(queue, None)
            if nxt is not None:
                submit(nxt)
            yield batch, rows
            watch()
    finally:
        if pending:
            with contextlib.suppress(Exception):
                client.cancel(list(pending))
