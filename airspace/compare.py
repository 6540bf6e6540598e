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
metric: mean, 95 % bootstrap CI over seeds, paired difference to ``none``), ``OUT/report.md``
and PNG plots.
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

#: metric -> (column title, unit, higher is better)
METRICS: dict[str, tuple[str, str, bool]] = {
    "los_per_fh": ("losses of separation per flight hour", "1/h", False),
    "nmac_per_fh": ("NMACs per flight hour", "1/h", False),
    "los": ("losses of separation", "", False),
    "nmac": ("NMACs", "", False),
    "collisions": ("building and ground collisions", "", False),
    "min_sep_p05_m": ("5th percentile of per-flight minimum separation", "m", True),
    "min_sep_median_m": ("median per-flight minimum separation", "m", True),
    "extra_distance_m": ("mean extra distance per flight", "m", False),
    "delay_s": ("mean delay per flight", "s", False),
    "avoiding_fraction": ("fraction of flight time spent avoiding", "", False),
    "arrivals_per_fh": ("completed flights per flight hour (throughput)", "1/h", True),
    "flight_hours": ("flight hours", "h", True),
}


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
    doc = json.loads(man.read_text())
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


def run_metrics(run_dir: Path) -> dict[str, float]:
    """Per-run metrics from a results folder."""
    ag = pq.read_table(run_dir / "agents.parquet").to_pydict()
    ev = pq.read_table(run_dir / "events.parquet", columns=["kind"]).column("kind").to_pylist()
    fh = float(np.sum(ag["flight_time_s"])) / 3600.0
    los, nmac = ev.count("los_start"), ev.count("nmac")
    coll = ev.count("collision") + ev.count("ground_collision")
    ms = np.array([x for x in ag["min_separation_m"] if x is not None], float)
    done = np.asarray(ag["arrived"], bool)
    extra = np.asarray(ag["extra_distance_m"], float)[done]
    delay = np.asarray(ag["delay_s"], float)[done]
    avoid = float(np.sum(ag["time_avoiding_s"]))
    return {
        "flight_hours": fh,
        "los": float(los),
        "nmac": float(nmac),
        "collisions": float(coll),
        "los_per_fh": los / fh if fh else float("nan"),
        "nmac_per_fh": nmac / fh if fh else float("nan"),
        # flights that never came within range of anyone count as far apart
        "min_sep_p05_m": float(np.percentile(ms, 5)) if ms.size else float("nan"),
        "min_sep_median_m": float(np.median(ms)) if ms.size else float("nan"),
        "extra_distance_m": float(extra.mean()) if extra.size else float("nan"),
        "delay_s": float(delay.mean()) if delay.size else float("nan"),
        "avoiding_fraction": avoid / (fh * 3600.0) if fh else float("nan"),
        "flights": float(len(ag["agent_id"])),
        # delay and extra distance count completed flights only: read them with this
        "arrivals_per_fh": float(done.sum()) / fh if fh else float("nan"),
    }


def bootstrap_ci(x: np.ndarray, n_boot: int = 4000, seed: int = 0) -> tuple[float, float, float]:
    """Mean and 95 % percentile-bootstrap interval of ``x`` (NaNs dropped)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, (n_boot, x.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def summarise(rows: list[dict[str, Any]], guidance: list[str]) -> list[dict[str, Any]]:
    """One row per plugin and metric: mean, CI, and the paired difference to ``none``."""
    by = {(r["guidance"], r["seed"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    out = []
    for g in guidance:
        for m in METRICS:
            vals = np.array([by[(g, s)][m] for s in seeds if (g, s) in by])
            mean, lo, hi = bootstrap_ci(vals)
            d = dlo = dhi = float("nan")
            if "none" in guidance and g != "none":
                diff = np.array(
                    [
                        by[(g, s)][m] - by[("none", s)][m]
                        for s in seeds
                        if (g, s) in by and ("none", s) in by
                    ]
                )
                d, dlo, dhi = bootstrap_ci(diff)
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
    units = {
        "los_per_fh": "1/h",
        "nmac_per_fh": "1/h",
        "min_sep_p05_m": "m",
        "min_sep_median_m": "m",
        "extra_distance_m": "m",
        "delay_s": "s",
        "flight_hours": "h",
        "arrivals_per_fh": "1/h",
    }
    cols = list(rows[0])
    fields = [
        pa.field(
            c,
            pa.string()
            if c in ("guidance", "run_dir", "config_sha256")
            else pa.int64()
            if c == "seed"
            else pa.float64(),
            metadata={"unit": units[c]} if c in units else None,
        )
        for c in cols
    ]
    meta = {"world": str(world), "guidance": ",".join(guidance), "seeds": str(seeds)}
    tables.write_table(
        out / "comparison.parquet",
        tables.with_meta(pa.schema(fields), meta),
        {c: [r[c] for r in rows] for c in cols},
    )
    summary = summarise(rows, guidance)
    scols = list(summary[0])
    sfields = [
        pa.field(
            c,
            pa.string()
            if c in ("guidance", "metric")
            else pa.int64()
            if c == "seeds"
            else pa.float64(),
        )
        for c in scols
    ]
    tables.write_table(
        out / "summary.parquet", pa.schema(sfields), {c: [r[c] for r in summary] for c in scols}
    )
    pngs = _plots(out, rows, summary, guidance)
    _report(out, world, guidance, seeds, summary, pngs, len(ran), len(jobs))
    return {"out_dir": str(out), "runs": len(jobs), "ran": len(ran), "summary": summary}


def _plots(out: Path, rows, summary, guidance) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    shown = [
        "los_per_fh",
        "nmac_per_fh",
        "collisions",
        "extra_distance_m",
        "delay_s",
        "avoiding_fraction",
    ]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, m in zip(axes.ravel(), shown, strict=True):
        s = [r for r in summary if r["metric"] == m]
        mean = np.array([r["mean"] for r in s])
        err = np.array(
            [[r["mean"] - r["ci_low"] for r in s], [r["ci_high"] - r["mean"] for r in s]]
        )
        ax.bar(guidance, mean, yerr=np.nan_to_num(err), capsize=4, color="tab:blue", alpha=0.8)
        ax.set_title(METRICS[m][0], fontsize=9)
        ax.tick_params(axis="x", rotation=30)
    fig.suptitle("mean over seeds with 95 % bootstrap CI")
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=110)
    plt.close(fig)
    names.append("metrics.png")
    fig, ax = plt.subplots(figsize=(7, 4.5))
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
                ms += [x for x in col if x is not None]
        if ms:
            x = np.sort(ms)
            ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=g)
    ax.set_xlabel("per-flight minimum separation to any other aircraft [m] (within 1 km)")
    ax.set_ylabel("fraction of flights")
    ax.set_xlim(left=0)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "min_separation.png", dpi=110)
    plt.close(fig)
    names.append("min_separation.png")
    return names


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "n/a"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:,.0f}"


def _report(out: Path, world: Path, guidance, seeds, summary, pngs, ran, total) -> None:
    lines = [
        f"# Guidance comparison: {world.name}",
        "",
        f"{len(guidance)} plugins x {seeds} seeds, same traffic per seed ({ran} of {total} "
        "runs executed now; the rest were already complete). Means over seeds with 95 % "
        "percentile-bootstrap confidence intervals; paired differences are per seed against "
        "`none` (course keeping only).",
        "",
    ]
    if seeds < 5:
        lines += [
            f"**Only {seeds} seeds:** a percentile bootstrap over so few values is close to "
            "their [min, max] and under-covers; rerun with `--seeds 10` or more before "
            "drawing conclusions (finished runs are reused).",
            "",
        ]
    head = "| metric | " + " | ".join(guidance) + " |"
    lines += [head, "|---|" + "---|" * len(guidance)]
    for m, (title, unit, _) in METRICS.items():
        cells = []
        for g in guidance:
            r = next(x for x in summary if x["guidance"] == g and x["metric"] == m)
            cell = f"{_fmt(r['mean'])} [{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}]"
            if np.isfinite(r["diff_vs_none"]):
                cell += (
                    f"<br>Δ {_fmt(r['diff_vs_none'])} [{_fmt(r['diff_ci_low'])}, "
                    f"{_fmt(r['diff_ci_high'])}]"
                )
            cells.append(cell)
        lines.append(f"| {title}{f' [{unit}]' if unit else ''} | " + " | ".join(cells) + " |")
    lines += [""] + [f"![{p}]({p})" for p in pngs] + [""]
    (out / "report.md").write_text("\n".join(lines))


def default_workers() -> int:
    """Worker processes: the machine's cores (each run is single-threaded by default)."""
    return max(1, os.cpu_count() or 1)
