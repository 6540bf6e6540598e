"""Where does information-amount feedback pay off in a city? (the urban-occlusion study)

    python experiments/urban_occlusion/run.py                 # both parts, ~40 CPU-minutes
    python experiments/urban_occlusion/run.py --part corner   # A: the street-corner sweep
    python experiments/urban_occlusion/run.py --part streets  # B: street traffic (streets.yaml)
    python experiments/urban_occlusion/run.py --quick --out /tmp/uo   # the pipeline in seconds

A (``corner.py``): the street-corner encounter swept over the own drone's offset from the
corner and the intruder's speed, ``none`` / ``avoidance`` / ``iafb`` (and IAFB with the paper's
information rule): miss distance, first sight, warning time. B (``streets.yaml``): the sweep
through the project's sweep machinery (its plan, run task, metrics and summaries, one run at a
time in this process), then the tables and figures. Tables and figures are written next to
this file (``--out`` elsewhere); raw run folders go to ``results/urban_occlusion/`` (not
committed). A rerun skips every run already complete for the same config and commit.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

import corner as cn  # noqa: E402

PLUGINS = ("none", "avoidance", "iafb", "mvp", "tcas")
#: metrics reported for part B (keys of airspace.results.metrics.METRICS)
B_METRICS = (
    "los_per_fh", "nmac_per_fh", "collisions", "arrival_fraction", "arrivals_per_fh",
    "flight_time_rmst_s", "flight_time_km_median_s", "delay_s", "information_fraction",
    "resolution_fraction", "avoiding_fraction", "min_sep_p05_m",
)  # fmt: skip
VARIANT_LABEL = {"none": "none", "avoidance": "avoidance", "iafb": "iafb",
                 "iafb_focus": "iafb (paper rule: focus)",
                 "iafb_matched": "iafb, intruder timed on it",
                 "iafb_focus_matched": "iafb focus, intruder timed on it"}  # fmt: skip


# ------------------------------------------------------------------------------ helpers


def write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    tmp.replace(path)


def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(text)
    tmp.replace(path)


def f1(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.1f}"


# ------------------------------------------------------------------------------ part A


def corner_part(out: Path, quick: bool) -> dict:
    if quick:
        variants, offsets, speeds = ("avoidance", "iafb", "iafb_matched"), (-3.0,), (2.5,)
    else:
        variants, offsets, speeds = tuple(cn.VARIANTS), cn.OFFSETS_M, cn.SPEEDS_MPS
    t0 = time.process_time()

    def progress(r):
        print(f"corner {r.variant:10s} v={r.intruder_v_mps:4.1f} y0={r.y0_m:5.1f}: miss "
              f"{r.miss_m:5.1f} m, seen {f1(r.first_seen_s)} s at {f1(r.first_seen_m)} m "
              f"({r.cpu_s:.1f} s CPU)", flush=True)  # fmt: skip

    rows = cn.sweep(variants, offsets, speeds, progress)
    cpu = time.process_time() - t0
    recs = [r.__dict__ for r in rows]
    write_csv(out / "corner.csv", recs)
    worst = {}
    for var in variants:
        for v in speeds:
            sub = [r for r in rows if r.variant == var and r.intruder_v_mps == v]
            w = min(sub, key=lambda r: r.miss_m)
            worst[(var, v)] = w
    # the tables and figures from the CSV as written (so --replot gives the same)
    replot(out, figures=not quick)
    return {"cpu_s": cpu, "runs": len(rows), "rows": rows, "worst": worst}


def corner_tables(rows, variants, offsets, speeds, worst) -> str:
    by = {(r.variant, r.intruder_v_mps, r.y0_m): r for r in rows}
    lines = ["## Miss distance [m] (own drone's closest approach to the intruder; * NMAC, "
             "below 15 m)\n"]  # fmt: skip
    head = "| intruder speed [m/s] | law | " + " | ".join(f"y0 = {y:g} m" for y in offsets)
    lines += [head + " | worst |", "|---|---|" + "---|" * (len(offsets) + 1)]
    for v in speeds:
        for var in variants:
            cells = []
            for y in offsets:
                r = by[(var, v, y)]
                cells.append(f"{r.miss_m:.1f}" + ("*" if r.nmac else "")
                             + (f" ({r.collisions} coll.)" if r.collisions else ""))  # fmt: skip
            lines.append(f"| {v:g} | {VARIANT_LABEL[var]} | " + " | ".join(cells)
                         + f" | {worst[(var, v)].miss_m:.1f} |")  # fmt: skip
    lines.append("\n## First sight of the intruder: warning time before the closest approach [s] "
                 "/ distance at first sight [m]\n")  # fmt: skip
    lines += [head + " |", "|---|---|" + "---|" * len(offsets)]
    for v in speeds:
        for var in variants:
            cells = [f"{f1(by[(var, v, y)].warning_s)} / {f1(by[(var, v, y)].first_seen_m)}"
                     for y in offsets]  # fmt: skip
            lines.append(f"| {v:g} | {VARIANT_LABEL[var]} | " + " | ".join(cells) + " |")
    lines.append("\n## Intruder timing: when it reaches the own lane [s] (the own drone's "
                 "arrival at x = 40 m: unimpeded 19 s, or as IAFB flies alone)\n")  # fmt: skip
    lines += [head + " |", "|---|---|" + "---|" * len(offsets)]
    for var in variants:
        cells = [f1(by[(var, speeds[0], y)].meet_s) for y in offsets]
        lines.append(f"| all | {VARIANT_LABEL[var]} | " + " | ".join(cells) + " |")
    lines.append("\n## Own speed at first sight [m/s] (unimpeded: 10)\n")
    lines += [head + " |", "|---|---|" + "---|" * len(offsets)]
    for v in speeds:
        for var in variants:
            cells = [f1(by[(var, v, y)].own_v_at_seen_mps) for y in offsets]
            lines.append(f"| {v:g} | {VARIANT_LABEL[var]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def corner_figures(rows, variants, offsets, speeds, fig: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig.mkdir(parents=True, exist_ok=True)
    by = {(r.variant, r.intruder_v_mps, r.y0_m): r for r in rows}
    # 1. heat maps of the miss distance
    ncol = min(3, len(variants))
    nrow = math.ceil(len(variants) / ncol)
    fh, axs = plt.subplots(nrow, ncol, figsize=(3.8 * ncol, 3.6 * nrow), sharey=True,
                           squeeze=False, gridspec_kw={"hspace": 0.45})  # fmt: skip
    axs = axs.ravel()
    for ax in axs[len(variants):]:
        ax.set_visible(False)
    vmax = max(r.miss_m for r in rows)
    for ax, var in zip(axs, variants, strict=False):
        m = np.array([[by[(var, v, y)].miss_m for y in offsets] for v in speeds])
        im = ax.imshow(m, origin="lower", aspect="auto", cmap="viridis", vmin=0, vmax=vmax)
        for i in range(len(speeds)):
            for j in range(len(offsets)):
                ax.text(j, i, f"{m[i, j]:.0f}", ha="center", va="center", fontsize=7,
                        color="w" if m[i, j] < 0.6 * vmax else "k")  # fmt: skip
        ax.set_xticks(range(len(offsets)), [f"{y:g}" for y in offsets])
        ax.set_yticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_xlabel("own offset from the corner y0 [m]")
        ax.set_title(VARIANT_LABEL[var], fontsize=10)
    for ax in axs[::ncol]:
        ax.set_ylabel("intruder speed [m/s]")
    fh.colorbar(im, ax=list(axs[: len(variants)]), label="miss distance [m]", shrink=0.9)
    fh.suptitle("Street corner: closest approach to the hidden intruder (NMAC below 15 m)",
                fontsize=10)  # fmt: skip
    fh.savefig(fig / "corner_miss_heatmap.png", dpi=110, bbox_inches="tight")
    plt.close(fh)
    # 2. miss distance against the offset, one panel per intruder speed (Fig. 11 transplanted)
    colors = {"none": "0.5", "avoidance": "#D55E00", "iafb": "#0072B2", "iafb_focus": "#009E73",
              "iafb_matched": "#56B4E9", "iafb_focus_matched": "#CC79A7"}  # fmt: skip
    fh, axs = plt.subplots(1, len(speeds), figsize=(3.3 * len(speeds), 3.2), sharey=True)
    for ax, v in zip(axs, speeds, strict=True):
        for var in variants:
            ax.plot(offsets, [by[(var, v, y)].miss_m for y in offsets], "o-", ms=3,
                    color=colors[var], label=VARIANT_LABEL[var])  # fmt: skip
        ax.axhline(cn.NMAC_M, color="k", lw=0.6, ls=":")
        ax.set_title(f"intruder {v:g} m/s", fontsize=10)
        ax.set_xlabel("own offset from the corner y0 [m]")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("miss distance [m]")
    axs[0].legend(fontsize=7)
    fh.savefig(fig / "corner_miss_vs_offset.png", dpi=110, bbox_inches="tight")
    plt.close(fh)
    # 3. worst case over the offsets per intruder speed, and the warning time
    fh, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for var in variants:
        a1.plot(speeds, [min(by[(var, v, y)].miss_m for y in offsets) for v in speeds], "o-",
                color=colors[var], label=VARIANT_LABEL[var])  # fmt: skip
    a1.axhline(cn.NMAC_M, color="k", lw=0.6, ls=":")
    a1.set_xlabel("intruder speed [m/s]")
    a1.set_ylabel("worst-case miss distance over y0 [m]")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=7)
    for var in [x for x in variants if x in ("avoidance", "iafb_matched")]:
        for v, mk in zip(speeds, "osD^", strict=False):
            a2.plot(offsets, [by[(var, v, y)].warning_s for y in offsets], marker=mk, ms=3,
                    color=colors[var], lw=0.8,
                    label=f"{VARIANT_LABEL[var]}, {v:g} m/s"
                    if var in ("avoidance", "iafb_matched") else None)  # fmt: skip
    a2.set_xlabel("own offset from the corner y0 [m]")
    a2.set_ylabel("first sight before closest approach [s]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=6, ncol=2)
    fh.savefig(fig / "corner_worst_and_warning.png", dpi=110, bbox_inches="tight")
    plt.close(fh)


def replot(out: Path, figures: bool = True) -> None:
    """Tables and figures of part A from ``corner.csv``."""
    import dataclasses

    types = {f.name: f.type for f in dataclasses.fields(cn.Row)}
    rows = []
    with (out / "corner.csv").open() as f:
        for rec in csv.DictReader(f):
            conv = {}
            for k, v in rec.items():
                t = types[k]
                conv[k] = (v == "True") if t == "bool" else int(v) if t == "int" else (
                    float(v) if t == "float" else v)  # fmt: skip
            rows.append(cn.Row(**conv))
    variants = list(dict.fromkeys(r.variant for r in rows))
    offsets = list(dict.fromkeys(r.y0_m for r in rows))
    speeds = list(dict.fromkeys(r.intruder_v_mps for r in rows))
    worst = {(v, s): min((r for r in rows if r.variant == v and r.intruder_v_mps == s),
                         key=lambda r: r.miss_m) for v in variants for s in speeds}  # fmt: skip
    write_text(out / "corner.md", corner_tables(rows, variants, offsets, speeds, worst))
    if figures:
        corner_figures(rows, variants, offsets, speeds, out / "figures")


# ------------------------------------------------------------------------------ part B


def streets_spec(quick: bool) -> dict:
    from airspace.config import yamlio

    doc = yamlio.load_yaml(HERE / "streets.yaml").data
    spec = json.loads(json.dumps(doc))  # plain dicts and lists
    if quick:
        spec["scenarios"] = {"city": spec["scenarios"]["city"]}
        spec["set"] = [s for s in spec["set"]
                       if not s.startswith(("fleets.0.count", "run.duration_s"))]  # fmt: skip
        spec["set"] += ["fleets.0.count=6", "run.duration_s=20"]
        spec["grid"] = {"equipage": {"noncoop": spec["grid"]["equipage"]["noncoop"]}}
        spec["plugins"]["names"] = ["none", "iafb"]
        spec["seeds"] = [1, 2]
    return spec


#: what the runs' results depend on: a complete run made at a commit that differs from this one
#: in none of these paths (and has the same config sha256) is reused
ENGINE_PATHS = ("airspace", "plugins", "worlds")


def reusable(task, code: dict) -> bool:
    """A complete run of the same config whose commit has the same engine code as this one."""
    from airspace import sweep as sw

    if sw.is_complete(task, code):
        return True
    if not sw.is_complete(task, same_code=False):
        return False
    import subprocess

    man = json.loads((Path(task.run_dir) / "manifest.json").read_text())
    # a run made with a dirty work tree counts as made at its commit: the study's own files may
    # change while it runs (the README says which runs these were)
    commit = str(man.get("git_commit") or "").removesuffix("-dirty")
    if not commit:
        return False
    same = subprocess.run(["git", "diff", "--quiet", commit, "HEAD", "--", *ENGINE_PATHS],
                          cwd=ROOT, capture_output=True, check=False)  # fmt: skip
    return same.returncode == 0


def streets_part(out: Path, raw: Path, quick: bool, seeds: list[int] | None = None) -> dict:
    from airspace import sweep as sw

    spec_doc = streets_spec(quick)
    if seeds:
        spec_doc["seeds"] = seeds
    spec, base = sw.load_spec(spec_doc, HERE)
    pl = sw.plan(spec, base, raw)
    code = sw.code_identity()
    cpu = 0.0
    times = {}
    tf = raw / "run_times.json"
    if tf.exists():
        times = json.loads(tf.read_text())
    # seed by seed: whenever the sweep stops, every cell has the same seeds done (paired)
    order = sorted(range(len(pl.tasks)), key=lambda i: (int(dict(pl.tasks[i].labels)["seed"]), i))
    for i in order:
        t = pl.tasks[i]
        if reusable(t, code):
            continue
        r = sw.run_task(t)
        cpu += r["cpu_s"]
        times[t.run_dir] = {"cpu_s": r["cpu_s"], "wall_s": r["wall_s"]}
        raw.mkdir(parents=True, exist_ok=True)
        write_text(tf, json.dumps(times))
        lab = " ".join(f"{k}={v}" for k, v in t.labels)
        s = r["summary"]
        print(f"[{i + 1}/{len(pl.tasks)}] {lab}: {r['cpu_s']:.1f} s CPU, {s['arrivals']} arrived, "
              f"los {s['los_events']}, nmac {s['nmac_events']}, coll {s['collisions']}",
              flush=True)  # fmt: skip
    rows, summary = sw.summarise(pl)
    total_cpu = sum(times.get(t.run_dir, {}).get("cpu_s", 0.0) for t in pl.tasks)
    keys = [k for k, _ in pl.tasks[0].labels if k not in ("seed",)]
    runs_out = [{**{k: r[k] for k in keys}, "seed": r["seed"],
                 **{m: r[m] for m in (*B_METRICS, "flight_hours", "flights", "arrivals",
                                      "los", "nmac")},
                 "cpu_s": times.get(r["run_dir"], {}).get("cpu_s", float("nan"))}
                for r in rows]  # fmt: skip
    add_distance_rates(runs_out, rows)
    write_csv(out / "streets_runs.csv", runs_out)
    summ = [{k: s[k] for k in (*[k for k in keys if k in s], "metric", "mean", "ci_low",
                                "ci_high", "diff_vs_none", "diff_ci_low", "diff_ci_high",
                                "seeds")}
            for s in summary if s["metric"] in B_METRICS]  # fmt: skip
    write_csv(out / "streets_summary.csv", summ)
    summ += distance_summary(runs_out, keys)
    checks = event_checks(pl)
    write_csv(out / "streets_events.csv", checks)
    write_text(out / "streets.md", streets_tables(summ, keys, checks))
    if not quick:
        streets_figures(summ, out / "figures")
    return {"cpu_s_this_call": cpu, "cpu_s_runs": total_cpu, "runs": len(pl.tasks),
            "summary": summ, "rows": runs_out, "checks": checks}  # fmt: skip


#: encounter rates per distance flown (a slow law meets fewer aircraft per hour; per kilometre
#: flown is the exposure of the same demand)
DISTANCE_METRICS = ("los_per_100km", "nmac_per_100km")


def add_distance_rates(runs_out: list[dict], rows: list[dict]) -> None:
    import pyarrow.parquet as pq

    for ro, r in zip(runs_out, rows, strict=True):
        km = float(np.nansum(pq.read_table(Path(r["run_dir"]) / "agents.parquet",
                                           columns=["flown_m"])["flown_m"].to_numpy(
                                               zero_copy_only=False))) / 1000.0  # fmt: skip
        ro["flown_km"] = km
        ro["los_per_100km"] = 100.0 * r["los"] / km if km else float("nan")
        ro["nmac_per_100km"] = 100.0 * r["nmac"] / km if km else float("nan")


def distance_summary(runs_out: list[dict], keys: list[str]) -> list[dict]:
    """Mean, Student-t interval and paired difference to ``none`` of the distance rates (the
    project's :func:`airspace.results.metrics.t_interval`)."""
    from airspace.results.metrics import t_interval

    cell_keys = [k for k in keys if k != "plugin"]
    out = []
    cells = list(dict.fromkeys(tuple(r[k] for k in cell_keys) for r in runs_out))
    for c in cells:
        sub = [r for r in runs_out if tuple(r[k] for k in cell_keys) == c]
        base = {r["seed"]: r for r in sub if r["plugin"] == "none"}
        for p in dict.fromkeys(r["plugin"] for r in sub):
            pr = {r["seed"]: r for r in sub if r["plugin"] == p}
            for m in DISTANCE_METRICS:
                mean, lo, hi = t_interval(np.array([pr[s][m] for s in sorted(pr)]))
                d = dlo = dhi = float("nan")
                if p != "none" and base:
                    d, dlo, dhi = t_interval(np.array([pr[s][m] - base[s][m]
                                                       for s in sorted(pr) if s in base]))
                out.append({**dict(zip(cell_keys, c, strict=True)), "plugin": p, "metric": m,
                            "mean": mean, "ci_low": max(lo, 0.0) if math.isfinite(lo) else lo,
                            "ci_high": hi, "diff_vs_none": d, "diff_ci_low": dlo,
                            "diff_ci_high": dhi, "seeds": len(pr)})  # fmt: skip
    return out


def event_checks(pl) -> list[dict]:
    """Per cell, from the events of every seed: mode changes, who manoeuvred, collisions, and
    whether traffic froze (flights still airborne at the end that flew under 1 m/s on average)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    cells: dict[tuple, dict] = {}
    for t in pl.tasks:
        d = Path(t.run_dir)
        if not (d / "events.parquet").exists():
            continue
        lab = tuple((k, v) for k, v in t.labels if k != "seed")
        c = cells.setdefault(lab, {**dict(lab), "runs": 0, "mode_changes": 0,
                                   "into_information": 0, "into_other_modes": 0,
                                   "flights": 0, "manoeuvred": 0, "informed": 0,
                                   "building_collisions": 0, "slow_unfinished": 0})  # fmt: skip
        ev = pq.read_table(d / "events.parquet", columns=["kind", "agent_a", "mode"])
        ag = pq.read_table(d / "agents.parquet").to_pydict()
        kind = ev["kind"]
        mc = ev.filter(pc.equal(kind, "mode_change"))
        modes = mc["mode"].to_pylist()
        c["runs"] += 1
        c["mode_changes"] += mc.num_rows
        c["into_information"] += sum(m in ("iafb",) for m in modes)
        c["into_other_modes"] += sum(m not in ("course", "iafb", "", None) for m in modes)
        c["flights"] += len(ag["agent_id"])
        c["manoeuvred"] += int(np.sum(np.asarray(ag["time_avoiding_s"], float) > 0))
        c["informed"] += int(np.sum(np.asarray(ag["time_information_s"], float) > 0))
        c["building_collisions"] += int(pc.sum(pc.equal(kind, "collision")).as_py() or 0)
        ft = np.asarray(ag["flight_time_s"], float)
        flown = np.asarray(ag["flown_m"], float)
        done = np.asarray(ag["arrived"], bool)
        c["slow_unfinished"] += int(np.sum(~done & (flown < 1.0 * ft) & (ft > 60)))
    return list(cells.values())


def streets_tables(summ, keys, checks) -> str:
    cell_keys = [k for k in keys if k != "plugin"]
    by = {(tuple(s[k] for k in cell_keys), s["plugin"], s["metric"]): s for s in summ}
    groups = list(dict.fromkeys(tuple(s[k] for k in cell_keys) for s in summ))
    plugins = list(dict.fromkeys(s["plugin"] for s in summ))

    def ci(s, f="{:.2f}", diff=False):
        if s is None:
            return "-"
        m, lo, hi = ((s["diff_vs_none"], s["diff_ci_low"], s["diff_ci_high"]) if diff
                     else (s["mean"], s["ci_low"], s["ci_high"]))  # fmt: skip
        if m is None or not math.isfinite(m):
            return "-"
        if lo is None or not math.isfinite(lo):
            return f.format(m)
        return f"{f.format(m)} [{f.format(lo)}, {f.format(hi)}]"

    cols = [("los_per_fh", "LoS enc./FH", "{:.1f}"), ("nmac_per_fh", "NMAC enc./FH", "{:.1f}"),
            ("collisions", "bldg coll./run", "{:.1f}"),
            ("arrival_fraction", "completion", "{:.2f}"),
            ("arrivals_per_fh", "arrivals/FH", "{:.1f}"),
            ("flight_time_rmst_s", "RMST flight [s]", "{:.0f}"),
            ("flight_time_km_median_s", "KM median [s]", "{:.0f}"),
            ("los_per_100km", "LoS enc./100 km", "{:.1f}"),
            ("nmac_per_100km", "NMAC enc./100 km", "{:.1f}"),
            ("information_fraction", "info. mode", "{:.2f}"),
            ("avoiding_fraction", "avoiding", "{:.2f}")]  # fmt: skip
    out = []
    for g in groups:
        name = ", ".join(f"{k} {v}" for k, v in zip(cell_keys, g, strict=True))
        out.append(f"### {name}: mean [95 % Student-t interval over seeds]\n")
        out.append("| law | " + " | ".join(c[1] for c in cols) + " |")
        out.append("|---|" + "---|" * len(cols))
        for p in plugins:
            out.append(f"| {p} | " + " | ".join(ci(by.get((g, p, m)), f) for m, _, f in cols)
                       + " |")  # fmt: skip
        out.append(f"\n{name}: paired difference against `none` on the same seeds "
                   "[95 % interval]\n")  # fmt: skip
        dcols = [c for c in cols if c[0] != "information_fraction"]
        out.append("| law | " + " | ".join(c[1] for c in dcols) + " |")
        out.append("|---|" + "---|" * len(dcols))
        for p in plugins:
            if p == "none":
                continue
            out.append(f"| {p} | " + " | ".join(ci(by.get((g, p, m)), f, diff=True)
                                                for m, _, f in dcols) + " |")  # fmt: skip
        out.append("")
    out.append("### Events, all seeds of a cell added up\n")
    ck = [k for k in checks[0] if k not in ("runs",)] if checks else []
    out.append("| " + " | ".join(ck) + " |")
    out.append("|" + "---|" * len(ck))
    for c in checks:
        out.append("| " + " | ".join(str(c[k]) for k in ck) + " |")
    return "\n".join(out) + "\n"


def streets_figures(summ, fig: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig.mkdir(parents=True, exist_ok=True)
    cell_keys = [k for k in ("scenario", "equipage") if k in summ[0]]
    groups = list(dict.fromkeys(tuple(s[k] for k in cell_keys) for s in summ))
    plugins = list(dict.fromkeys(s["plugin"] for s in summ))
    panels = [("los_per_fh", "LoS encounters per flight hour [1/h]"),
              ("nmac_per_fh", "NMAC encounters per flight hour [1/h]"),
              ("arrivals_per_fh", "completed flights per flight hour [1/h]"),
              ("flight_time_rmst_s", "restricted mean flight time [s]")]  # fmt: skip
    fh, axs = plt.subplots(1, len(panels), figsize=(4.0 * len(panels), 3.6))
    w = 0.8 / len(plugins)
    colors = ["0.5", "#D55E00", "#0072B2", "#009E73", "#CC79A7"]
    for ax, (m, title) in zip(axs, panels, strict=True):
        for j, p in enumerate(plugins):
            xs, ys, lo, hi = [], [], [], []
            for i, g in enumerate(groups):
                s = next((x for x in summ if x["plugin"] == p and x["metric"] == m
                          and tuple(x[k] for k in cell_keys) == g), None)  # fmt: skip
                if s is None:
                    continue
                xs.append(i + (j - (len(plugins) - 1) / 2) * w)
                ys.append(s["mean"])
                lo.append(s["mean"] - (s["ci_low"] if math.isfinite(s["ci_low"]) else s["mean"]))
                hi.append((s["ci_high"] if math.isfinite(s["ci_high"]) else s["mean"]) - s["mean"])
            ax.bar(xs, ys, w, yerr=[lo, hi], color=colors[j % len(colors)], label=p,
                   capsize=2, error_kw={"lw": 0.8})  # fmt: skip
        ax.set_xticks(range(len(groups)), ["\n".join(g) for g in groups], fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axs[0].legend(fontsize=7)
    fh.suptitle("Street traffic below the roofs: mean over seeds, 95 % Student-t intervals",
                fontsize=10)  # fmt: skip
    fh.savefig(fig / "streets_metrics.png", dpi=110, bbox_inches="tight")
    plt.close(fh)


# ------------------------------------------------------------------------------ main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("all", "corner", "streets"), default="all")
    ap.add_argument("--quick", action="store_true", help="a tiny version of both (tests)")
    ap.add_argument("--out", type=Path, default=None, help="tables and figures [this folder]")
    ap.add_argument("--replot", action="store_true",
                    help="part A: figures and tables again from corner.csv (no runs)")  # fmt: skip
    ap.add_argument("--seeds", default=None,
                    help="part B: only these seeds of streets.yaml (e.g. 1,2,3)")  # fmt: skip
    ap.add_argument("--raw", type=Path, default=None,
                    help="run folders [results/urban_occlusion/streets]")  # fmt: skip
    a = ap.parse_args(argv)
    out = a.out or HERE
    if a.quick and a.out is None:
        print("--out: give a folder for --quick (the committed tables stay as they are)",
              file=sys.stderr)  # fmt: skip
        return 2
    raw = a.raw or (out / "runs" if a.quick else ROOT / "results" / "urban_occlusion" / "streets")
    if a.replot:
        replot(out)
        return 0
    res = {"date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    if a.part in ("all", "corner"):
        r = corner_part(out, a.quick)
        res["corner"] = {"cpu_s": r["cpu_s"], "runs": r["runs"]}
    if a.part in ("all", "streets"):
        seeds = [int(x) for x in a.seeds.split(",")] if a.seeds else None
        r = streets_part(out, raw, a.quick, seeds)
        res["streets"] = {"cpu_s_this_call": r["cpu_s_this_call"], "cpu_s_runs": r["cpu_s_runs"],
                          "runs": r["runs"]}  # fmt: skip
    prev = {}
    if (out / "study.json").exists():
        prev = json.loads((out / "study.json").read_text())
    prev.update(res)
    from airspace.sweep import code_identity

    prev["code"] = code_identity()
    write_text(out / "study.json", json.dumps(prev, indent=1, default=str) + "\n")
    print(json.dumps(res, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
