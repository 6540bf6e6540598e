"""Reproduce Higuchi, Ueno & Iwama (2011), Figs. 6-11, with the airspace-guidance-paper plugins.

Usage::

    python experiments/higuchi2011/run.py            # ~10 s: figures/, results*.csv, summary.json
    python experiments/higuchi2011/run.py --no-rays  # skip the ray-fan variant (~5 s)

Everything is computed here by the reference simulator (``airspace_guidance_paper.reference``),
which drives the plugin classes through the plugin contract. Nothing is typed in.
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import asdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from airspace_guidance_paper.reference import Run, Scenario, literal, simulate  # noqa: E402

HERE = Path(__file__).resolve().parent
CSV_COLUMNS = ["y0_m", "guidance", "min_distance_m", "group", "t_detect_s", "min_il_before_detect"]
COLORS = dict(zip((0.0, -10.0, -20.0, -30.0, -40.0), plt.cm.viridis(np.linspace(0, 0.9, 5))))


def _write_csv(path: Path, runs: list[Run]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, CSV_COLUMNS, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for run in runs:
            for r in run.summary:
                row = {k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()}
                w.writerow({**row, "y0_m": f"{r['y0_m']:g}"})


def _wall(ax) -> None:
    ax.plot([0, 0], [0, 1000], color="k", lw=4, solid_capstyle="butt", label="obstacle (wall)")


def fig_trajectories(run: Run, path: Path, title: str) -> None:
    """Figs. 7 and 10: plan view, diamonds every second, red markers at the minimum distance."""
    fig, ax = plt.subplots(figsize=(7.5, 6))
    _wall(ax)
    step = int(round(1.0 / run.scenario.dt_s))
    d = np.linalg.norm(run.pos - run.intruder, axis=2)
    for r, y0 in enumerate(run.scenario.y0_m):
        c = COLORS.get(y0, "C0")
        ax.plot(run.pos[:, r, 0], run.pos[:, r, 1], color=c, lw=1.2, label=f"evader y(0)={y0:g} m")
        ax.plot(run.pos[::step, r, 0], run.pos[::step, r, 1], "D", ms=2.5, color=c)
        k = d[:, r].argmin()
        ax.plot(*run.pos[k, r], "o", mfc="none", mec="r", ms=7)
        ax.plot(*run.intruder[k, r], "o", color="r", ms=5)
        grp = run.summary[r]["group"]
        ax.annotate(grp, run.pos[k, r], xytext=(4, 4), textcoords="offset points", fontsize=8)
    ax.plot(run.intruder[:, 0, 0], run.intruder[:, 0, 1], "k--", lw=1, label="intruder")
    ax.plot(run.intruder[::step, 0, 0], run.intruder[::step, 0, 1], "kD", ms=2)
    ax.set(xlim=(-160, 90), ylim=(-120, 70), xlabel="x [m]", ylabel="y [m]", aspect="equal")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def fig_inputs(run: Run, path: Path) -> None:
    """Fig. 6: a_x and a_y for y(0) = -20 and -30 m (with IAFB)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for y0, ls in ((-20.0, "-"), (-30.0, "--")):
        r = run.scenario.y0_m.index(y0)
        for i, ax in enumerate(axes):
            ax.plot(run.t, run.acc[:, r, i], ls, color=COLORS[y0], label=f"y(0)={y0:g} m")
        kd = run.visible[:, r].argmax()
        for ax in axes:
            ax.axvline(run.t[kd], color=COLORS[y0], lw=0.8, ls=":")
    axes[0].set_ylabel("a_x [m/s$^2$]")
    axes[1].set_ylabel("a_y [m/s$^2$]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title("Fig. 6 analogue: inputs with IAFB (dotted: intruder detected)", fontsize=10)
    for ax in axes:
        ax.set_ylim(-1.1, 1.1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def fig_series(run: Run, key: str, path: Path, ylabel: str, title: str, ylim=None) -> None:
    """Figs. 8 and 9: perceived risk and I_L against time, all y(0)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    data = getattr(run, key)
    for r, y0 in enumerate(run.scenario.y0_m):
        ax.plot(run.t, data[:, r], color=COLORS.get(y0, "C0"), label=f"y(0)={y0:g} m")
    if key == "il":
        ax.axhline(0.9, color="k", lw=0.8, ls=":", label="I_R = 0.9")
    ax.set(xlabel="time [s]", ylabel=ylabel)
    if ylim:
        ax.set_ylim(*ylim)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def fig_min_distance(iafb: Run, avoid: Run, path: Path, title: str, extra: Run | None = None):
    """Fig. 11: minimum distance against y(0), with IAFB (black) and without (white)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for run, style, label in (
        (iafb, dict(color="k"), "IAFB"),
        (avoid, dict(mfc="w", mec="k", color="k"), "w/o IAFB"),
    ):
        y = [r["y0_m"] for r in run.summary]
        d = [r["min_distance_m"] for r in run.summary]
        ax.plot(y, d, "-o", lw=0.8, ms=8, label=label, **style)
    if extra is not None:
        y = [r["y0_m"] for r in extra.summary]
        d = [r["min_distance_m"] for r in extra.summary]
        ax.plot(y, d, ":s", color="C1", ms=6, label="IAFB, ray-fan I_L (exact shadow)")
    ax.set(xlabel="initial position y(0) [m]", ylabel="minimum distance [m]", xlim=(-45, 5))
    ax.set_ylim(bottom=0)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run every study, write the figures, CSV tables and a JSON summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="output directory")
    ap.add_argument("--no-rays", action="store_true", help="skip the ray-fan IAFB variant")
    args = ap.parse_args(argv)
    out, figs = args.out, args.out / "figures"
    figs.mkdir(parents=True, exist_ok=True)

    sc = Scenario()
    runs = {g: simulate(g, scenario=sc) for g in ("iafb", "avoidance")}
    lit = {g: simulate(g, scenario=literal(sc)) for g in ("iafb", "avoidance")}
    rays = None if args.no_rays else simulate("iafb", {"info_model": "rays"}, sc)

    _write_csv(out / "results.csv", [runs["iafb"], runs["avoidance"]])
    _write_csv(out / "results_literal.csv", [lit["iafb"], lit["avoidance"]])
    if rays is not None:
        _write_csv(out / "results_rays.csv", [rays])
    summary = {
        "scenario": asdict(sc),
        "scenario_literal": asdict(literal(sc)),
        "runs": {f"{k}": v.summary for k, v in runs.items()},
        "runs_literal": {f"{k}": v.summary for k, v in lit.items()},
        "runs_rays": rays.summary if rays is not None else None,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")

    v = sc.intruder_speed_mps
    fig_inputs(runs["iafb"], figs / "fig06_inputs.png")
    fig_trajectories(
        runs["iafb"], figs / "fig07_trajectories_iafb.png",
        f"Fig. 7 analogue: with IAFB (intruder {v:g} m/s; red: positions at minimum distance)",
    )
    fig_series(runs["iafb"], "risk", figs / "fig08_risk.png", "perceived risk phi",
               "Fig. 8 analogue: perceived risk with IAFB (0 while not recognised)", (0, 1.05))
    fig_series(runs["iafb"], "il", figs / "fig09_il.png", "I_L",
               "Fig. 9 analogue: information of localization with IAFB", (0.4, 1.01))
    fig_series(runs["avoidance"], "il", figs / "fig09b_il_without_iafb.png", "I_L (analytic)",
               "I_L along the paths flown without IAFB", (0.4, 1.01))
    fig_trajectories(runs["avoidance"], figs / "fig10_trajectories_without_iafb.png",
                     f"Fig. 10 analogue: without IAFB (intruder {v:g} m/s)")
    fig_min_distance(runs["iafb"], runs["avoidance"], figs / "fig11_min_distance.png",
                     f"Fig. 11 analogue: minimum distance (intruder {v:g} m/s)", rays)
    fig_trajectories(lit["iafb"], figs / "fig07_literal_trajectories_iafb.png",
                     "Literal 10 m/s intruder, with IAFB: avoidance never engages")
    fig_min_distance(lit["iafb"], lit["avoidance"], figs / "fig11_literal_min_distance.png",
                     "Literal 10 m/s intruder: minimum distance")
    if rays is not None:
        fig_trajectories(rays, figs / "fig07_rays_trajectories_iafb.png",
                         "With IAFB, I_L from the ray fan (exact shadow), intruder 2.5 m/s")
        fig_series(rays, "il", figs / "fig09_rays_il.png", "I_L (ray fan)",
                   "I_L with IAFB driven by the ray-fan model", (0.4, 1.01))

    for name, rs in (("2.5 m/s", runs), ("literal 10 m/s", lit)):
        print(f"intruder {name}")
        for g, run in rs.items():
            for r in run.summary:
                print(f"  {g:9s} y0={r['y0_m']:6.1f}  dmin={r['min_distance_m']:7.2f} m  "
                      f"group={r['group']}  t_detect={r['t_detect_s']:6.2f} s  "
                      f"min I_L before={r['min_il_before_detect']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
