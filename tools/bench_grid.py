"""Roof queries on the rooftop height grid: the floor under every aircraft and route corridors.

The scaling world's city at 10,000 aircraft (``worlds/city_100k.yaml`` at 9.5 km x 9.5 km,
about 11,000 buildings on a 5-m grid) is built once per child process; then, on seeded random
inputs over its extent, two queries of :meth:`airspace.city.grid.HeightGrid.max_along` are timed
(median of the repeats, after one untimed call):

* **floor**: 10,000 points, radius 50 m (what ``update_floor`` asks at every sensing step);
* **corridors**: 10,000 segments of 1.5 to 6 km, radius 60 m (what route planning asks when
  the initial traffic is placed).

It prints milliseconds per call and a checksum of the results (the sum), so that two source
trees can be seen to return the same maxima.

    python tools/bench_grid.py
    python tools/bench_grid.py --reps 3 --code /tmp/old-tree   # medians, beside another tree
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from _benchlib import add_pairing_args, alternate, run_child, span

ROOT = Path(__file__).resolve().parents[1]


def child(repeats: int) -> None:
    import numpy as np

    from airspace import runner
    from airspace.city.city import City
    from airspace.config import schema

    overrides = ["city.extent_m=[9490,9490]", "fleets.0.count=10000", "run.duration_s=1"]
    cfg = schema.load(ROOT / "worlds" / "city_100k.yaml", overrides)
    city = runner.build_world(cfg).resources[City]
    hg = city.height_grid
    rng = np.random.default_rng(0)
    lo, hi = city.bounds[0, :2], city.bounds[1, :2]
    pts = rng.uniform(lo, hi, (10000, 2))
    a = rng.uniform(lo, hi, (10000, 2))
    d = rng.normal(size=(10000, 2))
    b = a + d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(1500.0, 6000.0, (10000, 1))
    out = {}
    for name, args in (("floor", (pts, pts, 50.0)), ("corridors", (a, b, 60.0))):
        hg.max_along(*args)
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = hg.max_along(*args)
            ts.append(time.perf_counter() - t0)
        out[name] = {"ms": 1000 * statistics.median(ts), "sum": float(res.sum())}
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7, help="timed calls per query and run")
    add_pairing_args(ap)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.repeats)
        return
    codes = [ROOT, *(c.resolve() for c in args.code)]
    child_args = ["--child", "--repeats", str(args.repeats)]
    runs = alternate(codes, args.reps, lambda code: run_child(__file__, child_args, code,
                                                              "roof queries"))  # fmt: skip
    for code in codes:
        rs = runs[code]
        label = f"{code}: " if len(codes) > 1 else ""
        for q in ("floor", "corridors"):
            ms = [r[q]["ms"] for r in rs]
            print(f"{label}{q}: {statistics.median(ms):.1f} ms{span(ms)} per 10,000 queries "
                  f"(checksum {rs[0][q]['sum']:.6f})")  # fmt: skip


if __name__ == "__main__":
    main()
