"""Benchmark of ``aara sweep``: throughput of a study's runs on Dask against one process.

Run:  python benchmarks/bench_sweep.py [--runs 8] [--steps 400]

The runs: the abstract world, AARA, E1-E3 taught cumulatively in random orders, each run
capped at ``--steps`` time-steps (so every run costs about the same), ``--runs`` of them
(orders x seeds). Three ways, each into a fresh folder:

1. **serial**: :func:`aara.experiment.sweep.run_one` for every run, one after the other,
   in this process (what one core does without Dask);
2. **dask, 1 worker**: ``sweep`` on a LocalCluster of one worker process;
3. **dask, 2 workers**: the same on two.

For each: the wall time (Dask's includes starting the cluster, and the worker's first
imports), runs per minute, and the mean wall time of a run inside its worker (from its
``summary.json``). Dask's overhead per run is (wall time with 1 worker - cluster start -
the runs' own time) / runs; the scaling is the 1-worker wall time over the 2-worker one.
The tables of 1 and 2 workers are checked equal. The machine is shared: the figures are
noisy, and 2 workers on 2 busy cores cannot give 2x.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from aara.experiment.study import parse_study
from aara.experiment.sweep import _client, read_table, run_one, sweep

STUDY = """
name = "bench"
seed = 0
world = "abstract"
tasks = ["E1", "E2", "E3"]
seeds = {seeds}

[orders]
random = {orders}

[protocol]
max_steps = {steps}
"""


def study_text(runs: int, steps: int) -> str:
    """A study of exactly ``runs`` runs: orders (the largest divisor <= 6) x seeds."""
    orders = max(d for d in range(1, 7) if runs % d == 0)
    return STUDY.format(seeds=list(range(runs // orders)), orders=orders, steps=steps)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8, help="runs per way (default 8)")
    ap.add_argument("--steps", type=int, default=400, help="time-steps per run (default 400)")
    args = ap.parse_args(argv)
    study = parse_study(study_text(args.runs, args.steps), "bench.toml")
    runs = study.runs()
    assert len(runs) == args.runs
    print(f"{len(runs)} runs of {args.steps} time-steps (abstract world, AARA, E1-E3 cumulative)")
    tmp = Path(tempfile.mkdtemp(prefix="aara-bench-sweep-"))
    try:
        # warm this process's imports, as a worker's first run pays for its own
        run_one(runs[0], tmp / "warm")
        t0 = time.perf_counter()
        inside = []
        for spec in runs:
            summary = run_one(spec, tmp / "serial" / spec.run_id)
            inside.append(summary["totals"]["wall_time_s"])
        serial = time.perf_counter() - t0
        per_run = sum(inside) / len(inside)
        rows = [("serial (one process)", serial, per_run)]

        tables = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            client, cluster = _client(workers, None)
            started = time.perf_counter() - t0
            try:
                res = sweep(
                    study,
                    tmp / f"dask{workers}",
                    client=client,
                    progress=False,
                    figures=False,
                    echo=lambda s: None,
                )
            finally:
                client.close()
                cluster.close()
            wall = time.perf_counter() - t0
            times = list(res["run_wall_time_s"].values())
            rows.append((f"dask, {workers} worker(s)", wall, sum(times) / len(times)))
            tables[workers] = read_table(tmp / f"dask{workers}")
            if workers == 1:
                start1, wall1, inside1 = started, wall, sum(times)
            else:
                start2, wall2 = started, wall
        same = tables[1].equals(tables[2])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"\n  {'way':<24}{'wall (s)':>10}{'runs/min':>10}{'s/run in worker':>17}")
    for name, wall, inside_mean in rows:
        print(f"  {name:<24}{wall:>10.1f}{60 * len(runs) / wall:>10.1f}{inside_mean:>17.2f}")
    overhead = (wall1 - start1 - inside1) / len(runs)
    print(f"\n  cluster start: {start1:.1f} s (1 worker), {start2:.1f} s (2 workers)")
    print(f"  Dask overhead per run (1 worker, beyond the run's own time): {overhead:.2f} s")
    print(
        f"  1 -> 2 workers: {wall1 / wall2:.2f}x (excluding cluster start: "
        f"{(wall1 - start1) / (wall2 - start2):.2f}x)"
    )
    print(f"  2 workers vs serial: {serial / wall2:.2f}x")
    print(f"  tables of 1 and 2 workers equal: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
