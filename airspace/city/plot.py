"""A figure of a run that a person reads (matplotlib, Agg).

Left, the plan view: buildings grey by roof height, every flight's track coloured by altitude
(or by guidance / fleet), where losses of separation happened as a hexagonal density layer,
NMACs and collisions as markers, a scale bar, axes in metres of the city frame. Right, altitude
against time for every flight with the same colours and the events at their times, and the run's
numbers (flight hours, event counts and rates per flight hour). The title names the world, the
guidance of each fleet, the number of aircraft and the simulated duration.

Reads ``run_dir/trajectories.parquet`` (``t_s, agent_id, x_m, y_m, z_m``; ``fleet`` and
``guidance`` when present), ``events.parquet`` and ``manifest.json`` when present.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from airspace.errors import AssetError

if TYPE_CHECKING:
    from airspace.city.city import City

__all__ = ["COLOR_BY", "EVENT_KINDS", "figure_run", "plot_run"]

EVENT_KINDS = ("los_start", "nmac", "collision", "ground_collision")
COLOR_BY = ("altitude", "guidance", "fleet")
_DOTS_UP_TO = 50  # losses of separation drawn as rings up to this many, as a density above
_MAX_SEGMENTS = 400_000  # track segments drawn at most; longer runs keep every k-th sample
_EVENT_LABEL = {
    "los_start": "loss of separation",
    "nmac": "NMAC",
    "collision": "collision",
    "ground_collision": "ground collision",
}
_PLURAL = {
    "los_start": "losses of separation",
    "nmac": "NMACs",
    "collision": "collisions",
    "ground_collision": "ground collisions",
}
_MARKER = {
    "nmac": {"marker": "x", "c": "#d62728", "s": 14, "linewidths": 0.9},
    "collision": {"marker": "X", "c": "black", "s": 60, "edgecolors": "white", "linewidths": 0.6},
    "ground_collision": {"marker": "v", "c": "#7b2cbf", "s": 50, "edgecolors": "white",
                         "linewidths": 0.6},  # fmt: skip
}


def _read_table(path: Path, columns: list[str], optional: Sequence[str] = ()):
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise AssetError(f"{path}:1:1: (file): not readable as Parquet: "
                         f"{str(exc).splitlines()[0][:200]}") from None  # fmt: skip
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise AssetError(f"{path}:1:1: (file): missing columns {missing}")
    cols = [*columns, *(c for c in optional if c in table.column_names)]
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in cols}


def _title(run_dir: Path, man: dict[str, Any], n_flights: int, t_end: float) -> str:
    cfg = man.get("config") or {}
    world = Path(man["scenario_file"]).stem if man.get("scenario_file") else run_dir.name
    parts = []
    for f in cfg.get("fleets", []):
        g = f.get("guidance", "none")
        if isinstance(g, list):
            g = " + ".join(f"{s.get('plugin')} {100 * s.get('fraction', 1):.0f} %" for s in g)
        n = f.get("count")
        what = f"{n} x {f.get('aircraft', '?')}" if n else f.get("aircraft", "?")
        parts.append(f"{f.get('name')} ({what}): {g}")
    dur = float((cfg.get("run") or {}).get("duration_s", t_end))
    peak = (man.get("summary") or {}).get("peak_airborne")
    head = f"{world}: {n_flights:,} flights" + (f" (up to {peak:,} airborne)" if peak else "")
    head += f" in {dur:,.0f} s simulated"
    if parts:
        head += "\nguidance per fleet: " + "; ".join(parts)
    return head


def _tracks(tr: dict[str, np.ndarray], keep_fleets: Sequence[str] | None):
    """Sort by (agent, t); drop other fleets; subsample to the segment budget."""
    order = np.lexsort((tr["t_s"], tr["agent_id"]))
    if keep_fleets and "fleet" in tr:
        f = np.asarray(tr["fleet"]).astype(str)[order]
        order = order[np.isin(f, list(keep_fleets))]
    aid = tr["agent_id"][order]
    k = max(1, int(np.ceil(len(order) / _MAX_SEGMENTS)))
    if k > 1:
        new = np.ones(len(aid), bool)
        new[1:] = aid[1:] != aid[:-1]
        start = np.maximum.accumulate(np.where(new, np.arange(len(aid)), 0))
        last = np.ones(len(aid), bool)
        last[:-1] = new[1:]
        sel = ((np.arange(len(aid)) - start) % k == 0) | last
        order, aid = order[sel], aid[sel]
    return order, aid


def _segments(cols: list[np.ndarray], aid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n-1 segments, 2 points, d) between consecutive samples of the same agent; the mask."""
    p = np.column_stack(cols).astype(np.float64)
    same = aid[1:] == aid[:-1]
    seg = np.stack([p[:-1], p[1:]], axis=1)[same]
    return seg, same


def plot_run(
    run_dir: Path,
    out_png: Path,
    city: City | None = None,
    *,
    dpi: int = 150,
    color_by: str = "altitude",
    fleets: Sequence[str] | None = None,
    events: Sequence[str] = EVENT_KINDS,
) -> Path:
    """Draw the run's figure (see :func:`figure_run`) and save it as PNG (atomically).

    Returns
    -------
    Path
        ``out_png``.
    """
    import matplotlib.pyplot as plt

    fig = figure_run(run_dir, city, color_by=color_by, fleets=fleets, events=events)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_png.with_name(out_png.stem + ".partial" + out_png.suffix)
    try:
        fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    tmp.replace(out_png)
    return out_png


def figure_run(
    run_dir: Path,
    city: City | None = None,
    *,
    color_by: str = "altitude",
    fleets: Sequence[str] | None = None,
    events: Sequence[str] = EVENT_KINDS,
):
    """The run's figure: plan view (``fig.axes[0]``), altitude over time (``fig.axes[1]``),
    the run's numbers (``fig.axes[2]``), colour bars after them.

    Parameters
    ----------
    run_dir : Path
        Run folder with ``trajectories.parquet`` and optionally ``events.parquet`` and
        ``manifest.json``.
    city : City or None
        Buildings to draw underneath; none when ``None``.
    color_by : str
        ``altitude`` (a colour bar in metres), ``guidance`` or ``fleet`` (a legend).
    fleets : sequence of str or None
        Draw only these fleets' tracks and the events that involve them; all when None.
    events : sequence of str
        Event kinds to draw (of ``los_start, nmac, collision, ground_collision``); empty: none.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.lines import Line2D
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    if color_by not in COLOR_BY:
        raise AssetError(f"--color: {color_by!r} is not one of {', '.join(COLOR_BY)}")
    bad = [e for e in events if e not in EVENT_KINDS]
    if bad:
        raise AssetError(f"--events: unknown kind {bad[0]!r}; known: {', '.join(EVENT_KINDS)}")
    run_dir = Path(run_dir)
    traj_path = run_dir / "trajectories.parquet"
    if not traj_path.is_file():
        raise AssetError(f"{traj_path}:1:1: (file): not found (is {run_dir} a run folder?)")
    tr = _read_table(traj_path, ["t_s", "agent_id", "x_m", "y_m", "z_m"], ["fleet", "guidance"])
    if fleets:
        known = set(np.unique(np.asarray(tr["fleet"]).astype(str))) if "fleet" in tr else set()
        unknown = [f for f in fleets if f not in known]
        if unknown:
            raise AssetError(f"--fleet: no fleet {unknown[0]!r} in this run; it has "
                             f"{', '.join(sorted(known)) or 'no fleet column'}")  # fmt: skip
    man_path = run_dir / "manifest.json"
    man = json.loads(man_path.read_text()) if man_path.is_file() else {}
    order, aid = _tracks(tr, fleets)
    x, y, z, t = (tr[c][order].astype(np.float64) for c in ("x_m", "y_m", "z_m", "t_s"))
    n_flights = len(np.unique(aid))

    fig = plt.figure(figsize=(15, 9), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.55, 1], height_ratios=[1.35, 1])
    ax = fig.add_subplot(gs[:, 0])
    axz = fig.add_subplot(gs[0, 1])
    axt = fig.add_subplot(gs[1, 1])
    axt.axis("off")

    # buildings, grey by roof height (darker is taller)
    if city is not None and city.building_count:
        polys = [np.asarray(p.exterior.coords)[:, :2] for p in city.footprints]
        h = city.heights_m - city.ground_z_m
        shade = 0.88 - 0.6 * (h - h.min()) / max(float(np.ptp(h)), 1e-9)
        rgb = np.repeat(shade[:, None], 3, axis=1)
        ax.add_collection(PolyCollection(polys, facecolors=rgb, edgecolors=rgb, linewidths=0.5,
                                         zorder=1))  # fmt: skip
        if len(city.helipads):
            ax.scatter(city.helipads[:, 0], city.helipads[:, 1], marker="P", c="tab:green", s=45,
                       edgecolors="white", linewidths=0.6, zorder=5, label="helipad")  # fmt: skip

    # tracks, coloured by altitude or by a category
    seg, same = _segments([x, y], aid)
    segz, _ = _segments([t, z], aid)
    zmid = 0.5 * (z[:-1] + z[1:])[same]
    lw = 0.9 if len(seg) < 50_000 else 0.5
    handles = []
    if color_by == "altitude":
        hi = float(np.percentile(z, 99.5)) if len(z) else 1.0
        norm = matplotlib.colors.Normalize(0.0, max(hi, 1.0))
        cmap = plt.get_cmap("viridis")
        for a, s in ((ax, seg), (axz, segz)):
            lc = LineCollection(s, cmap=cmap, norm=norm, linewidths=lw, alpha=0.85, zorder=2)
            lc.set_array(zmid)
            a.add_collection(lc)
        cb = fig.colorbar(lc, ax=ax, shrink=0.6, pad=0.01, aspect=30)
        cb.set_label("altitude z [m]")
    else:
        cat = np.asarray(tr.get(color_by, np.full(len(tr["t_s"]), "?"))).astype(str)[order]
        names, codes = np.unique(cat, return_inverse=True)
        cmap = plt.get_cmap("tab10")
        colors = np.array([cmap(i % 10) for i in range(len(names))])
        segc = colors[codes[:-1][same]]
        for a, s in ((ax, seg), (axz, segz)):
            a.add_collection(LineCollection(s, colors=segc, linewidths=lw, alpha=0.85, zorder=2))
        handles = [Line2D([], [], color=colors[i], lw=2, label=f"{color_by}: {n}")
                   for i, n in enumerate(names)]  # fmt: skip

    # events: losses of separation as a density layer, the rarer kinds as markers
    counts: dict[str, int] = {}
    los_xy = None
    ev_path = run_dir / "events.parquet"
    if ev_path.is_file() and events:
        ev = _read_table(ev_path, ["t_s", "kind", "x_m", "y_m"], ["z_m", "agent_a", "agent_b"])
        kinds = np.asarray(ev["kind"]).astype(str)
        ok = np.isfinite(ev["x_m"].astype(float)) & np.isfinite(ev["y_m"].astype(float))
        if fleets and "agent_a" in ev:
            ids = np.unique(aid)
            ok &= np.isin(ev["agent_a"], ids) | np.isin(ev.get("agent_b", ev["agent_a"]), ids)
        ez = ev["z_m"].astype(float) if "z_m" in ev else np.full(len(kinds), np.nan)
        for kind in events:
            m = (kinds == kind) & ok
            counts[kind] = int(m.sum())
            if not m.any():
                continue
            ex, ey = ev["x_m"][m].astype(float), ev["y_m"][m].astype(float)
            if kind == "los_start":
                los_xy = (ex, ey)
                axz.scatter(ev["t_s"][m], ez[m], s=6, c="#ff8c00", alpha=0.6, zorder=3,
                            label=_EVENT_LABEL[kind], edgecolors="none")  # fmt: skip
            else:
                style = _MARKER[kind]
                ax.scatter(ex, ey, zorder=4, label=f"{_EVENT_LABEL[kind]} ({m.sum():,})", **style)
                axz.scatter(ev["t_s"][m], ez[m], zorder=4, **style)

    # extent: the city, or the traffic when it used only a corner of a large city
    pts = [np.column_stack([x, y])] if len(x) else []
    if city is not None:
        span_city = float(np.max(np.ptp(city.bounds[:, :2], axis=0)))
        span_traj = float(np.max(np.ptp(pts[0], axis=0))) if pts else 0.0
        if not pts or span_traj > 0.25 * span_city:
            pts.append(city.bounds[:, :2])
    if pts:
        allp = np.concatenate(pts)
        lo, hi_ = allp.min(axis=0), allp.max(axis=0)
        pad = (0.02 if len(pts) > 1 else 0.15) * float(np.max(hi_ - lo) or 1.0)
        ax.set_xlim(lo[0] - pad, hi_[0] + pad)
        ax.set_ylim(lo[1] - pad, hi_[1] + pad)
        width = ax.get_xlim()[1] - ax.get_xlim()[0]
        bar = _nice(width / 5)
        ax.add_artist(AnchoredSizeBar(ax.transData, bar, _fmt_len(bar), "lower right", pad=0.5,
                                      sep=4, frameon=True, size_vertical=width / 250,
                                      color="black"))  # fmt: skip
    if los_xy is not None and len(los_xy[0]) > _DOTS_UP_TO:
        # regular hexagons about 1/18 of the map wide, under the tracks
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        nx = 18
        ny = max(1, round(nx * (y1 - y0) / (x1 - x0) / np.sqrt(3)))
        reds = matplotlib.colors.LinearSegmentedColormap.from_list(
            "los", plt.get_cmap("YlOrRd")(np.linspace(0.25, 1.0, 64)))
        hb = ax.hexbin(*los_xy, gridsize=(nx, ny), extent=(x0, x1, y0, y1), mincnt=1, cmap=reds,
                       alpha=0.6, linewidths=0.0, edgecolors="none", zorder=1.5)  # fmt: skip
        hb.set_clim(1, max(2, int(hb.get_array().max())))
        cbl = fig.colorbar(hb, ax=ax, shrink=0.6, pad=0.01, aspect=30)
        cbl.locator = matplotlib.ticker.MaxNLocator(integer=True)
        cbl.update_ticks()
        cbl.set_label("losses of separation per hexagon")
        handles.append(matplotlib.patches.Patch(color="#e34a33", alpha=0.6,
                       label=f"loss of separation density ({counts['los_start']:,})"))  # fmt: skip
    elif los_xy is not None:
        ax.scatter(*los_xy, marker="o", s=30, facecolors="none", edgecolors="#ff8c00",
                   linewidths=1.2, zorder=4,
                   label=f"loss of separation ({counts['los_start']:,})")  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m] (city frame)")
    ax.set_ylabel("y north [m]")
    ax.grid(alpha=0.15)
    if city is not None and city.building_count:
        handles.append(matplotlib.patches.Patch(color="0.55", label="building (darker: taller)"))
    h2, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + h2, loc="upper left", fontsize=8, framealpha=0.85)
    if city is not None and city.kind in ("geojson", "osm_pbf"):
        ax.text(0.01, 0.005, "buildings © OpenStreetMap contributors", transform=ax.transAxes,
                fontsize=7)  # fmt: skip

    axz.set_xlabel("time t [s]")
    axz.set_ylabel("altitude z [m]")
    axz.set_title("altitude over time", fontsize=10)
    if len(t):
        axz.set_xlim(float(t.min()), float(t.max()))
        axz.set_ylim(0, float(np.max(z)) * 1.05 + 1)
    if city is not None and city.building_count:
        axz.axhline(float(np.max(city.heights_m)), color="0.4", ls="--", lw=0.8)
        axz.text(axz.get_xlim()[1], float(np.max(city.heights_m)), "tallest building ",
                 va="bottom", ha="right", fontsize=7, color="0.3",
                 bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1})  # fmt: skip
    axz.grid(alpha=0.25)

    _numbers(axt, man, n_flights, counts, fleets)
    fig.suptitle(_title(run_dir, man, n_flights, float(t.max()) if len(t) else 0.0), fontsize=12)
    return fig


def _numbers(ax, man: dict[str, Any], n_flights: int, counts: dict[str, int], fleets) -> None:
    """The run's numbers as a small table of text."""
    s = man.get("summary") or {}
    fh = s.get("flight_hours")
    rows = [("flights drawn", f"{n_flights:,}" + (f" (fleets {', '.join(fleets)})" if fleets
                                                  else ""))]  # fmt: skip
    if fh is not None:
        rows.append(("flight hours (run)", f"{fh:,.2f}"))
    for kind in EVENT_KINDS:
        if kind in counts:
            rate = f"  ({counts[kind] / fh:,.2f} per flight hour)" if fh and not fleets else ""
            rows.append((_PLURAL[kind], f"{counts[kind]:,}{rate}"))
    if s.get("realtime_factor"):
        rows.append(("real-time factor", f"{s['realtime_factor']:,.1f}x"))
    y = 0.95
    for k, v in rows:
        ax.text(0.02, y, k, transform=ax.transAxes, fontsize=10, va="top", color="0.3")
        ax.text(0.45, y, v, transform=ax.transAxes, fontsize=10, va="top")
        y -= 0.1


def _nice(x: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above x."""
    if x <= 0:
        return 1.0
    e = 10 ** np.floor(np.log10(x))
    return float(max(m for m in (1, 2, 5, 10) if m * e <= x) * e)


def _fmt_len(m: float) -> str:
    return f"{m / 1000:g} km" if m >= 1000 else f"{m:g} m"
