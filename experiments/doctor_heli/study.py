"""Doctor-heli safety and response time vs background traffic density, per guidance plugin.

One command::

    python experiments/doctor_heli/study.py            # full sweep (see FULL), ~15-25 min
    python experiments/doctor_heli/study.py --quick    # tiny sweep for the tests (~30 s)

sweeps the background density (total aircraft: 20 % news/police helicopters on random routes,
10 % sightseeing loops, 70 % non-cooperative drones below 150 m) for each guidance plugin on the
procedural city (``worlds/doctor_heli_city.yaml``) and Helsinki
(``worlds/doctor_heli_helsinki.yaml``). The plugin flies the Doctor-heli and the background
helicopters; drones never avoid (``none``: hobby drones without detect-and-avoid). Runs go
through :func:`airspace.runner.run` in a process pool, one results folder each under
``<out>/runs/<world>/<plugin>/n<density>/s<seed>``; a run whose manifest says ``complete`` is
skipped (the sweep resumes after an interruption). Then ``runs.csv`` (one row per run),
``missions.csv`` (one row per dispatch), ``summary.csv`` (per world, plugin, density, with 95 %
confidence intervals), ``findings.md`` and ``doctor_heli_sweep.png`` are written to ``<out>``.

Confidence intervals: response and delay times by bootstrap over missions (2000 resamples,
seeded); paired differences (vs plugin ``none`` at the same density, vs the same plugin with no
background traffic) by bootstrap over the missions both runs served (the dispatches are the
same for a seed whatever the plugin and density); loss-of-separation and NMAC rates per
Doctor-heli flight hour with exact Poisson (Garwood) intervals on the counts.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
WORLDS = {"city": ROOT / "worlds/doctor_heli_city.yaml",
          "helsinki": ROOT / "worlds/doctor_heli_helsinki.yaml"}  # fmt: skip
PLUGINS = ["none", "avoidance", "avoidance_vw60", "iafb", "tcas", "mvp"]
#: Sweep labels that are a plugin with non-default parameters: label -> (plugin, params).
#: ``avoidance_vw60``: the paper's avoidance ignoring tracks more than 60 m (the LoS half
#: height) above or below (by default it reacts to traffic at any height difference).
VARIANTS = {"avoidance_vw60": ("avoidance", {"vertical_window_m": 60.0})}
FULL = {"densities": [0, 50, 150, 500], "seeds": [1, 2], "duration_s": 480.0, "plugins": PLUGINS,
        "worlds": list(WORLDS), "extra": []}  # fmt: skip
#: The quick mode adds one dispatch at t = 0 with a short lift-off delay, so that a mission
#: reaches the scene within its 150 s.
QUICK = {"densities": [0, 4], "seeds": [1], "duration_s": 150.0, "plugins": ["none", "mvp"],
         "worlds": ["city"], "extra": ["missions.liftoff_delay_s=5",
                                       "missions.dispatches.0={t_s: 0, site_m: [300, 400]}"]}

#: Mission settings of the study: times shortened so that a 10-minute run holds several
#: missions (realistic defaults are in the world files: 5 min lift-off delay, 15 min on scene).
STUDY = ["missions.liftoff_delay_s=60", "missions.on_scene_s=60", "missions.handover_s=30",
         "missions.dispatch_rate_per_h=45", "run.record_every_s=5"]  # fmt: skip
WORLD_STUDY = {
    "city": ["missions.bases.0.aircraft=2", "missions.bases.1.aircraft=2",
             "missions.bases.2={helipad: Hospital C helipad, aircraft: 2}"],
    "helsinki": ["missions.bases.0.aircraft=3", "missions.bases.1={helipad: Toolo, aircraft: 3}"],
}
#: Fleets of the world files: 0 doctor_heli, 1 helicopters, 2 drones, 3 sightseeing (loops).
GUIDED = (0, 1, 3)
PLUGIN_PARAMS = {"iafb": {"n_rays": 32}}  # fewer rays per fan than the default 128: cost


def plugin_of(label: str) -> tuple[str, dict]:
    """Plugin name and parameters of a sweep label."""
    if label in VARIANTS:
        return VARIANTS[label]
    return label, PLUGIN_PARAMS.get(label, {})


def split(n: int) -> tuple[int, int, int]:
    """Background density -> (helicopters, loops, drones)."""
    heli, loops = round(0.2 * n), round(0.1 * n)
    return heli, loops, n - heli - loops


def overrides(world: str, plugin: str, n: int, seed: int, duration_s: float,
              extra: list[str] = ()) -> list[str]:  # fmt: skip
    heli, loops, drones = split(n)
    out = [*STUDY, *WORLD_STUDY[world], *extra, f"run.seed={seed}", f"run.duration_s={duration_s}",
           f"fleets.1.count={heli}", f"fleets.2.count={drones}",
           f"missions.loops.0.count={loops}"]  # fmt: skip
    name, params = plugin_of(plugin)
    for fi in GUIDED:
        out.append(f"fleets.{fi}.guidance={name}")
        for k, v in params.items():
            out.append(f"fleets.{fi}.guidance_params.{k}={v}")
    return out


def run_dir(out: Path, world: str, plugin: str, n: int, seed: int) -> Path:
    return out / "runs" / world / plugin / f"n{n}" / f"s{seed}"


def is_complete(d: Path) -> bool:
    try:
        man = json.loads((d / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    return man.get("status") == "complete" and (d / "missions_summary.json").exists()


def _run_one(world: str, ov: list[str], d: str) -> tuple[str, float]:
    from airspace.config import schema
    from airspace.runner import run

    t0 = time.perf_counter()
    run(schema.load(WORLDS[world], ov), Path(d), argv=["doctor_heli/study.py", *ov])
    return d, time.perf_counter() - t0


def sweep(cfg: dict, out: Path, workers: int) -> None:
    jobs = []
    for world in cfg["worlds"]:
        for seed in cfg["seeds"]:
            for n in cfg["densities"]:
                for plugin in cfg["plugins"]:
                    d = run_dir(out, world, plugin, n, seed)
                    if not is_complete(d):
                        cost = (1 + n) * (4 if plugin == "iafb" else 1)
                        ov = overrides(world, plugin, n, seed, cfg["duration_s"], cfg["extra"])
                        jobs.append((cost, world, ov, str(d)))
    jobs.sort(key=lambda j: -j[0])  # longest first: the pool finishes together
    print(f"{len(jobs)} runs to do with {workers} workers", flush=True)
    if not jobs:
        return
    t0 = time.perf_counter()
    if workers <= 1:  # in this process (tests, debugging)
        for i, (_, w, ov, d) in enumerate(jobs, 1):
            d, wall = _run_one(w, ov, d)
            print(f"[{i}/{len(jobs)}] {wall:6.1f} s  {Path(d).relative_to(out)}", flush=True)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = [pool.submit(_run_one, w, ov, d) for _, w, ov, d in jobs]
        for i, fut in enumerate(as_completed(futs), 1):
            d, wall = fut.result()
            print(f"[{i}/{len(jobs)}] {wall:6.1f} s  {Path(d).relative_to(out)}  "
                  f"(elapsed {time.perf_counter() - t0:.0f} s)", flush=True)


# ---------------------------------------------------------------------------- statistics


def boot_mean(x: np.ndarray, rng: np.random.Generator, b: int = 2000) -> tuple[float, float, float]:
    """Mean and 95 % percentile-bootstrap interval (NaN when empty)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (np.nan, np.nan, np.nan)
    if x.size == 1:
        return (float(x[0]), np.nan, np.nan)
    means = x[rng.integers(0, x.size, (b, x.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def poisson_rate(k: int, exposure: float) -> tuple[float, float, float]:
    """Rate k / exposure with the exact (Garwood) 95 % interval."""
    from scipy.stats import chi2

    if exposure <= 0:
        return (np.nan, np.nan, np.nan)
    lo = chi2.ppf(0.025, 2 * k) / 2 if k > 0 else 0.0
    hi = chi2.ppf(0.975, 2 * (k + 1)) / 2
    return k / exposure, lo / exposure, hi / exposure


def collect(cfg: dict, out: Path):
    import pandas as pd
    import pyarrow.parquet as pq

    runs, missions = [], []
    for world in cfg["worlds"]:
        for seed in cfg["seeds"]:
            for n in cfg["densities"]:
                for plugin in cfg["plugins"]:
                    d = run_dir(out, world, plugin, n, seed)
                    if not is_complete(d):
                        continue
                    man = json.loads((d / "manifest.json").read_text())
                    ms = json.loads((d / "missions_summary.json").read_text())
                    s = man["summary"]
                    heli, loops, drones = split(n)
                    runs.append({
                        "world": world, "plugin": plugin, "density": n, "seed": seed,
                        "helicopters": heli, "loops": loops, "drones": drones,
                        "wall_s": s["wall_seconds"], "sim_s": s["sim_seconds"],
                        "all_los_events": s["los_events"], "all_nmac_events": s["nmac_events"],
                        "all_collisions": s["collisions"],
                        **{f"dh_{k}": v for k, v in ms.items()},
                    })  # fmt: skip
                    m = pq.read_table(d / "missions.parquet").to_pandas()
                    for c in ("status", "base", "hospital"):
                        m[c] = m[c].astype(str)
                    m.insert(0, "seed", seed)
                    m.insert(0, "density", n)
                    m.insert(0, "plugin", plugin)
                    m.insert(0, "world", world)
                    missions.append(m)
    return pd.DataFrame(runs), (pd.concat(missions, ignore_index=True) if missions else None)


def _paired(m, a: dict, b: dict, rng, col: str = "response_time_s"):
    """Mean paired difference of ``col`` (a - b) over missions both served, CI, pairs."""
    keys = ["world", "seed", "mission_id"]
    sa = m[np.all([m[k] == v for k, v in a.items()], axis=0)][[*keys, col]]
    sb = m[np.all([m[k] == v for k, v in b.items()], axis=0)][[*keys, col]]
    j = sa.merge(sb, on=keys, suffixes=("_a", "_b")).dropna()
    diff = (j[col + "_a"] - j[col + "_b"]).to_numpy()
    return (*boot_mean(diff, rng), int(diff.size))


def summarise(cfg: dict, out: Path):
    import pandas as pd

    runs, m = collect(cfg, out)
    runs.to_csv(out / "runs.csv", index=False)
    if m is None:
        return runs, None
    m.to_csv(out / "missions.csv", index=False)
    rng = np.random.default_rng(20261213)
    rows = []
    for (world, plugin, n), g in m.groupby(["world", "plugin", "density"], sort=False):
        r = runs[(runs.world == world) & (runs.plugin == plugin) & (runs.density == n)]
        fh = float(r.dh_doctor_heli_flight_hours.sum())
        row = {"world": world, "plugin": plugin, "density": int(n), "runs": len(r),
               "dispatched": len(g), "on_scene": int(g.response_time_s.notna().sum()),
               "dh_flight_hours": fh, "dh_lost": int((g.status == "lost").sum()),
               "all_collisions": int(r.all_collisions.sum())}  # fmt: skip
        for key in ("response_time_s", "flight_to_scene_s", "delay_to_scene_s", "wait_s",
                    "time_avoiding_s"):  # fmt: skip
            v, lo, hi = boot_mean(g[key].to_numpy(), rng)
            row.update({key[:-2] + "_mean_s": v, key[:-2] + "_lo_s": lo, key[:-2] + "_hi_s": hi})
        g = g.assign(los_heli_events=g.los_events - g.los_drone_events,
                     nmac_heli_events=g.nmac_events - g.nmac_drone_events)  # fmt: skip
        for key in ("los", "nmac", "los_drone", "nmac_drone", "los_heli", "nmac_heli"):
            k = int(g[f"{key}_events"].sum())
            v, lo, hi = poisson_rate(k, fh)
            row.update({f"{key}_events": k, f"{key}_per_fh": v, f"{key}_per_fh_lo": lo,
                        f"{key}_per_fh_hi": hi})  # fmt: skip
        d, lo, hi, k = _paired(m, {"world": world, "plugin": plugin, "density": n},
                               {"world": world, "plugin": "none", "density": n}, rng)  # fmt: skip
        row.update({"resp_vs_none_s": d, "resp_vs_none_lo_s": lo, "resp_vs_none_hi_s": hi,
                    "paired_vs_none": k})  # fmt: skip
        d0 = min(cfg["densities"])
        d, lo, hi, k = _paired(m, {"world": world, "plugin": plugin, "density": n},
                               {"world": world, "plugin": plugin, "density": d0}, rng)  # fmt: skip
        row.update({"resp_vs_empty_s": d, "resp_vs_empty_lo_s": lo, "resp_vs_empty_hi_s": hi,
                    "paired_vs_empty": k})  # fmt: skip
        d, lo, hi, k = _paired(m, {"world": world, "plugin": plugin, "density": n},
                               {"world": world, "plugin": plugin, "density": d0}, rng,
                               "flight_to_scene_s")  # fmt: skip
        row.update({"fly_vs_empty_s": d, "fly_vs_empty_lo_s": lo, "fly_vs_empty_hi_s": hi})
        d, lo, hi, k = _paired(m, {"world": world, "plugin": plugin, "density": n},
                               {"world": world, "plugin": "none", "density": n}, rng,
                               "flight_to_scene_s")  # fmt: skip
        row.update({"fly_vs_none_s": d, "fly_vs_none_lo_s": lo, "fly_vs_none_hi_s": hi})
        rows.append(row)
    s = pd.DataFrame(rows).sort_values(["world", "density", "plugin"])
    s.to_csv(out / "summary.csv", index=False, float_format="%.4g")
    return runs, s


def plot(s, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = list(dict.fromkeys(s.world))
    panels = [("los_per_fh", "LoS with background / DH flight hour"),
              ("nmac_per_fh", "NMAC with background / DH flight hour"),
              ("response_time", "response time, dispatch to on scene [s]"),
              ("nmac_heli_per_fh", "NMAC with helicopters / DH flight hour"),
              ("fly_vs_empty", "flight time to scene vs no traffic [s]"),
              ("on_scene", "missions on scene (of those dispatched)")]  # fmt: skip
    fig, axes = plt.subplots(len(worlds), len(panels), figsize=(3.6 * len(panels),
                                                                 3.4 * len(worlds)),
                             squeeze=False)  # fmt: skip
    for wi, world in enumerate(worlds):
        sw = s[s.world == world]
        for pi, (key, label) in enumerate(panels):
            ax = axes[wi, pi]
            for k, (plugin, g) in enumerate(sw.groupby("plugin", sort=False)):
                g = g.sort_values("density")
                x = g.density.to_numpy() + (k - 2) * 0.01 * max(1, g.density.max())
                if key == "on_scene":
                    y = lo = hi = g.on_scene / g.dispatched
                elif key.endswith("_per_fh"):
                    y, lo, hi = g[key], g[key + "_lo"], g[key + "_hi"]
                else:
                    y, lo, hi = g[key + "_mean_s" if key == "response_time" else key + "_s"], \
                        g[key + "_lo_s"], g[key + "_hi_s"]  # fmt: skip
                err = np.vstack([np.nan_to_num(y - lo), np.nan_to_num(hi - y)])
                ax.errorbar(x, y, yerr=np.maximum(err, 0), marker="o", capsize=3, label=plugin)
            ax.set_title(f"{world}: {label}", fontsize=9)
            ax.set_xlabel("background aircraft")
            ax.grid(alpha=0.3)
        axes[wi, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "doctor_heli_sweep.png", dpi=110)
    plt.close(fig)


def findings(s, runs, out: Path, cfg: dict, wall_s: float | None) -> None:
    lines = ["# Doctor-heli sweep: generated tables", "",
             f"Sweep: worlds {cfg['worlds']}, plugins {cfg['plugins']}, densities "
             f"{cfg['densities']}, seeds {cfg['seeds']}, {cfg['duration_s']:.0f} s each; "
             f"{len(runs)} runs, run wall time sum {runs.wall_s.sum():.0f} s"
             + (f", sweep wall time {wall_s:.0f} s." if wall_s else "."), "",
             "Rates are per Doctor-heli airborne flight hour with exact Poisson 95 % CIs; "
             "times are means with bootstrap 95 % CIs.", ""]  # fmt: skip

    def ci(v, lo, hi, f="{:.1f}"):
        if not np.isfinite(v):
            return "-"
        if not (np.isfinite(lo) and np.isfinite(hi)):
            return f.format(v)
        return f"{f.format(v)} [{f.format(lo)}, {f.format(hi)}]"

    for world in dict.fromkeys(s.world):
        lines += [f"## {world}", "",
                  "| density | plugin | missions on scene | DH flight h | LoS/FH | NMAC/FH | "
                  "NMAC with helicopters/FH | response s | wait s | flight to scene s | "
                  "flight vs none s | flight vs no traffic s | avoiding s/mission | DH lost | "
                  "all collisions |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for _, r in s[s.world == world].iterrows():
            lines.append(
                f"| {r.density} | {r.plugin} | {r.on_scene}/{r.dispatched} | "
                f"{r.dh_flight_hours:.2f} | {ci(r.los_per_fh, r.los_per_fh_lo, r.los_per_fh_hi)} | "
                f"{ci(r.nmac_per_fh, r.nmac_per_fh_lo, r.nmac_per_fh_hi)} | "
                f"{ci(r.nmac_heli_per_fh, r.nmac_heli_per_fh_lo, r.nmac_heli_per_fh_hi)} | "
                f"{ci(r.response_time_mean_s, r.response_time_lo_s, r.response_time_hi_s)} | "
                f"{ci(r.wait_mean_s, r.wait_lo_s, r.wait_hi_s)} | "
                f"{ci(r.flight_to_scene_mean_s, r.flight_to_scene_lo_s, r.flight_to_scene_hi_s)} | "
                f"{ci(r.fly_vs_none_s, r.fly_vs_none_lo_s, r.fly_vs_none_hi_s)} | "
                f"{ci(r.fly_vs_empty_s, r.fly_vs_empty_lo_s, r.fly_vs_empty_hi_s)} | "
                f"{ci(r.time_avoiding_mean_s, r.time_avoiding_lo_s, r.time_avoiding_hi_s)} | "
                f"{r.dh_lost} | {r.all_collisions} |")  # fmt: skip
        lines.append("")
    (out / "findings.md").write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sweep (tests)")
    ap.add_argument("--out", type=Path, default=None, help="results folder")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--summarise-only", action="store_true", help="no new runs")
    args = ap.parse_args(argv)
    cfg = QUICK if args.quick else FULL
    out = args.out or (HERE / ("quick" if args.quick else "results"))
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if not args.summarise_only:
        sweep(cfg, out, args.workers)
    wall = time.perf_counter() - t0
    if args.summarise_only and (out / "sweep.json").exists():  # keep the sweep's wall time
        wall = json.loads((out / "sweep.json").read_text()).get("wall_s", wall)
    runs, s = summarise(cfg, out)
    if s is None or s.empty:
        print("no complete runs", file=sys.stderr)
        return 1
    plot(s, out)
    findings(s, runs, out, cfg, wall if wall > 1 else None)
    (out / "sweep.json").write_text(json.dumps({**cfg, "wall_s": wall}, indent=2))
    print(f"wrote {out}/summary.csv, findings.md, doctor_heli_sweep.png ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
