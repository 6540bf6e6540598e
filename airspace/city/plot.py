"""Top-down PNG of a run: building footprints, trajectories and encounters (matplotlib, Agg).

Reads ``run_dir/trajectories.parquet`` (``t_s, agent_id, x_m, y_m, z_m``) and, when present,
``run_dir/events.parquet`` (``t_s, kind, agent_a, agent_b, x_m, y_m``). Footprints are grey,
darker with height. LOS starts are orange dots, NMACs red dots, collisions black crosses.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from airspace.errors import AssetError

if TYPE_CHECKING:
    from airspace.city.city import City

__all__ = ["plot_run"]

_EVENT_STYLE = {
    "los_start": {"c": "tab:orange", "marker": "o", "s": 18, "label": "LOS start"},
    "nmac": {"c": "red", "marker": "o", "s": 26, "label": "NMAC"},
    "collision": {"c": "black", "marker": "x", "s": 40, "label": "collision"},
}


def _read_table(path: Path, columns: list[str]):
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise AssetError(f"{path}:1:1: (file): not readable as Parquet: "
                         f"{str(exc).splitlines()[0][:200]}") from None  # fmt: skip
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise AssetError(f"{path}:1:1: (file): missing columns {missing}")
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in columns}


def plot_run(run_dir: Path, out_png: Path, city: City | None = None, *, dpi: int = 150) -> Path:
    """Draw a plan view of a run and save it as PNG.

    Parameters
    ----------
    run_dir : Path
        Run folder with ``trajectories.parquet`` and optionally ``events.parquet``.
    out_png : Path
        Output image.
    city : City or None
        Buildings to draw underneath; none when ``None``.
    dpi : int
        Resolution.

    Returns
    -------
    Path
        ``out_png``.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PolyCollection

    run_dir = Path(run_dir)
    traj_path = run_dir / "trajectories.parquet"
    if not traj_path.is_file():
        raise AssetError(f"{traj_path}:1:1: (file): not found (is {run_dir} a run folder?)")
    tr = _read_table(traj_path, ["t_s", "agent_id", "x_m", "y_m"])

    fig, ax = plt.subplots(figsize=(8, 8), layout="constrained")
    if city is not None and city.building_count:
        polys = [np.asarray(p.exterior.coords)[:, :2] for p in city.footprints]
        h = city.heights_m - city.ground_z_m
        shade = 0.85 - 0.6 * (h - h.min()) / max(float(np.ptp(h)), 1e-9)
        # a thin edge in the fill colour keeps slender buildings (a wall) visible at any zoom
        rgb = np.repeat(shade[:, None], 3, axis=1)
        pc = PolyCollection(polys, facecolors=rgb, edgecolors=rgb, linewidths=0.6, zorder=1)
        ax.add_collection(pc)
        if len(city.helipads):
            ax.scatter(
                city.helipads[:, 0],
                city.helipads[:, 1],
                marker="P",
                c="tab:green",
                s=40,
                zorder=4,
                label="helipad",
            )

    # One polyline per agent: sort by (agent, t) once, split where the agent changes.
    order = np.lexsort((tr["t_s"], tr["agent_id"]))
    aid = tr["agent_id"][order]
    xy = np.column_stack([tr["x_m"][order], tr["y_m"][order]]).astype(np.float64)
    if len(xy):
        cuts = np.flatnonzero(aid[1:] != aid[:-1]) + 1
        lines = [s for s in np.split(xy, cuts) if len(s) > 1]
        cmap = plt.get_cmap("tab20")
        lc = LineCollection(
            lines, colors=[cmap(i % 20) for i in range(len(lines))], linewidths=0.8, zorder=2
        )
        ax.add_collection(lc)

    ev_path = run_dir / "events.parquet"
    if ev_path.is_file():
        ev = _read_table(ev_path, ["kind", "x_m", "y_m"])
        kinds = np.asarray(ev["kind"]).astype(str)
        for kind, style in _EVENT_STYLE.items():
            m = kinds == kind
            if m.any():
                ax.scatter(ev["x_m"][m], ev["y_m"][m], zorder=3, **style)

    pts = [xy] if len(xy) else []
    if city is not None:
        span_city = float(np.max(np.ptp(city.bounds[:, :2], axis=0)))
        span_traj = float(np.max(np.ptp(xy, axis=0))) if len(xy) else 0.0
        if not len(xy) or span_traj > 0.25 * span_city:  # else zoom to where the traffic was
            pts.append(city.bounds[:, :2])
    if pts:
        allp = np.concatenate(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = (0.02 if len(pts) > 1 else 0.15) * float(np.max(hi - lo) or 1.0)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(run_dir.name)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8)
    if city is not None and city.kind in ("geojson", "osm_pbf"):
        ax.text(0.01, 0.01, "© OpenStreetMap contributors", transform=ax.transAxes, fontsize=7)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=dpi)
    plt.close(fig)
    return out_png
