"""`airspace compare` with several workers runs on the sweep's Dask executor: same results."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from airspace import compare as cmp

pytestmark = pytest.mark.slow

TINY = """\
city: {kind: none, extent_m: [3000, 3000]}
run: {duration_s: 5, dt_s: 0.1, seed: 5, record_every_s: 1.0}
fleets:
  - name: traffic
    count: 4
    routes: {kind: random, min_length_m: 400, max_length_m: 1200, cruise_speed_mps: 40}
"""


def test_compare_on_two_dask_workers_equals_one_in_process(tmp_path: Path):
    pytest.importorskip("distributed")
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY)
    done = []
    kw = {"seeds": 1, "agents": None, "duration_s": None, "overrides": [],
          "progress": done.append}
    one = cmp.compare(world, ["none", "mvp"], out=tmp_path / "one", workers=1, **kw)
    two = cmp.compare(world, ["none", "mvp"], out=tmp_path / "two", workers=2, **kw)
    assert (one["ran"], two["ran"]) == (2, 2)
    assert sorted((j.guidance, j.seed) for j in done[2:]) == [("mvp", 0), ("none", 0)]
    a = pq.read_table(tmp_path / "one" / "comparison.parquet").drop(["run_dir"])
    b = pq.read_table(tmp_path / "two" / "comparison.parquet").drop(["run_dir"])
    assert a.to_pandas().equals(b.to_pandas())  # NaN metrics (no arrivals) compare equal
    for g in ("none", "mvp"):
        part = Path("runs") / f"guidance={g}" / "seed=0" / "agents.parquet"
        assert pq.read_table(tmp_path / "one" / part).equals(pq.read_table(tmp_path / "two" / part))
    again = cmp.compare(world, ["none", "mvp"], out=tmp_path / "two", workers=2, **kw)
    assert again["ran"] == 0  # resumable as before
