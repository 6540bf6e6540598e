"""`airspace compare`: same traffic per seed, resumable, confidence intervals; mixed equipage."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import compare as cmp
from airspace import runner
from airspace.config import schema


def test_bootstrap_ci_brackets_the_mean_and_degenerates_for_one_value():
    rng = np.random.default_rng(1)
    x = rng.normal(10.0, 2.0, 40)
    mean, lo, hi = cmp.bootstrap_ci(x)
    assert lo < mean < hi
    assert mean == pytest.approx(x.mean())
    se = x.std(ddof=1) / np.sqrt(x.size)
    assert hi - lo == pytest.approx(2 * 1.96 * se, rel=0.25)  # the normal-theory width
    assert cmp.bootstrap_ci(np.array([3.0])) == (3.0, 3.0, 3.0)


def test_compare_runs_same_traffic_and_resumes(small_city, tmp_path):
    out = tmp_path / "cmp"
    kw = dict(seeds=2, agents=6, duration_s=20.0, out=out, workers=1, overrides=[])
    res = cmp.compare(small_city, ["none", "climb-away-example"], **kw)
    assert res["runs"] == 4 and res["ran"] == 4
    rows = pq.read_table(out / "comparison.parquet").to_pylist()
    assert {(r["guidance"], r["seed"]) for r in rows} == {
        (g, s) for g in ("none", "climb-away-example") for s in (0, 1)
    }

    # same seed, same traffic: the first departures are the same flights for both plugins
    def first_departures(g, s):
        t = pq.read_table(out / "runs" / f"guidance={g}" / f"seed={s}" / "trajectories.parquet")
        sel = np.asarray(t.column("t_s").to_numpy() == t.column("t_s").to_numpy().min())
        return np.sort(t.column("x_m").to_numpy()[sel])

    np.testing.assert_array_equal(
        first_departures("none", 0), first_departures("climb-away-example", 0)
    )
    assert not np.array_equal(first_departures("none", 0), first_departures("none", 1))
    summary = pq.read_table(out / "summary.parquet").to_pylist()
    assert any(r["metric"] == "los_per_fh" and r["guidance"] == "none" for r in summary)
    assert (out / "report.md").read_text().startswith("# Guidance comparison")
    assert (out / "metrics.png").exists() and (out / "min_separation.png").exists()
    again = cmp.compare(small_city, ["none", "climb-away-example"], **kw)
    assert again["ran"] == 0  # resumable: nothing re-run


def test_mixed_equipage_assigns_exact_fractions(small_city, tmp_path):
    ov = [
        "fleets.0.count=10",
        "fleets.0.guidance.0.plugin=climb-away-example",
        "fleets.0.guidance.0.fraction=0.7",
        "fleets.0.guidance.1.plugin=none",
        "fleets.0.guidance.1.fraction=0.3",
        "run.duration_s=5",
    ]
    s = runner.run(schema.load(small_city, ov), tmp_path / "mix")
    ag = pq.read_table(tmp_path / "mix" / "agents.parquet").to_pylist()
    first = [a for a in ag if a["t_departure_s"] == 0.0]
    assert len(first) == 10
    assert sorted(a["guidance"] for a in first).count("climb-away-example") == 7
    man = json.loads((tmp_path / "mix" / "manifest.json").read_text())
    assert set(man["plugins"]) == {"traffic/climb-away-example#0", "traffic/none#1"}
    assert s.status == "complete"


def test_fractions_must_add_up(small_city):
    from airspace.errors import ConfigError

    ov = ["fleets.0.guidance.0.plugin=none", "fleets.0.guidance.0.fraction=0.5"]
    with pytest.raises(ConfigError, match=r"fleets\.0\.guidance: .*add up to 1"):
        schema.load(small_city, ov)


def test_plugin_set_reaches_only_that_plugin(small_city, tmp_path):
    out = tmp_path / "cmp"
    cmp.compare(small_city, ["none", "climb-away-example"], seeds=1, agents=4, duration_s=5.0,
                out=out, workers=1, overrides=[],
                plugin_params=["climb-away-example.radius_m=55"])  # fmt: skip
    man = json.loads((out / "runs" / "guidance=climb-away-example" / "seed=0" /
                      "manifest.json").read_text())  # fmt: skip
    assert man["config"]["fleets"][0]["guidance_params"]["radius_m"] == 55
    man = json.loads((out / "runs" / "guidance=none" / "seed=0" / "manifest.json").read_text())
    assert man["config"]["fleets"][0]["guidance_params"] == {}
    from airspace.errors import ConfigError

    with pytest.raises(ConfigError, match="PLUGIN.KEY=VALUE"):
        cmp.compare(small_city, ["none"], seeds=1, agents=4, duration_s=5.0, out=out, workers=1,
                    overrides=[], plugin_params=["radius_m=55"])  # fmt: skip
