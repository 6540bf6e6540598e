"""Doctor-heli safety and response time vs background traffic density, per guidance plugin.

One command::

    python experiments/doctor_heli/study.py             # the pilot sweep (PILOT), ~20 min
    python experiments/doctor_heli/study.py --quick     # tiny sweep for the tests (~30 s)
    python experiments/doctor_heli/study.py --full      # the full design (FULL, sweep_full.yaml)
    python experiments/doctor_heli/study.py --estimate  # measure a few runs: FULL's CPU hours
    airspace sweep experiments/doctor_heli/sweep_full.yaml --scheduler tcp://host:8786

sweeps the background density (total aircraft: 20 % news/police helicopters on random routes,
10 % sightseeing loops, 70 % non-cooperative drones below 150 m) for each guidance plugin on the
procedural city (``worlds/doctor_heli_city.yaml``) and Helsinki
(``worlds/doctor_heli_helsinki.yaml``). The plugin flies the Doctor-heli and the background
helicopters; drones never avoid (``none``: hobby drones without detect-and-avoid). The sweep is
an :mod:`airspace.sweep` study (:func:`study`), one Dask task per run, one results folder each
under ``<out>/runs/scenario=<world>/density=<n>/plugin=<plugin>/seed=<k>`` (``scenario=`` only
with both worlds); a run whose manifest says ``complete`` for the same config and code is
skipped (the sweep resumes after an interruption), and the tables are also a hive-partitioned
dataset per table (``<out>/missions/...``). Then ``runs.csv`` (one row per run),
``missions.csv`` (one row per dispatch), ``summary.csv`` (per world, plugin, density, with 95 %
confidence intervals), ``findings.md`` and ``doctor_heli_sweep.png`` are written to ``<out>``.
Only numpy, pyarrow, scipy and matplotlib are used (no pandas).

Confidence intervals: response and delay times by bootstrap over missions (2000 resamples,
seeded); paired differences (vs plugin ``none`` at the same density, vs the same plugin with no
background traffic) by bootstrap over the missions both runs served (the dispatches are the
same for a seed whatever the plugin and density); loss-of-separation and NMAC rates per
Doctor-heli flight hour with exact Poisson (Garwood) intervals on the counts.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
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
#: The first sweep: every plugin, 2 seeds x 480 s per cell (about 11 dispatches per cell).
PILOT = {"densities": [0, 50, 150, 500], "seeds": [1, 2], "duration_s": 480.0, "plugins": PLUGINS,
         "worlds": list(WORLDS), "extra": []}  # fmt: skip
#: The headline comparison at a size that resolves it: none, tcas and mvp at two densities (and
#: none, for the paired "vs no traffic" differences) on both worlds, 20-minute runs, seeds
#: chosen so that every cell has at least 100 dispatches (``--estimate`` counts them).
FULL = {"densities": [0, 150, 500], "seeds": list(range(1, 13)), "duration_s": 1200.0,
        "plugins": ["none", "tcas", "mvp"], "worlds": list(WORLDS), "extra": []}  # fmt: skip
#: The headline comparison within one machine's budget: none, tcas and mvp at two background
#: densities (and none, for the paired "vs no traffic" differences) on both worlds, with the
#: mission load raised so that each 30-minute run serves about 50 missions: dispatches three
#: times as often (135 per hour) and three times the Doctor-heli aircraft at every base, so
#: that the queue stays short. Two seeds give at least 100 missions on scene per cell.
HEADLINE = {"densities": [0, 50, 150], "seeds": [1, 2], "duration_s": 1800.0,
            "plugins": ["none", "tcas", "mvp"], "worlds": list(WORLDS),
            "extra": ["missions.dispatch_rate_per_h=135"],
            "world_extra": {"city": ["missions.bases.0.aircraft=6", "missions.bases.1.aircraft=6",
                                     "missions.bases.2.aircraft=6"],
                            "helsinki": ["missions.bases.0.aircraft=9",
                                         "missions.bases.1.aircraft=9"]}}  # fmt: skip
#: The quick mode adds one dispatch at t = 0 with a short lift-off delay, so that a mission
#: reaches the scene within its 150 s.
QUICK = {"densities": [0, 4], "seeds": [1], "duration_s": 150.0, "plugins": ["none", "mvp"],
         "worlds": ["city"], "extra": ["missions.liftoff_delay_s=5",
                                       "missions.dispatches.0={t_s: 0, site_m: [300, 400]}"]}
#: The low-level variant (``--lowlevel``): the Doctor-heli's scene approach and departure fly
#: below the roofs along the streets (``missions.approach``) in the procedural city of
#: ``worlds/doctor_heli_lowlevel_city.yaml``, whose streets carry drones at 3-9 m that never
#: avoid. Worlds: ``city_low`` (drones without Remote ID: the Doctor-heli sees them only
#: visually, through the line of sight) and ``city_low_rid`` (drones broadcast Remote ID, blocked
#: by buildings, which the Doctor-heli receives). Densities are street drones; the plugin flies
#: the Doctor-heli only. Sized for one shared 2-core machine (about 25 CPU minutes).
LOWLEVEL_WORLDS = {"city_low": ROOT / "worlds/doctor_heli_lowlevel_city.yaml",
                   "city_low_rid": ROOT / "worlds/doctor_heli_lowlevel_city.yaml"}  # fmt: skip
LOWLEVEL = {"densities": [0, 150], "seeds": [1, 2, 3], "duration_s": 360.0,
            "plugins": ["none", "avoidance", "iafb", "mvp", "tcas"],
            "worlds": list(LOWLEVEL_WORLDS), "extra": [], "lowlevel": True}  # fmt: skip
#: Mission settings of the low-level variant: short timing, and many dispatches (in the first 3
#: minutes, so that most reach the scene within the 6-minute run) for several approaches per run.
LOWLEVEL_STUDY = ["missions.liftoff_delay_s=20", "missions.on_scene_s=60",
                  "missions.handover_s=30", "missions.dispatch_rate_per_h=240",
                  "missions.dispatch_until_s=180", "run.record_every_s=5"]  # fmt: skip
LOWLEVEL_WORLD_STUDY = {"city_low": ["fleets.1.remote_id=false"],
                        "city_low_rid": ["fleets.1.remote_id=true"]}  # fmt: skip
#: Calibration for ``--estimate``: one seed of every FULL cell, this long.
CALIBRATION_S = 120.0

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


def density_overrides(n: int) -> list[str]:
    heli, loops, drones = split(n)
    return [f"fleets.1.count={heli}", f"fleets.2.count={drones}",
            f"missions.loops.0.count={loops}"]  # fmt: skip


def plugin_overrides(label: str) -> list[str]:
    name, params = plugin_of(label)
    out = []
    for fi in GUIDED:
        out.append(f"fleets.{fi}.guidance={name}")
        out += [f"fleets.{fi}.guidance_params.{k}={v}" for k, v in params.items()]
    return out


def lowlevel_study(cfg: dict, name: str) -> dict:
    """The sweep study file of the low-level variant (``LOWLEVEL``)."""
    rel = {w: os.path.relpath(LOWLEVEL_WORLDS[w], HERE) for w in cfg["worlds"]}
    def plugin(label):
        name_, params = plugin_of(label)
        return [f"fleets.0.guidance={name_}",
                *[f"fleets.0.guidance_params.{k}={v}" for k, v in params.items()]]

    return {
        "name": name,
        "scenarios": {w: {"path": rel[w], "set": LOWLEVEL_WORLD_STUDY[w]} for w in cfg["worlds"]},
        "set": [*LOWLEVEL_STUDY, *cfg["extra"], f"run.duration_s={cfg['duration_s']}"],
        "grid": {
            "density": {str(n): [f"fleets.1.count={n}"] for n in cfg["densities"]},
            "plugin": {p: plugin(p) for p in cfg["plugins"]},
        },
        "seeds": list(cfg["seeds"]),
        "tables": ["events", "agents", "encounters", "missions"],
    }


def study(cfg: dict, name: str = "doctor_heli") -> dict:
    """The :mod:`airspace.sweep` study file of ``cfg`` (paths relative to this folder)."""
    if cfg.get("lowlevel"):
        return lowlevel_study(cfg, name)
    rel = {w: os.path.relpath(WORLDS[w], HERE) for w in cfg["worlds"]}
    return {
        "name": name,
        "scenarios": {
            w: {"path": rel[w], "set": [*WORLD_STUDY[w], *cfg.get("world_extra", {}).get(w, [])]}
            for w in cfg["worlds"]
        },
        "set": [*STUDY, *cfg["extra"], f"run.duration_s={cfg['duration_s']}"],
        "grid": {
            "density": {str(n): density_overrides(n) for n in cfg["densities"]},
            "plugin": {p: plugin_overrides(p) for p in cfg["plugins"]},
        },
        "seeds": list(cfg["seeds"]),
        "tables": ["events", "agents", "encounters", "missions"],
    }


def plan(cfg: dict, out: Path):
    from airspace import sweep as sw

    return sw.plan(*sw.load_spec(study(cfg), HERE), out)


def where(task, cfg: dict) -> tuple[str, str, int, int]:
    """(world, plugin, density, seed) of a sweep task."""
    lab = dict(task.labels)
    return (lab.get("scenario", cfg["worlds"][0]), lab["plugin"], int(lab["density"]),
            int(lab["seed"]))  # fmt: skip


def is_complete(task) -> bool:
    from airspace import sweep as sw

    # the sweep reruns runs of other code; the tables summarise whatever is complete
    return (sw.is_complete(task, same_code=False)
            and (Path(task.run_dir) / "missions_summary.json").exists())


def sweep(cfg: dict, out: Path, workers: int, scheduler: str | None = None) -> dict:
    """Run (resumably) every run of ``cfg`` on Dask; the sweep's own files land in ``out``."""
    from airspace import sweep as sw

    t0 = time.perf_counter()

    def progress(kind, task, done, total):
        w, p, n, s = where(task, cfg)
        if kind != "skipped":
            print(f"[{done}/{total}] {kind} {w} {p} n{n} s{s} "
                  f"(elapsed {time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip

    res = sw.sweep(study(cfg), out, workers=workers, scheduler=scheduler, progress=progress,
                   base=HERE)  # fmt: skip
    print(f"{res['runs']} runs: {res['ran']} ran, {res['skipped']} already complete, "
          f"{len(res['failed'])} failed", flush=True)  # fmt: skip
    for d, err in res["failed"]:
        print(f"error: {d}: {err}", file=sys.stderr)
    return res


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


#: Horizon of the restricted mean response time [s]: the mean of min(response, tau).
RESPONSE_TAU_S = 900.0


def response_observations(g: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(time, on scene) per dispatch: the response time where the aircraft landed on scene,
    else the time from the dispatch to the end of the run (censored: never dropped)."""
    resp = col(g, "response_time_s")
    seen = np.isfinite(resp)
    t = np.where(seen, resp, col(g, "run_end_s") - col(g, "t_dispatch_s"))
    return np.maximum(t, 0.0), seen


#: Horizon of the restricted mean flight time from lift-off to on scene [s].
FLIGHT_TAU_S = 600.0


def flight_observations(g: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(time, on scene) per mission that lifted off: lift-off to landing on scene, else
    lift-off to the end of the run (censored). Missions never assigned an aircraft (the queue)
    are not in it: this is the guidance's share of the response time."""
    lift = col(g, "t_liftoff_s")
    keep = np.isfinite(lift)
    on = col(g, "t_on_scene_s")[keep]
    seen = np.isfinite(on)
    t = np.where(seen, on, col(g, "run_end_s")[keep]) - lift[keep]
    return np.maximum(t, 0.0), seen


def _km_boot(t, e, tau, rng, b, prefix) -> dict:
    from airspace.results import survival

    out = {f"{prefix}_km_median_s": survival.km_median(t, e),
           f"{prefix}_rmst_s": survival.restricted_mean(t, e, tau)}  # fmt: skip
    nan = {f"{prefix}_km_median_lo_s": np.nan, f"{prefix}_km_median_hi_s": np.nan,
           f"{prefix}_rmst_lo_s": np.nan, f"{prefix}_rmst_hi_s": np.nan}  # fmt: skip
    if t.size < 2:
        return {**out, **nan}
    idx = rng.integers(0, t.size, (b, t.size))
    med = np.array([survival.km_median(t[i], e[i]) for i in idx])
    rm = np.array([survival.restricted_mean(t[i], e[i], tau) for i in idx])
    lo_m, hi_m = (np.percentile(med, [2.5, 97.5]) if np.isfinite(med).all()
                  else (np.nan, np.nan))  # fmt: skip
    lo_r, hi_r = np.percentile(rm, [2.5, 97.5])
    return {**out, f"{prefix}_km_median_lo_s": float(lo_m),
            f"{prefix}_km_median_hi_s": float(hi_m), f"{prefix}_rmst_lo_s": float(lo_r),
            f"{prefix}_rmst_hi_s": float(hi_r)}  # fmt: skip


def censored_flight(g: list[dict], rng: np.random.Generator, b: int = 1000) -> dict:
    """Kaplan-Meier median and restricted mean (to :data:`FLIGHT_TAU_S`) of the flight from
    lift-off to on scene, missions still airborne at the end censored, with 95 % bootstrap
    intervals over missions (seeded)."""
    t, e = flight_observations(g)
    return {**_km_boot(t, e, FLIGHT_TAU_S, rng, b, "fly"), "lifted_off": int(t.size),
            "never_assigned": int(np.sum(~np.isfinite(col(g, "t_assigned_s"))))}  # fmt: skip


def censored_response(g: list[dict], rng: np.random.Generator, b: int = 1000) -> dict:
    """Kaplan-Meier median and restricted mean (to :data:`RESPONSE_TAU_S`) of the response
    time over the dispatches of ``g``, unfinished missions censored, with 95 % percentile
    bootstrap intervals over dispatches (seeded)."""
    t, e = response_observations(g)
    return _km_boot(t, e, RESPONSE_TAU_S, rng, b, "resp")


def poisson_rate(k: int, exposure: float) -> tuple[float, float, float]:
    """Rate k / exposure with the exact (Garwood) 95 % interval."""
    from scipy.stats import chi2

    if exposure <= 0:
        return (np.nan, np.nan, np.nan)
    lo = chi2.ppf(0.025, 2 * k) / 2 if k > 0 else 0.0
    hi = chi2.ppf(0.975, 2 * (k + 1)) / 2
    return k / exposure, lo / exposure, hi / exposure


def collect(cfg: dict, out: Path) -> tuple[list[dict], list[dict] | None]:
    """One row per complete run and one per dispatch (with world, plugin, density, seed)."""
    import pyarrow.parquet as pq

    runs, missions = [], []
    for task in plan(cfg, out).tasks:
        if not is_complete(task):
            continue
        world, plugin, n, seed = where(task, cfg)
        d = Path(task.run_dir)
        man = json.loads((d / "manifest.json").read_text())
        ms = json.loads((d / "missions_summary.json").read_text())
        s = man["summary"]
        heli, loops, drones = (0, 0, n) if cfg.get("lowlevel") else split(n)
        runs.append({
            "world": world, "plugin": plugin, "density": n, "seed": seed,
            "helicopters": heli, "loops": loops, "drones": drones,
            "wall_s": s["wall_seconds"], "sim_s": s["sim_seconds"],
            "all_los_events": s["los_events"], "all_nmac_events": s["nmac_events"],
            "all_collisions": s["collisions"],
            **{f"dh_{k}": v for k, v in sorted(ms.items())},
        })  # fmt: skip
        for m in pq.read_table(d / "missions.parquet").to_pylist():
            missions.append({"world": world, "plugin": plugin, "density": n, "seed": seed,
                             "run_end_s": float(s["sim_seconds"]), **m})  # fmt: skip
    return runs, (missions or None)


def col(rows: list[dict], key: str) -> np.ndarray:
    """A float column of ``rows`` (None -> NaN)."""
    return np.array([np.nan if r[key] is None else r[key] for r in rows], float)


def select(rows: list[dict], **eq) -> list[dict]:
    return [r for r in rows if all(r[k] == v for k, v in eq.items())]


def write_csv(path: Path, rows: list[dict], float_format: str | None = None) -> None:
    """``rows`` as CSV: missing and NaN values empty, floats as ``float_format`` if given."""

    def cell(v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        if isinstance(v, float) and float_format:
            return float_format % v
        return v

    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        w.writerows([cell(r.get(c)) for c in cols] for r in rows)


def _paired(m: list[dict], a: dict, b: dict, rng, key: str = "response_time_s"):
    """Mean paired difference of ``key`` (a - b) over missions both served, CI, pairs."""
    keys = ("world", "seed", "mission_id")
    sb = {tuple(r[k] for k in keys): r[key] for r in select(m, **b)}
    diff = []
    for r in select(m, **a):
        vb = sb.get(tuple(r[k] for k in keys))
        va = r[key]
        if va is not None and vb is not None and np.isfinite(va) and np.isfinite(vb):
            diff.append(va - vb)
    diff = np.asarray(diff, float)
    return (*boot_mean(diff, rng), int(diff.size))


def summarise(cfg: dict, out: Path):
    runs, m = collect(cfg, out)
    write_csv(out / "runs.csv", runs)
    if m is None:
        return runs, None
    write_csv(out / "missions.csv", m)
    rng = np.random.default_rng(20261213)
    groups: dict[tuple, list[dict]] = {}
    for r in m:
        groups.setdefault((r["world"], r["plugin"], r["density"]), []).append(r)
    rows = []
    for (world, plugin, n), g in groups.items():
        r = select(runs, world=world, plugin=plugin, density=n)
        fh = float(sum(x["dh_doctor_heli_flight_hours"] for x in r))
        row = {"world": world, "plugin": plugin, "density": int(n), "runs": len(r),
               "dispatched": len(g), "on_scene": int(np.isfinite(col(g, "response_time_s")).sum()),
               "dh_flight_hours": fh, "dh_lost": sum(x["status"] == "lost" for x in g),
               "all_collisions": int(sum(x["all_collisions"] for x in r))}  # fmt: skip
        row.update(censored_response(g, rng))
        row.update(censored_flight(g, rng))
        for key in ("response_time_s", "flight_to_scene_s", "delay_to_scene_s", "wait_s",
                    "time_avoiding_s"):  # fmt: skip
            v, lo, hi = boot_mean(col(g, key), rng)
            row.update({key[:-2] + "_mean_s": v, key[:-2] + "_lo_s": lo, key[:-2] + "_hi_s": hi})
        counts = {k: col(g, f"{k}_events") for k in ("los", "nmac", "los_drone", "nmac_drone")}
        counts["los_heli"] = counts["los"] - counts["los_drone"]
        counts["nmac_heli"] = counts["nmac"] - counts["nmac_drone"]
        for key in ("los", "nmac", "los_drone", "nmac_drone", "los_heli", "nmac_heli"):
            k = int(counts[key].sum())
            v, lo, hi = poisson_rate(k, fh)
            row.update({f"{key}_events": k, f"{key}_per_fh": v, f"{key}_per_fh_lo": lo,
                        f"{key}_per_fh_hi": hi})  # fmt: skip
        here = {"world": world, "plugin": plugin, "density": n}
        d0 = min(cfg["densities"])
        d, lo, hi, k = _paired(m, here, {**here, "plugin": "none"}, rng)
        row.update({"resp_vs_none_s": d, "resp_vs_none_lo_s": lo, "resp_vs_none_hi_s": hi,
                    "paired_vs_none": k})  # fmt: skip
        d, lo, hi, k = _paired(m, here, {**here, "density": d0}, rng)
        row.update({"resp_vs_empty_s": d, "resp_vs_empty_lo_s": lo, "resp_vs_empty_hi_s": hi,
                    "paired_vs_empty": k})  # fmt: skip
        d, lo, hi, k = _paired(m, here, {**here, "density": d0}, rng, "flight_to_scene_s")
        row.update({"fly_vs_empty_s": d, "fly_vs_empty_lo_s": lo, "fly_vs_empty_hi_s": hi})
        d, lo, hi, k = _paired(m, here, {**here, "plugin": "none"}, rng, "flight_to_scene_s")
        row.update({"fly_vs_none_s": d, "fly_vs_none_lo_s": lo, "fly_vs_none_hi_s": hi})
        rows.append(row)
    rows.sort(key=lambda r: (r["world"], r["density"], r["plugin"]))
    write_csv(out / "summary.csv", rows, float_format="%.4g")
    return runs, rows


def plot(s, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = list(dict.fromkeys(r["world"] for r in s))
    panels = [("los_per_fh", "LoS with background / DH flight hour"),
              ("nmac_per_fh", "NMAC with background / DH flight hour"),
              ("resp_rmst", "response time, restricted mean to 900 s (censored) [s]"),
              ("nmac_heli_per_fh", "NMAC with helicopters / DH flight hour"),
              ("fly_vs_empty", "flight time to scene vs no traffic [s]"),
              ("on_scene", "missions on scene (of those dispatched)")]  # fmt: skip
    fig, axes = plt.subplots(len(worlds), len(panels), figsize=(3.6 * len(panels),
                                                                 3.4 * len(worlds)),
                             squeeze=False)  # fmt: skip
    for wi, world in enumerate(worlds):
        sw = select(s, world=world)
        for pi, (key, label) in enumerate(panels):
            ax = axes[wi, pi]
            for k, plugin in enumerate(dict.fromkeys(r["plugin"] for r in sw)):
                g = sorted(select(sw, plugin=plugin), key=lambda r: r["density"])
                dens = col(g, "density")
                x = dens + (k - 2) * 0.01 * max(1, dens.max())
                if key == "on_scene":
                    y = lo = hi = col(g, "on_scene") / col(g, "dispatched")
                elif key.endswith("_per_fh"):
                    y, lo, hi = col(g, key), col(g, key + "_lo"), col(g, key + "_hi")
                else:
                    y, lo, hi = col(g, key + "_mean_s" if key == "response_time" else key + "_s"), \
                        col(g, key + "_lo_s"), col(g, key + "_hi_s")  # fmt: skip
                err = np.vstack([np.nan_to_num(y - lo), np.nan_to_num(hi - y)])
                ax.errorbar(x, y, yerr=np.maximum(err, 0), marker="o", capsize=3, label=plugin)
            ax.set_title(f"{world}: {label}", fontsize=9)
            ax.set_xlabel("background aircraft")
            ax.grid(alpha=0.3)
        axes[wi, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "doctor_heli_sweep.png", dpi=110)
    plt.close(fig)


class _Row(dict):
    """A summary row whose keys read as attributes (``r.los_per_fh``)."""

    __getattr__ = dict.__getitem__


def findings(s, runs, out: Path, cfg: dict, wall_s: float | None) -> None:
    lines = ["# Doctor-heli sweep: generated tables", "",
             f"Sweep: worlds {cfg['worlds']}, plugins {cfg['plugins']}, densities "
             f"{cfg['densities']}, seeds {cfg['seeds']}, {cfg['duration_s']:.0f} s each; "
             f"{len(runs)} runs, run wall time sum {sum(r['wall_s'] for r in runs):.0f} s"
             + (f", sweep wall time {wall_s:.0f} s." if wall_s else "."), "",
             "Rates are per Doctor-heli airborne flight hour with exact Poisson 95 % CIs; "
             "times are means with bootstrap 95 % CIs. The response time counts every "
             "dispatch: one whose aircraft had not landed on scene when the run ended is "
             "censored there (Kaplan-Meier median; restricted mean to "
             f"{RESPONSE_TAU_S:.0f} s), never dropped; the on-scene-only mean is biased "
             "towards the missions that were fast enough to finish and is read beside "
             "'missions on scene'.", ""]  # fmt: skip

    def ci(v, lo, hi, f="{:.1f}"):
        if not np.isfinite(v):
            return "-"
        if not (np.isfinite(lo) and np.isfinite(hi)):
            return f.format(v)
        return f"{f.format(v)} [{f.format(lo)}, {f.format(hi)}]"

    for world in dict.fromkeys(r["world"] for r in s):
        lines += [f"## {world}", "",
                  "| density | plugin | missions on scene | never assigned | DH flight h | "
                  f"flight lift-off to scene, KM median s | restricted mean s (to "
                  f"{FLIGHT_TAU_S:.0f} s) | LoS/FH | NMAC/FH | "
                  "NMAC with helicopters/FH | response KM median s | response restricted "
                  f"mean s (to {RESPONSE_TAU_S:.0f} s) | response s, on-scene only | wait s | "
                  "flight to scene s | flight vs none s | flight vs no traffic s | "
                  "avoiding s/mission | DH lost | all collisions |",
                  "|---" * 19 + "|"]  # fmt: skip
        for r in map(_Row, select(s, world=world)):
            lines.append(
                f"| {r.density} | {r.plugin} | {r.on_scene}/{r.dispatched} | "
                f"{r.never_assigned} | {r.dh_flight_hours:.2f} | "
                f"{ci(r.fly_km_median_s, r.fly_km_median_lo_s, r.fly_km_median_hi_s)} | "
                f"{ci(r.fly_rmst_s, r.fly_rmst_lo_s, r.fly_rmst_hi_s)} | "
                f"{ci(r.los_per_fh, r.los_per_fh_lo, r.los_per_fh_hi)} | "
                f"{ci(r.nmac_per_fh, r.nmac_per_fh_lo, r.nmac_per_fh_hi)} | "
                f"{ci(r.nmac_heli_per_fh, r.nmac_heli_per_fh_lo, r.nmac_heli_per_fh_hi)} | "
                f"{ci(r.resp_km_median_s, r.resp_km_median_lo_s, r.resp_km_median_hi_s)} | "
                f"{ci(r.resp_rmst_s, r.resp_rmst_lo_s, r.resp_rmst_hi_s)} | "
                f"{ci(r.response_time_mean_s, r.response_time_lo_s, r.response_time_hi_s)} | "
                f"{ci(r.wait_mean_s, r.wait_lo_s, r.wait_hi_s)} | "
                f"{ci(r.flight_to_scene_mean_s, r.flight_to_scene_lo_s, r.flight_to_scene_hi_s)} | "
                f"{ci(r.fly_vs_none_s, r.fly_vs_none_lo_s, r.fly_vs_none_hi_s)} | "
                f"{ci(r.fly_vs_empty_s, r.fly_vs_empty_lo_s, r.fly_vs_empty_hi_s)} | "
                f"{ci(r.time_avoiding_mean_s, r.time_avoiding_lo_s, r.time_avoiding_hi_s)} | "
                f"{r.dh_lost} | {r.all_collisions} |")  # fmt: skip
        lines.append("")
    (out / "findings.md").write_text("\n".join(lines))


def estimate(cfg: dict, out: Path, workers: int) -> dict:
    """CPU hours of ``cfg`` from measured runs, and its dispatches per cell.

    Runs one seed of every cell for ``CALIBRATION_S`` simulated seconds (a sweep into
    ``out``), scales each run's measured CPU time to ``cfg``'s duration and seeds, and counts
    the dispatches of every seed (they depend on the world and seed only).
    """
    cal = {**cfg, "seeds": cfg["seeds"][:1], "duration_s": CALIBRATION_S}
    sweep(cal, out, workers)
    return estimate_from(cfg, out)


def estimate_from(cfg: dict, out: Path) -> dict:
    """:func:`estimate` from calibration runs already in ``out`` (its ``sweep.json`` times)."""
    import airspace
    from airspace.missions.controller import MissionState

    cal = {**cfg, "seeds": cfg["seeds"][:1], "duration_s": CALIBRATION_S}
    times = json.loads((out / "sweep.json").read_text())["run_times"]  # kept across reruns
    if len(times) < len(plan(cal, out).tasks):
        raise SystemExit(f"{out}: runs without measured times; remove the folder, run again")
    # a run's CPU time is a fixed part (world build, writing) and a part that grows with the
    # simulated time: split by the share of the run's wall time spent stepping
    stretch = cfg["duration_s"] / CALIBRATION_S
    cpu_s = 0.0
    for d, t in times.items():
        s = json.loads((Path(d) / "manifest.json").read_text())["summary"]
        stepping = s["sim_seconds"] / s["realtime_factor"] / s["wall_seconds"]
        cpu_s += t["cpu_s"] * ((1 - stepping) + stepping * stretch) * len(cfg["seeds"])
    measured_cpu = sum(t["cpu_s"] for t in times.values())
    wall_s = sum(t["wall_s"] for t in times.values())
    per_world = {}
    for world in cfg["worlds"]:
        n = 0
        for task in plan({**cfg, "worlds": [world], "plugins": ["none"],
                          "densities": [min(cfg["densities"])]}, out).tasks:  # fmt: skip
            sim = airspace.Simulation(task.path, task.overrides, backend="embree")
            n += int(sim.world.resources[MissionState].n)
        per_world[world] = n
    cells = len(cfg["worlds"]) * len(cfg["plugins"]) * len(cfg["densities"])
    pilot = HERE / "results" / "runs.csv"
    cross = None
    if pilot.exists():  # the pilot sweep's measured wall times, scaled the same way
        import pyarrow.csv as pcsv

        rows = pcsv.read_csv(pilot).to_pylist()
        cpu = 0.0
        for w in cfg["worlds"]:
            for p in cfg["plugins"]:
                for n in cfg["densities"]:
                    walls = [r["wall_s"] for r in select(rows, world=w, plugin=p, density=n)]
                    sim_s = [r["sim_s"] for r in select(rows, world=w, plugin=p, density=n)]
                    if walls:
                        cpu += float(np.mean(walls) / np.mean(sim_s)) * cfg["duration_s"]
        cross = round(cpu * len(cfg["seeds"]) / 3600.0, 2)
    return {
        "cpu_hours": round(cpu_s / 3600.0, 2),
        "cpu_hours_from_pilot_runs": cross,
        "runs": cells * len(cfg["seeds"]),
        "dispatches_per_cell": per_world,
        "measured": f"{len(times)} runs of {CALIBRATION_S:.0f} s (one per cell, seed "
                    f"{cfg['seeds'][0]}) on {os.cpu_count()} CPUs shared with other work, "
                    f"{time.strftime('%Y-%m-%d', time.gmtime())}: {measured_cpu:.0f} CPU s "
                    f"({wall_s:.0f} s of wall time under that load); each run's stepping "
                    "share scaled to the duration, times the seeds",
    }


def write_spec(cfg: dict, path: Path, notes: dict | None = None) -> None:
    import yaml

    doc = study(cfg)
    if notes:
        doc["notes"] = notes
    head = ("# The Doctor-heli study's full design as an airspace sweep (written by\n"
            "# `python experiments/doctor_heli/study.py --estimate`; edit FULL there).\n"
            "#   airspace sweep experiments/doctor_heli/sweep_full.yaml --workers 2\n"
            "#   airspace sweep experiments/doctor_heli/sweep_full.yaml --scheduler tcp://host:8786\n"
            "#   python experiments/doctor_heli/study.py --full   # same runs, then the tables\n")
    path.write_text(head + yaml.safe_dump(doc, sort_keys=False, width=100))


def parse_seeds(text: str) -> list[int]:
    """``"1-3,7"`` -> ``[1, 2, 3, 7]`` (ValueError on anything else)."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        lo, sep, hi = part.partition("-")
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise ValueError(part)
        seeds.extend(range(a, b + 1))
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(text)
    return seeds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sweep (tests)")
    ap.add_argument("--full", action="store_true", help="the full design (FULL)")
    ap.add_argument("--headline", action="store_true",
                    help="the headline comparison sized for one machine (HEADLINE)")
    ap.add_argument("--lowlevel", action="store_true",
                    help="the low-level variant: approaches below the roofs among street "
                    "drones (LOWLEVEL)")  # fmt: skip
    ap.add_argument("--estimate", action="store_true",
                    help="measure one short run per FULL cell; write sweep_full.yaml with the "
                    "estimated CPU hours")  # fmt: skip
    ap.add_argument("--out", type=Path, default=None, help="results folder")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    ap.add_argument("--summarise-only", action="store_true", help="no new runs")
    ap.add_argument("--plugins", default=None,
                    help="comma-separated subset of the design's plugins")  # fmt: skip
    ap.add_argument("--densities", default=None,
                    help="comma-separated subset of the design's densities")  # fmt: skip
    ap.add_argument("--seeds", default=None,
                    help="seeds to run instead of the design's: 1-8 or 1,2,5")  # fmt: skip
    args = ap.parse_args(argv)
    if args.estimate:
        est = estimate(FULL, args.out or HERE / "calibration", args.workers)
        write_spec(FULL, HERE / "sweep_full.yaml", est)
        print(json.dumps(est, indent=2))
        return 0
    cfg = dict(QUICK if args.quick else FULL if args.full else HEADLINE if args.headline
               else LOWLEVEL if args.lowlevel else PILOT)  # fmt: skip
    for key, arg, conv in (("plugins", args.plugins, str), ("densities", args.densities, int)):
        if arg:
            pick = [conv(x) for x in arg.split(",") if x.strip()]
            unknown = [x for x in pick if x not in cfg[key]]
            if unknown:
                ap.error(f"--{key}: {unknown[0]} is not in the design ({cfg[key]})")
            cfg[key] = pick
    if args.seeds:
        try:
            cfg["seeds"] = parse_seeds(args.seeds)
        except ValueError:
            ap.error(f"--seeds: {args.seeds!r} is not a list like 1-8 or 1,2,5")
    name = ("quick" if args.quick else "full" if args.full else "headline" if args.headline
            else "lowlevel" if args.lowlevel else "results")  # fmt: skip
    out = args.out or (HERE / name)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if not args.summarise_only:
        sweep(cfg, out, args.workers, args.scheduler)
    wall = time.perf_counter() - t0
    if args.summarise_only and (out / "study.json").exists():  # keep the sweep's wall time
        wall = json.loads((out / "study.json").read_text()).get("wall_s", wall)
    runs, s = summarise(cfg, out)
    if not s:
        print("no complete runs", file=sys.stderr)
        return 1
    plot(s, out)
    findings(s, runs, out, cfg, wall if wall > 1 else None)
    (out / "study.json").write_text(json.dumps({**cfg, "wall_s": wall}, indent=2))
    print(f"wrote {out}/summary.csv, findings.md, doctor_heli_sweep.png ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
