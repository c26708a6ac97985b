"""Where a sweep runs: Dask equals serial bit for bit; every wait on a scheduler is bounded and one line."""

import contextlib
import http.server
import socket
import threading
import time

import pytest

from deltactl import sweep
from deltactl.errors import SchedulerError
from deltactl.sweep import draws, execution
from deltactl.sweep.probe import probe_scheduler
from tests.sweep_support import (
    FAST,
    InProcessScheduler,
    cli,
    one_line_error,
    reference,
    rows,
    stub_figure,
)

SHORT = dict(connect=2, handshake=1, workers=1)  # s: the bounds the tests wait for


@pytest.fixture(autouse=True)
def _no_figure(monkeypatch):
    """summary.png is tested with the folder's files; here it would only cost time."""
    stub_figure(monkeypatch)


@pytest.fixture(scope="module")
def cluster():
    """A real LocalCluster with two single-threaded worker processes, shared by this module's tests."""
    with sweep.local_client(workers=2) as client:
        assert len(client.nthreads()) == 2
        yield client


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """An uninterrupted serial sweep of 7 samples x 3 controllers: the reference."""
    out = tmp_path_factory.mktemp("serial")
    return out, reference(out)


@pytest.fixture(scope="module")
def scheduler():
    """A real distributed.Scheduler in this process, no workers unless a test adds them."""
    s = InProcessScheduler()
    yield s
    s.close()


@pytest.fixture
def no_workers(scheduler):
    """The in-process scheduler, its workers (if a test adds any) closed after the test."""
    yield scheduler
    scheduler.stop_workers()


@pytest.fixture
def http_server():
    """A plain HTTP server on a free port: accepts connections, never speaks Dask."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"tcp://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()


def test_local_cluster_equals_serial_bit_for_bit(serial, cluster, tmp_path, monkeypatch):
    """The default scheduler (a new LocalCluster, here the module's shared one of two worker processes)."""
    asked = []

    @contextlib.contextmanager
    def shared(workers=None):
        asked.append(workers)
        yield cluster

    monkeypatch.setattr(execution, "local_client", shared)
    out, _ = serial
    summary = sweep.run_sweep(tmp_path, samples=7, scheduler=None, workers=2, batch_size=2, **FAST)
    assert asked == [2] and summary["complete"]
    assert rows(tmp_path) == rows(out)


def test_scheduler_address_equals_serial_and_resumes(serial, cluster, tmp_path):
    """--scheduler ADDRESS; an interrupted sweep (one batch, then a torn write) resumes to the same rows."""
    out, _ = serial
    address = cluster.scheduler.address
    part = sweep.run_sweep(tmp_path, samples=7, scheduler=address, batch_size=2, max_batches=1, **FAST)
    assert not part["complete"] and part["done"] == part["new"] == 2
    with open(tmp_path / "samples.csv", "a") as f:  # a write cut short by the interruption
        f.write("5,ctc,0.93,1.1")
    again = sweep.run_sweep(tmp_path, samples=7, scheduler=address, batch_size=2, **FAST)
    assert again["complete"] and again["new"] == 5
    assert rows(tmp_path) == rows(out)


def test_client_instance_and_a_truncated_file_resume(serial, cluster, tmp_path):
    """Truncating samples.csv to a batch boundary, then rerunning on a given Client, completes it."""
    out, _ = serial
    sweep.run_sweep(tmp_path, samples=7, scheduler="serial", batch_size=3, max_batches=1, **FAST)
    s = sweep.run_sweep(tmp_path, samples=7, scheduler=cluster, **FAST)
    assert s["new"] == 4 and rows(tmp_path) == rows(out)


def test_a_plain_http_server_fails_within_the_timeout(http_server, tmp_path, capsys):
    t0 = time.monotonic()
    with pytest.raises(SchedulerError) as info:
        sweep.run_sweep(tmp_path / "sw", samples=2, scheduler=http_server, timeouts=SHORT, **FAST)
    assert time.monotonic() - t0 < 1 + 5
    msg = str(info.value)
    assert msg.startswith(f"{http_server} accepted the connection but did not answer as a Dask scheduler "
                          "within 1 s; check that it is the scheduler's address")
    assert not (tmp_path / "sw").exists()
    code, _, err = cli(capsys, "--scheduler", http_server, "--scheduler-timeout", "1", "--duration", "0.05",
                       "--out", tmp_path / "sw")
    one_line_error(code, err, http_server, "did not answer as a Dask scheduler within 1 s")


def test_nothing_listening_fails_within_the_timeout():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(SchedulerError, match=rf"cannot connect to the Dask scheduler at tcp://127.0.0.1:{port} "
                                             r"within 0.5 s \(connection refused\); check that the scheduler"):
        probe_scheduler(f"tcp://127.0.0.1:{port}", connect_s=0.5, handshake_s=0.5)
    assert time.monotonic() - t0 < 0.5 + 2


def test_a_scheduler_without_workers_fails_within_the_timeout(no_workers, tmp_path, capsys):
    address = no_workers.address
    t0 = time.monotonic()
    with pytest.raises(SchedulerError) as info:
        sweep.run_sweep(tmp_path / "sw", samples=2, scheduler=address, timeouts=SHORT, **FAST)
    assert time.monotonic() - t0 < 1 + 5
    assert str(info.value) == (f"scheduler at {address} has no workers (waited 1 s); start workers with "
                               f"`dask worker {address}`")
    code, _, err = cli(capsys, "--scheduler", address, "--scheduler-timeout", "1", "--duration", "0.05",
                       "--out", tmp_path / "sw")
    one_line_error(code, err, f"scheduler at {address} has no workers (waited 1 s)")


def test_a_worker_address_is_not_a_scheduler(no_workers):
    no_workers.add_worker()
    worker = no_workers.workers[0].address
    with pytest.raises(SchedulerError, match=f"{worker} is a Dask Worker, not a scheduler"):
        probe_scheduler(worker, 2, 2)
    assert probe_scheduler(no_workers.address, 2, 2)["type"] == "Scheduler"


def _gated(mp, release, fail_at=None, stop_from=1):
    """Patch the draws the in-process worker makes: sample ``fail_at`` raises OSError, samples from
    ``stop_from`` on wait for ``release`` and then fail (so an abandoned task runs no simulation)."""
    real = draws.draw_sample

    def draw(seed, i, *ranges):
        if i == fail_at:
            raise OSError("disk full")
        if i >= stop_from:
            release.wait(30)
            raise RuntimeError("the test is over")
        return real(seed, i, *ranges)

    mp.setattr(draws, "draw_sample", draw)


def _wait_for_rows(path, n, timeout=30):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and len(path.read_text().splitlines()) > n:
            return
        time.sleep(0.01)
    raise AssertionError(f"{path} never got {n} rows")


def test_workers_lost_mid_sweep_end_in_one_line_and_the_rows_stay(serial, no_workers, tmp_path):
    release = threading.Event()
    no_workers.add_worker()
    out = tmp_path / "sw"

    def stop_after_sample_0():
        _wait_for_rows(out / "samples.csv", 3)
        no_workers.stop_workers()

    killer = threading.Thread(target=stop_after_sample_0, daemon=True)
    killer.start()
    with pytest.MonkeyPatch.context() as mp:
        _gated(mp, release, stop_from=1)
        try:
            with pytest.raises(SchedulerError) as info:
                sweep.run_sweep(out, samples=7, batch_size=1, scheduler=no_workers.address, timeouts=SHORT,
                                **FAST)
        finally:
            release.set()
            killer.join(30)
    msg = str(info.value)
    assert msg.startswith(f"scheduler at {no_workers.address} has had no workers for 1 s (they left during the "
                          f"sweep); start workers with `dask worker {no_workers.address}`; ")
    assert msg.endswith(f"{out / 'samples.csv'} keeps the 1 sample done: rerun the same command to resume")
    s = sweep.run_sweep(out, samples=7, scheduler="serial", **FAST)
    assert s["new"] == 6 and rows(out) == rows(serial[0])


def test_a_failing_batch_is_one_line_and_the_finished_batches_stay(serial, no_workers, tmp_path):
    release = threading.Event()
    no_workers.add_worker()
    out = tmp_path / "sw"
    with pytest.MonkeyPatch.context() as mp:
        _gated(mp, release, fail_at=2, stop_from=3)
        try:
            with pytest.raises(SchedulerError) as info:
                sweep.run_sweep(out, samples=7, batch_size=1, scheduler=no_workers.address, timeouts=SHORT,
                                **FAST)
        finally:
            release.set()
    assert str(info.value).startswith(f"the batch of sample 2 failed on the cluster at {no_workers.address} "
                                      "(OSError: disk full); ")
    assert sorted(set(sweep.read_samples(out / "samples.csv")["sample"])) == [0, 1]
    s = sweep.run_sweep(out, samples=7, scheduler="serial", **FAST)
    assert s["new"] == 5 and rows(out) == rows(serial[0])


def test_batches_are_named_in_messages_as_they_are():
    assert execution._describe([7]) == "sample 7"
    assert execution._describe([40, 41, 42]) == "samples 40-42"
    assert execution._describe([3, 5, 9]) == "3 samples from 3 to 9"


def test_timeouts_take_one_number_or_each_bound():
    t = execution.as_timeouts(None)
    assert (t.connect, t.handshake, t.workers) == (10.0, 10.0, 30.0) and t == sweep.DEFAULT_TIMEOUTS
    assert execution.as_timeouts(3) == sweep.Timeouts(3.0, 3.0, 3.0)
    assert execution.as_timeouts({"workers": 60}) == sweep.Timeouts(10.0, 10.0, 60.0)
    assert execution.as_timeouts(sweep.Timeouts(1, 2, 3)) == sweep.Timeouts(1.0, 2.0, 3.0)
