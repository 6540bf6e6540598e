"""`airspace compare`: same traffic per seed, resumable, confidence intervals; mixed equipage."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import compare as cmp
from airspace import runner
from airspace.config import schema


def test_t_interval_matches_the_textbook_value():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    mean, lo, hi = cmp.t_interval(x)
    # s = sqrt(5/3), t(0.975, 3) = 3.182446: half width 3.182446 * 1.290994 / 2 = 2.05426
    assert mean == 2.5
    assert (lo, hi) == (pytest.approx(2.5 - 2.05426, abs=1e-5),
                        pytest.approx(2.5 + 2.05426, abs=1e-5))  # fmt: skip
    m1, lo1, hi1 = cmp.t_interval(np.array([3.0, np.nan]))
    assert m1 == 3.0 and np.isnan(lo1) and np.isnan(hi1)  # one seed: no interval
    assert cmp.t_interval(np.array([2.0, 2.0, 2.0])) == (2.0, 2.0, 2.0)
    # summarise clips a count's interval at 0 (a t interval of [0, 0, 3] goes below 0)
    rows = [{"guidance": "none", "seed": k, **dict.fromkeys(cmp.METRICS, v)}
            for k, v in enumerate([0.0, 0.0, 3.0])]  # fmt: skip
    s = {r["metric"]: r for r in cmp.summarise(rows, ["none"])}
    assert s["nmac"]["ci_low"] == 0.0 and s["nmac"]["ci_high"] > 3.0
    assert s["delay_s"]["ci_low"] < 0.0  # a delay may be negative: not clipped
    assert s["arrival_fraction"]["ci_high"] == 1.0


def test_report_has_no_float_noise_and_no_duplicate_rows(tmp_path):
    from pathlib import Path

    assert cmp._fmt(-3.7e-17) == "0" and cmp._fmt(float("nan")) == "n/a"
    summary = []
    for i, m in enumerate(cmp.METRICS):
        v = 2.0 if m in ("los", "los_per_fh") else 0.1 + i  # flight hours = 1: count = rate
        summary.append({"guidance": "none", "metric": m, "mean": v, "ci_low": v - 1e-18,
                        "ci_high": v, "diff_vs_none": float("nan"),
                        "diff_ci_low": float("nan"), "diff_ci_high": float("nan"),
                        "seeds": 3})  # fmt: skip
    cmp._report(tmp_path, Path("w.yaml"), ["none"], 3, summary, [], 3, 3)
    text = (tmp_path / "report.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "metric" not in ln]
    assert len({ln.split(" | ", 1)[1] for ln in rows}) == len(rows)  # no row repeats another
    assert "e-1" not in text and "nan" not in text.lower().replace("n/a", "")
    assert "equal to the rate: loss-of-separation encounters per flight hour" in text
    assert "| loss-of-separation encounters per flight hour [1/h] | 2 [2, 2] |" in text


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
    comp = pq.read_table(out / "comparison.parquet")
    for r in comp.to_pylist():  # every flight counted: completion and censored flight time
        assert 0.0 <= r["arrival_fraction"] <= 1.0
        assert 0.0 < r["flight_time_rmst_s"] <= 20.0
        assert r["los"] <= r["los_events"] and r["nmac"] <= r["nmac_events"]
    assert comp.schema.field("arrivals_per_fh").metadata[b"unit"] == b"1/h"
    st = pq.read_table(out / "summary.parquet")
    assert not any(np.isnan(v) for v in st.column("diff_vs_none").drop_null().to_pylist())
    assert st.column("diff_vs_none").null_count > 0  # none vs none: null, not NaN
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
