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
from airspace.results.metrics import (  # noqa: F401  (the names compare has always offered)
    CI_METHOD,
    METRICS,
    RATE_OF,
    SIGNED,
    TIME_METRICS,
    run_metrics,
    summarise,
    t_interval,
)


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
    from airspace.config.overrides import cli_overrides

    base = cli_overrides(overrides, agents, duration_s, None, world)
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
            if ((f or {}).get("routes") or {}).get("kind", "random") in ("random", "streets")
        ]
    if not switch:
        raise ConfigError(
            f"{world}:1:1: fleets: no fleet with random or street routes to switch plugins on; "
            f"name the fleets to switch with --fleet (fleets: {', '.join(names)})"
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
        values = []
        for r in rows:
            if r["guidance"] == g:
                col = (
                    pq.read_table(
                        Path(r["run_dir"]) / "agents.parquet", columns=["min_separation_m"]
                    )
                    .column(0)
                    .to_pylist()
                )
                values += [v for v in col if v is not None]
        if values:
            v = np.sort(values)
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
