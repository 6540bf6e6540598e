"""Per-run metrics of a results folder and their summaries over seeds (Student-t intervals).

Shared by ``airspace compare`` and ``airspace sweep``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

#: Margin beyond the world's box past which a position sample counts as outside [m]: a law
#: that resolves conflicts by dispersing traffic out of the city shows here.
OUTSIDE_MARGIN_M = 500.0

#: metric -> (column title, unit, higher is better). Rates per flight hour count encounters
#: (a pair's loss-of-separation episodes less than ``ENCOUNTER_GAP_S`` apart merge into one);
#: the raw re-entry counts are the ``*_events`` rows.

METRICS: dict[str, tuple[str, str, bool]] = {
    "los_per_fh": ("loss-of-separation encounters per flight hour", "1/h", False),
    "nmac_per_fh": ("NMAC encounters per flight hour", "1/h", False),
    "los": ("loss-of-separation encounters", "", False),
    "nmac": ("NMAC encounters", "", False),
    "los_events": ("loss-of-separation entries (raw, re-entries counted)", "", False),
    "nmac_events": ("NMAC entries (raw, re-entries counted)", "", False),
    "collisions": ("building and ground collisions", "", False),
    "min_sep_p05_m": ("5th percentile of per-flight minimum separation", "m", True),
    "min_sep_median_m": ("median per-flight minimum separation", "m", True),
    "arrival_fraction": ("completion: fraction of flights that arrived", "", True),
    "arrivals_per_fh": ("completed flights per flight hour (throughput)", "1/h", True),
    "flight_time_rmst_s": ("restricted mean flight time (unfinished censored)", "s", False),
    "flight_time_km_median_s": ("Kaplan-Meier median flight time (censored)", "s", False),
    "delay_s": ("mean delay per arrived flight (vs. unimpeded)", "s", False),
    "extra_distance_m": ("mean extra distance per arrived flight (vs. unimpeded)", "m", False),
    "resolution_fraction": ("fraction of flight time in avoidance/resolution modes", "", False),
    "information_fraction": ("fraction of flight time in information-gathering modes", "", False),
    "outside_fraction": (
        f"fraction of position samples over {OUTSIDE_MARGIN_M:.0f} m outside the world",
        "",
        False,
    ),
    "advisory_fraction": ("fraction of flight time in advisory modes", "", False),
    "avoiding_fraction": ("fraction of flight time avoiding (overriding course)", "", False),
    "flight_hours": ("flight hours", "h", True),
}

#: Count rows and the rate row they equal when a run has exactly one flight hour.
RATE_OF = {"los": "los_per_fh", "nmac": "nmac_per_fh"}
#: Metrics that may be negative (every other one is >= 0; fractions are <= 1): a t interval
#: is clipped to the metric's range.
SIGNED = {"delay_s", "extra_distance_m"}

#: Time metrics and the completion metrics that must be read beside them.
TIME_METRICS = ("flight_time_rmst_s", "flight_time_km_median_s", "delay_s", "extra_distance_m")


def _outside_fraction(run_dir: Path, man: dict) -> float:
    """Fraction of recorded position samples more than :data:`OUTSIDE_MARGIN_M` outside the
    world's box (NaN when the manifest does not give the box or nothing was recorded)."""
    box = (man.get("city") or {}).get("bounds_m")
    path = run_dir / "trajectories.parquet"
    if not box or not path.exists():
        return float("nan")
    tr = pq.read_table(path, columns=["x_m", "y_m"])
    if tr.num_rows == 0:
        return float("nan")
    x, y = (tr.column(c).to_numpy() for c in ("x_m", "y_m"))
    lo = np.asarray(box[0], float) - OUTSIDE_MARGIN_M
    hi = np.asarray(box[1], float) + OUTSIDE_MARGIN_M
    out = (x < lo[0]) | (x > hi[0]) | (y < lo[1]) | (y > hi[1])
    return float(out.mean())


def run_metrics(run_dir: Path) -> dict[str, float]:
    """Per-run metrics from a results folder.

    Every flight counts: one that had not arrived when the run ended (or that collided) is
    censored in the flight-time estimators and lowers the completion; delay and extra distance
    are means over arrived flights and are read with the completion beside them.
    """
    from airspace.results import survival
    from airspace.systems.safety import count_encounters

    ag = pq.read_table(run_dir / "agents.parquet").to_pydict()
    ev = pq.read_table(
        run_dir / "events.parquet", columns=["t_s", "kind", "agent_a", "agent_b"]
    ).to_pydict()
    man = json.loads((run_dir / "manifest.json").read_text())
    duration = float(man["config"]["run"]["duration_s"])
    ft = np.asarray(ag["flight_time_s"], float)
    fh = float(ft.sum()) / 3600.0
    enc = count_encounters({k: np.asarray(v) for k, v in ev.items()})
    kinds = ev["kind"]
    coll = kinds.count("collision") + kinds.count("ground_collision")
    min_seps = np.array([x for x in ag["min_separation_m"] if x is not None], float)
    done = np.asarray(ag["arrived"], bool)

    def arrived_mean(col: str) -> float:
        x = np.array([v for v, d in zip(ag[col], done, strict=True) if d and v is not None], float)
        return float(x.mean()) if x.size else float("nan")

    def per_fh(x: float) -> float:
        return x / fh if fh else float("nan")

    def frac(col: str) -> float:
        if col not in ag or not fh:
            return float("nan")
        return float(np.sum(ag[col])) / (fh * 3600.0)

    n = ft.size
    return {
        "flight_hours": fh,
        "flights": float(n),
        "arrivals": float(done.sum()),
        "los": float(enc["los_encounters"]),
        "nmac": float(enc["nmac_encounters"]),
        "los_events": float(enc["los_events"]),
        "nmac_events": float(enc["nmac_events"]),
        "collisions": float(coll),
        "los_per_fh": per_fh(enc["los_encounters"]),
        "nmac_per_fh": per_fh(enc["nmac_encounters"]),
        "los_events_per_fh": per_fh(enc["los_events"]),
        "nmac_events_per_fh": per_fh(enc["nmac_events"]),
        # flights that never came within range of anyone count as far apart
        "min_sep_p05_m": float(np.percentile(min_seps, 5)) if min_seps.size else float("nan"),
        "min_sep_median_m": float(np.median(min_seps)) if min_seps.size else float("nan"),
        "arrival_fraction": float(done.sum()) / n if n else float("nan"),
        "arrivals_per_fh": per_fh(float(done.sum())),
        "flight_time_rmst_s": survival.restricted_mean(ft, done, duration),
        "flight_time_km_median_s": survival.km_median(ft, done),
        "delay_s": arrived_mean("delay_s"),
        "extra_distance_m": arrived_mean("extra_distance_m"),
        "resolution_fraction": frac("time_resolution_s"),
        "information_fraction": frac("time_information_s"),
        "advisory_fraction": frac("time_advisory_s"),
        "avoiding_fraction": frac("time_avoiding_s"),
        "outside_fraction": _outside_fraction(run_dir, man),
        "rmst_horizon_s": duration,
    }


def t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t confidence interval of the mean of ``x`` (NaNs dropped).

    ``mean -+ t_{(1+level)/2, n-1} * s / sqrt(n)`` (:func:`summarise` clips it to the metric's
    range, e.g. a count's lower end at 0): with the handful of seeds a comparison
    has, a percentile bootstrap is close to ``[min, max]`` and under-covers; the t interval is
    exact for normal data and conservative enough for few seeds. One value: no interval (NaN);
    all values equal: a zero-width interval.
    """
    from scipy import stats

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    if x.size == 1:
        return m, float("nan"), float("nan")
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return m, m - half, m + half


CI_METHOD = "Student-t 95 % interval over seeds"


def summarise(rows: list[dict[str, Any]], guidance: list[str]) -> list[dict[str, Any]]:
    """One row per plugin and metric: mean, t interval, and the paired difference to ``none``."""
    by = {(r["guidance"], r["seed"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    out = []
    for g in guidance:
        for m in METRICS:
            vals = np.array([by[(g, s)][m] for s in seeds if (g, s) in by], float)
            mean, lo, hi = t_interval(vals)
            if m not in SIGNED and np.isfinite(lo):  # a count or a rate is never negative
                lo = max(lo, 0.0)
                hi = min(hi, 1.0) if m.endswith("fraction") else hi
            d = dlo = dhi = float("nan")
            if "none" in guidance and g != "none":
                diff = np.array(
                    [
                        by[(g, s)][m] - by[("none", s)][m]
                        for s in seeds
                        if (g, s) in by and ("none", s) in by
                    ],
                    float,
                )
                d, dlo, dhi = t_interval(diff)
            out.append(
                {
                    "guidance": g,
                    "metric": m,
                    "mean": mean,
                    "ci_low": lo,
                    "ci_high": hi,
                    "diff_vs_none": d,
                    "diff_ci_low": dlo,
                    "diff_ci_high": dhi,
                    "seeds": int(np.isfinite(vals).sum()),
                }
            )
    return out
