"""Helpers of the sweep tests: short runs, rows without wall times, the CLI in-process, a scheduler in a thread."""

import asyncio
import re
import threading
from pathlib import Path

from deltactl import sweep
from deltactl.cli import main

#: Short runs (0.05 s = 500 RK4 steps) keep the tests fast; the code path is the paper-length one.
FAST = dict(duration=0.05, h=1e-4, progress=False)
WALL = sweep.CSV_COLUMNS.index("wall_time_s")


#: The lines a first-use build prints on stderr (``deltactl/model/build.py``: ``deltactl: compiling
#: LABEL (...), about N s, once, into DIR ...``; ``deltactl/simulation/lockstep.py``: ``deltactl:
#: compiling the lockstep CTRL loop ...`` then ``deltactl: compiled in N s``).  Which test builds a
#: loop first depends on the order the tests run in (and on the xdist worker), so stderr checks skip them.
BUILD_ANNOUNCEMENT = re.compile(r"deltactl: (compiling .+|compiled in \d+(\.\d+)? s)")


def without_builds(lines):
    """``lines`` (stderr, split) without the announcements of a first-use build."""
    return [line for line in lines if not BUILD_ANNOUNCEMENT.fullmatch(line.strip())]


def rows(out):
    """samples.csv without the wall-time column (the only one that may differ between runs), as text."""
    lines = (Path(out) / "samples.csv").read_text().splitlines()
    assert lines[0] == ",".join(sweep.CSV_COLUMNS)
    return [",".join(c for k, c in enumerate(line.split(",")) if k != WALL) for line in lines[1:]]


def reference(out, samples=7):
    """An uninterrupted serial sweep of ``samples`` x 3 controllers into ``out``: what others must equal."""
    return sweep.run_sweep(out, samples=samples, scheduler="serial", batch_size=3, **FAST)


def stub_figure(monkeypatch):
    """Replace summary.png's drawing (~1 s a sweep) by a stub, for tests about something else."""
    from deltactl.sweep import summary

    monkeypatch.setattr(summary, "plot_sweep", lambda table, controllers, path: Path(path).write_bytes(b"png"))


def cli(capsys, *args):
    """``deltactl sweep ARGS`` in this process: (exit code, stdout, stderr lines but build announcements)."""
    code = main(["sweep", "--no-progress", *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.out, without_builds(cap.err.strip().splitlines())


def one_line_error(code, err, *words):
    """Assert exit code 2 and exactly one ``deltactl: error:`` line on stderr holding ``words``.

    A first-use build's announcements (:data:`BUILD_ANNOUNCEMENT`) before it are not counted.
    """
    assert code == 2, err
    err = without_builds(err)
    assert len(err) == 1 and err[0].startswith("deltactl: error: "), err
    for w in words:
        assert w in err[0], (w, err[0])
    assert "Traceback" not in err[0]


class InProcessScheduler:
    """A real ``distributed.Scheduler`` (and in-process workers on demand) on an event loop in a thread.

    Workers run tasks in threads of this process, so monkeypatching the sweep's
    functions reaches them.
    """

    def __init__(self):
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="test-scheduler-loop", daemon=True)
        self.thread.start()
        self.workers = []
        self.scheduler = self.call(self._scheduler())
        self.address = self.scheduler.address

    def call(self, coro, timeout=30):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    @staticmethod
    async def _scheduler():
        from distributed import Scheduler

        return await Scheduler(host="127.0.0.1", port=0, dashboard=False, dashboard_address="127.0.0.1:0")

    async def _worker(self):
        from distributed import Worker

        return await Worker(self.address, nthreads=1, dashboard=False)

    def add_worker(self):
        self.workers.append(self.call(self._worker()))

    def stop_workers(self):
        """Close every worker at once (its running task, if any, is abandoned)."""
        for w in self.workers:
            self.call(w.close(timeout=5, executor_wait=False))
        self.workers = []

    def close(self):
        self.stop_workers()
        self.call(self.scheduler.close())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.loop.close()
