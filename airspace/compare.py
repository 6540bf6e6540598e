"""``airspace compare``: every guidance plugin on the same traffic, with confidence intervals.

For each plugin and seed, the scenario is run with every random-route fleet switched to that
plugin (its parameters reset to the plugin's defaults) and the same seed: the same routes, the
same initial traffic and the same route sequence per demand slot, so the runs differ only by
guidance. (With ``replace_on_arrival`` a slot's next flight departs when its previous one lands,
so later departure times follow each plugin's own arrival times.)

Runs go to worker processes (a Dask LocalCluster, see :mod:`airspace.sweep`) and land in
``OUT/runs/guidance=<name>/seed=<k>/``; a rerun skips every run whose manifest says
``complete`` for the same resolved config (resumable). The comparison is
``OUT/comparison.parquet`` (one row per run), ``OUT/summary.parquet`` (one row per plugin and
metric: mean, 95 % Student-t interval over seeds, paired difference to ``none``; null where a
value is undefined), ``OUT/report.md`` and PNG plots (units on every axis, per-seed points).

Metrics count every flight. Losses of separation and NMACs are counted per *encounter* (one
pair's episodes less than ``systems.safety.ENCOUNTER_GAP_S`` apart merge), raw entries beside
them; completion (arrival fraction, completed flights per flight hour) stands beside the time
metrics; flight time is estimated with unfinished flights censored at the run end
(``results.survival``: restricted mean and Kaplan-Meier median).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from airspace import __version__
from airspace.config import schema, yamlio
from airspace.errors import ConfigError
from airspace.results import tables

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


@dataclass(frozen=True)
class Job:
    """One run of the comparison."""

    guidance: str
    seed: int
    overrides: tuple[str, ...]
    out_dir: str


def plan(
    world: Path,
    guidance: list[str],
    seeds: int,
    agents: int | None,
    duration_s: float | None,
    out: Path,
    overrides: list[str],
    plugin_params: list[str] = (),
    fleets: list[str] = (),
) -> list[Job]:
    """The jobs (validated up front: a bad plugin name fails before anything runs)."""
    from airspace.cli import _overrides

    base = _overrides(overrides, agents, duration_s, None, world)
    doc = yamlio.load_yaml(world)
    for item in base:
        yamlio.apply_override(doc, *(item if isinstance(item, tuple) else (item,)))
    all_fleets = doc.data.get("fleets") or [{}]
    names = [(f or {}).get("name", "") for f in all_fleets]
    if fleets:
        unknown = [n for n in fleets if n not in names]
        if unknown:
            raise ConfigError(f"{world}: --fleet {unknown[0]!r}: no such fleet; fleets: "
                              f"{', '.join(names)}")  # fmt: skip
        switch = [names.index(n) for n in fleets]
    else:
        switch = [
            i
            for i, f in enumerate(all_fleets)
            if ((f or {}).get("routes") or {}).get("kind", "random") == "random"
        ]
    if not switch:
        raise ConfigError(
            f"{world}:1:1: fleets: no fleet with random routes to switch plugins on; name the "
            f"fleets to switch with --fleet (fleets: {', '.join(names)})"
        )

    jobs = []
    for g in guidance:
        for s in range(seeds):
            ov = [*base, (f"run.seed={s}", "--seeds")]
            for i in switch:
                ov += [(f"fleets.{i}.guidance={g}", "--guidance"),
                       (f"fleets.{i}.guidance_params={{}}", "--guidance")]  # fmt: skip
                ov += [(f"fleets.{i}.guidance_params.{kv.split('.', 1)[1]}", "--plugin-set")
                       for kv in plugin_params if kv.split(".", 1)[0] == g]  # fmt: skip
            schema.load(world, ov)  # validates: plugin installed, parameters fine
            jobs.append(Job(g, s, tuple(ov), str(out / "runs" / f"guidance={g}" / f"seed={s}")))
    return jobs


def _done(job: Job, world: Path) -> bool:
    man = Path(job.out_dir) / "manifest.json"
    if not man.exists():
        return False
    try:
        doc = json.loads(man.read_text())
    except (OSError, ValueError):  # unreadable or corrupt: run it again
        return False
    if not isinstance(doc, dict):
        return False
    sha = schema.load(world, list(job.overrides)).sha256
    from airspace.runner import _git_commit

    same_code = (
        doc.get("git_commit") == _git_commit() and doc.get("airspace_version") == __version__
    )
    return doc.get("status") == "complete" and doc.get("config_sha256") == sha and same_code


def _run_job(world: str, job: Job) -> dict[str, Any]:
    from airspace import runner

    resolved = schema.load(Path(world), list(job.overrides))
    s = runner.run(resolved, Path(job.out_dir))
    return s.to_dict()


def run_all(world: Path, jobs: list[Job], workers: int, progress=None) -> list[Job]:
    """Run every job not already complete; return the ones that ran.

    One worker: in this process. More: one task per run on a Dask LocalCluster
    (:func:`airspace.sweep.execute`), so a lost worker's runs are resubmitted.
    """
    todo = [j for j in jobs if not _done(j, world)]
    if not todo:
        return []
    workers = max(1, min(workers, len(todo)))
    if workers == 1:
        for j in todo:
            _run_job(str(world), j)
            if progress:
                progress(j)
        return todo
    from airspace import sweep

    by_dir = {j.out_dir: j for j in todo}
    tasks = [sweep.Task(str(world), j.overrides, j.out_dir) for j in todo]

    def report(kind, task, done, total) -> None:
        if kind == "ran" and progress:
            progress(by_dir[task.run_dir])

    res = sweep.execute(tasks, workers=workers, progress=report, skip_done=False)
    if res.failed:
        task, err = res.failed[0]
        raise RuntimeError(f"{task.run_dir}: {err}")  # as a worker's error re-raised here
    return todo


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
    lo, hi = (
        np.asarray(box[0], float) - OUTSIDE_MARGIN_M,
        np.asarray(box[1], float) + OUTSIDE_MARGIN_M,
    )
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
    ms = np.array([x for x in ag["min_separation_m"] if x is not None], float)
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
        "min_sep_p05_m": float(np.percentile(ms, 5)) if ms.size else float("nan"),
        "min_sep_median_m": float(np.median(ms)) if ms.size else float("nan"),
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


def _column(values: list, typ: pa.DataType) -> pa.Array:
    """A column with null (not NaN) where a value is missing or undefined."""
    if pa.types.is_floating(typ):
        x = np.array([np.nan if v is None else v for v in values], float)
        return pa.array(x, mask=~np.isfinite(x), type=typ)
    return pa.array(values, type=typ)


def compare(
    world: Path,
    guidance: list[str],
    *,
    seeds: int,
    agents: int | None,
    duration_s: float | None,
    out: Path,
    workers: int,
    overrides: list[str],
    progress=None,
    plugin_params: list[str] = (),
    fleets: list[str] = (),
) -> dict[str, Any]:
    """Plan, run (resumably) and analyse; write the comparison files; return the summary.

    ``plugin_params`` items read ``plugin.key=value`` and set that plugin's parameter in every
    switched fleet (all other parameters are the plugin's defaults).
    """
    out.mkdir(parents=True, exist_ok=True)
    bad = [kv for kv in plugin_params if "." not in kv.split("=", 1)[0] or "=" not in kv]
    if bad:
        raise ConfigError(f"--plugin-set {bad[0]!r}: expected PLUGIN.KEY=VALUE, e.g. iafb.r0_m=150")
    jobs = plan(world, guidance, seeds, agents, duration_s, out, overrides, list(plugin_params),
                list(fleets))  # fmt: skip
    ran = run_all(world, jobs, workers, progress)
    rows = []
    for j in jobs:
        man = json.loads((Path(j.out_dir) / "manifest.json").read_text())
        rows.append(
            {
                "guidance": j.guidance,
                "seed": j.seed,
                "run_dir": j.out_dir,
                "config_sha256": man["config_sha256"],
                **run_metrics(Path(j.out_dir)),
            }
        )
    units = {m: u for m, (_, u, _) in METRICS.items() if u}
    units.update(los_events_per_fh="1/h", nmac_events_per_fh="1/h", rmst_horizon_s="s")
    cols = list(rows[0])

    def typ(c: str) -> pa.DataType:
        if c in ("guidance", "run_dir", "config_sha256"):
            return pa.string()
        return pa.int64() if c == "seed" else pa.float64()

    fields = [pa.field(c, typ(c), metadata={"unit": units[c]} if c in units else None)
              for c in cols]  # fmt: skip
    meta = {"world": str(world), "guidance": ",".join(guidance), "seeds": str(seeds),
            "ci": CI_METHOD}  # fmt: skip
    tables.write_table(
        out / "comparison.parquet",
        tables.with_meta(pa.schema(fields), meta),
        {c: _column([r[c] for r in rows], typ(c)) for c in cols},
    )
    summary = summarise(rows, guidance)
    scols = list(summary[0])

    def styp(c: str) -> pa.DataType:
        if c in ("guidance", "metric"):
            return pa.string()
        return pa.int64() if c == "seeds" else pa.float64()

    tables.write_table(
        out / "summary.parquet",
        tables.with_meta(pa.schema([pa.field(c, styp(c)) for c in scols]), meta),
        {c: _column([r[c] for r in summary], styp(c)) for c in scols},
    )
    sep = json.loads((Path(jobs[0].out_dir) / "manifest.json").read_text())["config"]["separation"]
    pngs = _plots(out, rows, summary, guidance, sep)
    _report(out, world, guidance, seeds, summary, pngs, len(ran), len(jobs))
    return {"out_dir": str(out), "runs": len(jobs), "ran": len(ran), "summary": summary}


PLOTTED = (
    "los_per_fh",
    "nmac_per_fh",
    "collisions",
    "arrival_fraction",
    "arrivals_per_fh",
    "flight_time_rmst_s",
    "delay_s",
    "extra_distance_m",
    "resolution_fraction",
)


def _axis_label(m: str) -> str:
    unit = METRICS[m][1]
    if unit:
        return {"1/h": "per flight hour [1/h]", "s": "time [s]", "m": "distance [m]",
                "h": "flight hours [h]"}.get(unit, f"[{unit}]")  # fmt: skip
    return "fraction [1]" if m.endswith("fraction") else "count per run [1]"


def _plots(out: Path, rows, summary, guidance, sep: dict[str, float]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    fig, axes = plt.subplots(3, 3, figsize=(14, 11))
    x = np.arange(len(guidance))
    for ax, m in zip(axes.ravel(), PLOTTED, strict=True):
        s = {r["guidance"]: r for r in summary if r["metric"] == m}
        mean = np.array([s[g]["mean"] for g in guidance], float)
        lo = np.array([s[g]["ci_low"] for g in guidance], float)
        hi = np.array([s[g]["ci_high"] for g in guidance], float)
        err = np.nan_to_num(np.vstack([mean - lo, hi - mean]))
        ax.bar(x, np.nan_to_num(mean), yerr=err, capsize=4, color="tab:blue", alpha=0.55,
               label="mean, 95 % t interval")  # fmt: skip
        for gi, g in enumerate(guidance):  # per-seed points (loops over plugins, not agents)
            v = np.array([r[m] for r in rows if r["guidance"] == g], float)
            jit = (np.arange(v.size) - (v.size - 1) / 2) * (0.5 / max(v.size, 1))
            ax.plot(gi + jit, v, "o", ms=3.5, color="black", alpha=0.7,
                    label="one seed" if gi == 0 else None)  # fmt: skip
        ax.set_xticks(x, guidance, rotation=30)
        ax.set_title(METRICS[m][0], fontsize=9)
        ax.set_ylabel(_axis_label(m))
        ax.set_xlabel("guidance plugin")
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("per plugin: mean over seeds (bars, 95 % Student-t interval) and each seed (dots)")
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=110)
    plt.close(fig)
    names.append("metrics.png")
    fig, ax = plt.subplots(figsize=(8, 5))
    for g in guidance:
        ms = []
        for r in rows:
            if r["guidance"] == g:
                col = (
                    pq.read_table(
                        Path(r["run_dir"]) / "agents.parquet", columns=["min_separation_m"]
                    )
                    .column(0)
                    .to_pylist()
                )
                ms += [v for v in col if v is not None]
        if ms:
            v = np.sort(ms)
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=g)
    lines = (
        (sep["nmac_vertical_m"], "NMAC half-height", ":"),
        (sep["vertical_m"], "LoS half-height", "-."),
        (sep["nmac_horizontal_m"], "NMAC radius", "--"),
        (sep["horizontal_m"], "LoS radius", "-"),
    )
    for d, label, ls in lines:
        ax.axvline(d, color="grey", ls=ls, lw=1, label=f"{label} {d:.0f} m")
    ax.set_xlabel("per-flight minimum 3-D separation to any other aircraft [m] (within 1 km)")
    ax.set_ylabel("fraction of flights [1]")
    ax.set_title("ECDF of minimum separation; below a half-height every pair is inside that "
                 "cylinder, above a radius none is", fontsize=8)  # fmt: skip
    ax.set_xlim(left=0)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "min_separation.png", dpi=110)
    plt.close(fig)
    names.append("min_separation.png")
    return names


def _fmt(x: float | None) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    if abs(x) < 1e-9:  # float noise of a difference of equal sums
        return "0"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:,.0f}"


def _report(out: Path, world: Path, guidance, seeds, summary, pngs, ran, total) -> None:
    from airspace.systems.safety import ENCOUNTER_GAP_S

    lines = [
        f"# Guidance comparison: {world.name}",
        "",
        f"{len(guidance)} plugins x {seeds} seeds, same traffic per seed ({ran} of {total} "
        f"runs executed now; the rest were already complete). Means over seeds with a {CI_METHOD} "
        "(mean -+ t(0.975, seeds - 1) s / sqrt(seeds), clipped to the metric's range: counts "
        "and rates >= 0, fractions <= 1); Δ rows are paired per-seed differences against "
        "`none` (course keeping only), with the same interval.",
        "",
        f"Losses of separation and NMACs count **encounters**: the episodes of one pair less "
        f"than {ENCOUNTER_GAP_S:.0f} s apart are one encounter, and an NMAC encounter is an "
        "encounter with an NMAC; the raw entries (every re-entry counted) are their own rows. "
        "Every flight counts: flights still airborne at the end (or collided) are censored in "
        "the flight-time estimators (restricted mean to the run duration, Kaplan-Meier median), "
        "and delay and extra distance (against the same route flown alone with course keeping) "
        "are means over arrived flights, to be read with the completion beside them.",
        "",
    ]
    if seeds < 5:
        lines += [
            f"**Only {seeds} seeds:** the intervals are wide (or undefined for one seed); rerun "
            "with `--seeds 10` or more before drawing conclusions (finished runs are reused).",
            "",
        ]
    head = "| metric | " + " | ".join(guidance) + " |"
    lines += [head, "|---|" + "---|" * len(guidance)]
    seen: dict[str, tuple[str, ...]] = {}
    omitted = []
    for m, (title, unit, _) in METRICS.items():
        cells = []
        for g in guidance:
            r = next(x for x in summary if x["guidance"] == g and x["metric"] == m)
            cell = _fmt(r["mean"])
            if np.isfinite(r["ci_low"]):
                cell += f" [{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}]"
            if np.isfinite(r["diff_vs_none"]):
                cell += f"<br>Δ {_fmt(r['diff_vs_none'])}"
                if np.isfinite(r["diff_ci_low"]):
                    cell += f" [{_fmt(r['diff_ci_low'])}, {_fmt(r['diff_ci_high'])}]"
            if m in TIME_METRICS:  # a time means little without the share that finished
                c = next(x for x in summary
                         if x["guidance"] == g and x["metric"] == "arrival_fraction")  # fmt: skip
                if np.isfinite(c["mean"]):
                    cell += f"<br>({100 * c['mean']:.0f} % of flights arrived)"
            cells.append(cell)
        label = f"{title}{f' [{unit}]' if unit else ''}"
        twin = RATE_OF.get(m)
        if twin is not None and seen.get(twin) == tuple(cells):  # flight hours = 1
            omitted.append(f"{label} (equal to the rate: {METRICS[twin][0]})")
            continue
        seen[m] = tuple(cells)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if omitted:
        lines += ["", "Counts equal to their rate in every cell are not repeated: "
                  + "; ".join(omitted) + "."]  # fmt: skip
    lines += [""] + [f"![{p}]({p})" for p in pngs] + [""]
    (out / "report.md").write_text("\n".join(lines))


def default_workers() -> int:
    """Worker processes: the machine's cores (each run is single-threaded by default)."""
    return max(1, os.cpu_count() or 1)
