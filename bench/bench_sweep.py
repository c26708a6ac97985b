"""Benchmark of the Monte-Carlo sweep: 1,000 paper-length runs, and throughput with 1 vs 2 workers.

Not a test: it measures and prints.  ``python bench/bench_sweep.py`` runs

1. the headline: ``--samples`` (default 1000) paper-length closed-loop runs
   (2 s, h = 0.1 ms, 20,000 RK4 steps) of one controller, end to end as
   ``deltactl sweep --controllers C`` does it (a new LocalCluster of one worker
   process per core, the model loaded once per worker, batches, samples.csv,
   summary).  With fewer samples the 1,000-run time is extrapolated (fixed
   costs plus the measured time per run).  Goal: at most 10 s on 2 cores (3 minutes
   before the lockstep batches).
2. scaling: ``--scaling-samples`` (default 200) runs on a LocalCluster of 1
   worker, then of 2 workers, each warmed up first (model loaded on every
   worker), measured in the same process.  Goal: 2 workers >= 1.8x 1 worker.

The machine's load average is printed too: other processes on the machine take
cores from the workers and lower both figures.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import sweep  # noqa: E402


def _cluster_throughput(n_workers, samples, controller, batch_size):
    """Runs per second on a warmed-up LocalCluster of ``n_workers`` single-threaded processes."""
    with sweep.local_client(n_workers) as client, tempfile.TemporaryDirectory() as tmp:
        client.run(sweep._warm, 2.0, 1e-4)  # every worker loads the model and builds its Horizon
        s = sweep.run_sweep(Path(tmp) / "sweep", samples=samples, controllers=[controller],
                            scheduler=client, batch_size=batch_size, progress=False)
    return samples / s["run_s"], s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--samples", type=int, default=1000, help="runs of the headline (default 1000)")
    ap.add_argument("--scaling-samples", type=int, default=200,
                    help="runs per configuration of the 1 vs 2 worker comparison (default 200)")
    ap.add_argument("--controller", default="nnsmc", choices=("ctc", "smc", "nnsmc"))
    ap.add_argument("--batch-size", type=int, default=None, help="samples per batch (default: the sweep's)")
    ap.add_argument("--skip-headline", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    args = ap.parse_args(argv)
    if args.samples < 1 or args.scaling_samples < 1:
        ap.error("--samples and --scaling-samples must be >= 1")

    cores = os.cpu_count()
    print(f"machine: {cores} cores, load average {os.getloadavg()[0]:.2f} (1 min) before the benchmark")
    print(f"controller {args.controller}; each run: 2 s at h = 0.1 ms (20,000 RK4 steps)")

    if not args.skip_headline:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = sweep.run_sweep(Path(tmp) / "sweep", samples=args.samples, controllers=[args.controller],
                                scheduler=None, batch_size=args.batch_size, progress=False)
            total = time.perf_counter() - t0
        fixed = total - s["run_s"]
        per_run = s["run_s"] / args.samples
        print(f"\n[1] {args.samples} runs, default LocalCluster ({cores} workers): {total:.1f} s end to end "
              f"(runs {s['run_s']:.1f} s = {args.samples / s['run_s']:.2f} runs/s; cluster start, "
              f"model load and summary {fixed:.1f} s)")
        t1000 = fixed + 1000 * per_run
        how = "measured" if args.samples == 1000 else f"extrapolated from {args.samples}"
        verdict = "meets" if t1000 <= 10 else "misses"
        print(f"    1,000 runs: {t1000:.1f} s ({how}); goal <= 10 s on two cores in lockstep "
              f"(180 s before it): {verdict}")
        loop = s["controllers"][args.controller]["metrics"]["wall_time_s"]["median"]
        print(f"    median compiled-loop time per run: {loop:.3f} s")

    if not args.skip_scaling:
        n = args.scaling_samples
        r1, s1 = _cluster_throughput(1, n, args.controller, args.batch_size)
        r2, s2 = _cluster_throughput(2, n, args.controller, args.batch_size)
        verdict = "meets" if r2 / r1 >= 1.8 else "misses"
        print(f"\n[2] {n} runs each, warmed-up LocalCluster: 1 worker {r1:.2f} runs/s, "
              f"2 workers {r2:.2f} runs/s -> {r2 / r1:.3f}x; goal >= 1.8x: {verdict}")
        # The compiled loop's own time per run: it grows when other processes share the cores.
        loop = [s["controllers"][args.controller]["metrics"]["wall_time_s"]["median"] for s in (s1, s2)]
        print(f"    median compiled-loop time per run: {loop[0]:.3f} s (1 worker), "
              f"{loop[1]:.3f} s (2 workers)")
    print(f"\nload average {os.getloadavg()[0]:.2f} (1 min) after the benchmark")


if __name__ == "__main__":
    main()
