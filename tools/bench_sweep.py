"""Benchmark the sweep executor: scheduling overhead per task, and throughput with 1 and 2 workers.

Overhead: the same run (``worlds/city.yaml`` with ``--agents`` aircraft for ``--duration``
simulated seconds, written to a run folder) is done directly in this process
(:func:`airspace.sweep.run_task`) and as a one-task sweep on a warm Dask ``LocalCluster`` of one
worker process (:func:`airspace.sweep.execute`: submit, run on the worker, result back), in
alternation, ``--reps`` times, so load from other work on the machine hits both alike. The
overhead is the median of the paired differences (sweep minus direct) over the median direct
time. Cluster start-up (once per sweep) is reported on its own.

Throughput: ``--tasks`` short runs (``--short-duration``) done directly one after another,
then as a sweep on 1 and on 2 worker processes (warm clusters); runs per minute and speed-up.

Usage::

    python tools/bench_sweep.py [--agents 40] [--duration 900] [--reps 3]
                                [--tasks 8] [--short-duration 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from airspace import sweep  # noqa: E402
from airspace.config import schema  # noqa: E402


def task(tmp: Path, name: str, agents: int, duration: float, seed: int) -> sweep.Task:
    world = ROOT / "worlds/city.yaml"
    ov = (f"fleets.0.count={agents}", f"run.duration_s={duration}", f"run.seed={seed}")
    sha = schema.load(world, list(ov)).sha256
    return sweep.Task(str(world), ov, str(tmp / name), sha, (("seed", str(seed)),))


def timed_direct(t: sweep.Task) -> float:
    shutil.rmtree(t.run_dir, ignore_errors=True)
    t0 = time.perf_counter()
    sweep.run_task(t)
    return time.perf_counter() - t0


def timed_sweep(client, tasks: list[sweep.Task], inside: list | None = None) -> float:
    """Wall time of a sweep of ``tasks`` seen here; ``inside`` gets the run times on workers."""
    for t in tasks:
        shutil.rmtree(t.run_dir, ignore_errors=True)
    t0 = time.perf_counter()
    res = sweep.execute(tasks, client=client, skip_done=False)
    wall = time.perf_counter() - t0
    if res.failed:
        raise RuntimeError(res.failed[0][1])
    if inside is not None:
        inside.append(sum(r["wall_s"] for r in res.results.values()))
    return wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=40)
    ap.add_argument("--duration", type=float, default=900.0, help="simulated s of the long run")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--tasks", type=int, default=8)
    ap.add_argument("--short-duration", type=float, default=20.0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    out: dict = {"agents": a.agents, "duration_s": a.duration, "reps": a.reps,
                 "tasks": a.tasks, "short_duration_s": a.short_duration,
                 "cpus": os.cpu_count(), "date_utc": time.strftime("%Y-%m-%d %H:%M",
                                                                   time.gmtime())}  # fmt: skip
    try:
        warm = task(tmp, "warm", 4, 2.0, 0)
        timed_direct(warm)  # this process: imports, numba cache, city build code paths
        t0 = time.perf_counter()
        with sweep.cluster(workers=1) as client:
            client.wait_for_workers(1)
            out["cluster_start_s"] = time.perf_counter() - t0
            out["first_task_s"] = timed_sweep(client, [warm])  # the worker's imports and caches
            direct, swept, inside = [], [], []
            for r in range(a.reps):
                t = task(tmp, f"long{r}", a.agents, a.duration, r)
                direct.append(timed_direct(t))
                swept.append(timed_sweep(client, [t], inside))
                print(f"  rep {r}: direct {direct[-1]:.2f} s, sweep {swept[-1]:.2f} s "
                      f"(of which the run on the worker {inside[-1]:.2f} s)", flush=True)
            out["direct_s"], out["sweep_s"], out["on_worker_s"] = direct, swept, inside
            # scheduling: what the driver waits beyond the run itself (submit, dispatch, result)
            sched = [s - w for s, w in zip(swept, inside, strict=True)]
            out["scheduling_s_median"] = statistics.median(sched)
            out["scheduling_fraction"] = out["scheduling_s_median"] / statistics.median(inside)
            # against the same run done directly in this process (noisier: different processes)
            diffs = [s - d for s, d in zip(swept, direct, strict=True)]
            out["vs_direct_s_median"] = statistics.median(diffs)
            out["vs_direct_fraction"] = out["vs_direct_s_median"] / statistics.median(direct)
            short = [task(tmp, f"short{i}", a.agents, a.short_duration, 100 + i)
                     for i in range(a.tasks)]  # fmt: skip
            t0 = time.perf_counter()
            for t in short:
                timed_direct(t)
            out["direct_sequential_s"] = time.perf_counter() - t0
            out["sweep_1_worker_s"] = timed_sweep(client, short)
        with sweep.cluster(workers=2) as client:
            client.wait_for_workers(2)
            timed_sweep(client, [warm, task(tmp, "warm2", 4, 2.0, 1)])
            out["sweep_2_workers_s"] = timed_sweep(client, short)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n = a.tasks
    print()
    print(f"machine: {out['cpus']} CPUs (shared with other work), {out['date_utc']} UTC")
    print(f"cluster start (1 worker): {out['cluster_start_s']:.1f} s; first task on a new "
          f"worker (imports, caches): {out['first_task_s']:.1f} s")  # fmt: skip
    print(f"run of {a.agents} aircraft x {a.duration:.0f} s: direct median "
          f"{statistics.median(out['direct_s']):.2f} s, as a sweep task median "
          f"{statistics.median(out['sweep_s']):.2f} s (run on the worker "
          f"{statistics.median(out['on_worker_s']):.2f} s)")  # fmt: skip
    print(f"  scheduling overhead per task: {out['scheduling_s_median']:+.3f} s = "
          f"{100 * out['scheduling_fraction']:+.2f} % of the run")  # fmt: skip
    print(f"  sweep task vs direct run: {out['vs_direct_s_median']:+.3f} s = "
          f"{100 * out['vs_direct_fraction']:+.2f} %")  # fmt: skip
    for key, label in (("direct_sequential_s", "direct, one after another"),
                       ("sweep_1_worker_s", "sweep, 1 worker"),
                       ("sweep_2_workers_s", "sweep, 2 workers")):  # fmt: skip
        w = out[key]
        print(f"{n} runs of {a.short_duration:.0f} s, {label}: {w:.1f} s = "
              f"{60 * n / w:.1f} runs/min ({out['direct_sequential_s'] / w:.2f}x direct)")
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
