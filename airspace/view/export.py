"""Export a results folder to one self-contained HTML page (deck.gl inlined, no network).

Coordinates: every position goes through the city's own projection (``City.to_latlon``) and is
stored as longitude/latitude offsets from the city origin (deck.gl ``LNGLAT_OFFSETS``), so the
page agrees with the city frame to the projection's accuracy and an optional basemap lines up.
Trajectories travel as base64 typed arrays (float32 offsets, altitudes, times and speeds, uint8
modes); above ``max_points`` recorded samples each flight keeps every k-th sample plus its last
sample and every sample where its guidance mode changes.
"""

from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from airspace.errors import AssetError

if TYPE_CHECKING:
    from airspace.city.city import City

__all__ = ["DECKGL_VERSION", "EVENT_KINDS", "ViewStats", "write_view"]

DECKGL_VERSION = "9.3.11"
_HERE = Path(__file__).parent
_BUNDLE = _HERE / "vendor" / f"deckgl-{DECKGL_VERSION}.min.js"
_TEMPLATE = _HERE / "template.html"
EVENT_KINDS = ("los_start", "nmac", "collision", "ground_collision")
MAX_EVENTS = 20_000  # most severe first when a run has more


@dataclass(frozen=True)
class ViewStats:
    """What went into a page."""

    path: Path
    agents: int
    points_recorded: int
    points_drawn: int
    stride: int  # every k-th recorded sample is kept (1: all)
    events: int
    buildings: int
    bytes: int


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


def _strings(col) -> tuple[list[str], np.ndarray]:
    """A (dictionary) string column -> (sorted names, int codes)."""
    vals = np.asarray(col.to_numpy(zero_copy_only=False)).astype(str)
    names, codes = np.unique(vals, return_inverse=True)
    return [str(n) for n in names], codes.astype(np.int32)


def _read(path: Path, columns: list[str], required: bool = True):
    import pyarrow.parquet as pq

    if not path.is_file():
        if required:
            raise AssetError(f"{path}: not found (is {path.parent} a run folder?)")
        return None
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise AssetError(f"{path}: not readable as Parquet: {exc}") from exc
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise AssetError(f"{path}: missing columns {missing}")
    return table


def decimate(agent: np.ndarray, mode: np.ndarray, max_points: int) -> tuple[np.ndarray, int]:
    """Rows to keep of samples sorted by (agent, t): every k-th per flight, its last, mode changes.

    Returns the kept row indices (sorted) and k. ``max_points <= 0`` keeps everything.
    """
    n = len(agent)
    if n == 0 or max_points <= 0 or n <= max_points:
        return np.arange(n), 1
    k = math.ceil(n / max_points)
    new = np.ones(n, bool)
    new[1:] = agent[1:] != agent[:-1]
    start = np.maximum.accumulate(np.where(new, np.arange(n), 0))
    rank = np.arange(n) - start
    last = np.ones(n, bool)
    last[:-1] = new[1:]
    change = np.zeros(n, bool)
    change[1:] = (mode[1:] != mode[:-1]) & ~new[1:]
    keep = (rank % k == 0) | last | change
    return np.flatnonzero(keep), k


def _title(man: dict[str, Any], n_agents: int, t_end: float) -> str:
    cfg = man.get("config", {})
    world = Path(man.get("scenario_file", "run")).stem
    fleets = cfg.get("fleets", [])
    parts = []
    for f in fleets:
        g = f.get("guidance", "none")
        if isinstance(g, list):
            g = " + ".join(f"{s.get('plugin')} {100 * s.get('fraction', 1):.0f} %" for s in g)
        parts.append(f"{f.get('name')}: {g}")
    return f"{world} · {'; '.join(parts)} · {n_agents:,} aircraft · {t_end:,.0f} s"


def build_payload(
    run_dir: Path, city: City | None, *, max_points: int = 100_000
) -> tuple[dict[str, Any], dict[str, int]]:
    """The page's data (JSON-able) and counts, from a results folder."""
    run_dir = Path(run_dir)
    mpath = run_dir / "manifest.json"
    man = json.loads(mpath.read_text()) if mpath.is_file() else {}
    cols = ["t_s", "agent_id", "fleet", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps",
            "guidance", "mode"]  # fmt: skip
    tr = _read(run_dir / "trajectories.parquet", cols)
    t = tr.column("t_s").to_numpy()
    aid = tr.column("agent_id").to_numpy()
    order = np.lexsort((t, aid))
    mode_names, mode = _strings(tr.column("mode"))
    fleet_names, fleet = _strings(tr.column("fleet"))
    guid_names, guid = _strings(tr.column("guidance"))
    mode, fleet, guid, t, aid = mode[order], fleet[order], guid[order], t[order], aid[order]
    keep, stride = decimate(aid, mode, max_points)
    rows = order[keep]
    mode, fleet, guid, t, aid = mode[keep], fleet[keep], guid[keep], t[keep], aid[keep]
    x = tr.column("x_m").to_numpy()[rows].astype(np.float64)
    y = tr.column("y_m").to_numpy()[rows].astype(np.float64)
    z = tr.column("z_m").to_numpy()[rows].astype(np.float32)
    v = np.sqrt(sum(tr.column(f"v{c}_mps").to_numpy()[rows].astype(np.float64) ** 2 for c in "xyz"))

    origin = (
        tuple(city.origin[:2])
        if city is not None
        else tuple(man.get("config", {}).get("city", {}).get("origin", {}).get(k, 0.0)
                   for k in ("lat_deg", "lon_deg"))  # fmt: skip
    )
    lat0, lon0 = float(origin[0]), float(origin[1])

    def offsets(px: np.ndarray, py: np.ndarray) -> np.ndarray:
        if city is not None:
            ll = city.to_latlon(px, py)
        else:
            from airspace.city.geodesy import LocalProjection

            ll = LocalProjection(lat0, lon0).to_latlon(px, py)
        return np.column_stack([ll[:, 1] - lon0, ll[:, 0] - lat0])

    pos = np.empty((len(x), 3), np.float32)
    if len(x):
        pos[:, :2] = offsets(x, y)
    pos[:, 2] = z

    new = np.ones(len(aid), bool)
    new[1:] = aid[1:] != aid[:-1]
    starts = np.flatnonzero(new).astype(np.int32)
    ids = aid[starts]

    # per-flight attributes: aircraft type from agents.parquet when there
    aircraft_names: list[str] = ["?"]
    aircraft = np.zeros(len(ids), np.int32)
    ag = _read(run_dir / "agents.parquet", ["agent_id", "aircraft"], required=False)
    if ag is not None and ag.num_rows:
        names, codes = _strings(ag.column("aircraft"))
        aircraft_names = ["?", *names]
        a_ids = ag.column("agent_id").to_numpy()
        srt = np.argsort(a_ids)
        pos_in = np.searchsorted(a_ids[srt], ids)
        ok = (pos_in < len(a_ids)) & (a_ids[srt][np.minimum(pos_in, len(a_ids) - 1)] == ids)
        aircraft[ok] = codes[srt][pos_in[ok]] + 1

    # events
    ev_payload: dict[str, Any] = {"n": 0}
    ev = _read(run_dir / "events.parquet", ["t_s", "kind", "agent_a", "agent_b", "x_m", "y_m",
                                            "z_m", "d_h_m", "d_v_m"], required=False)  # fmt: skip
    if ev is not None and ev.num_rows:
        kinds = np.asarray(ev.column("kind").to_numpy(zero_copy_only=False)).astype(str)
        ex = ev.column("x_m").to_numpy(zero_copy_only=False).astype(np.float64)
        ey = ev.column("y_m").to_numpy(zero_copy_only=False).astype(np.float64)
        m = np.isin(kinds, EVENT_KINDS) & np.isfinite(ex) & np.isfinite(ey)
        idx = np.flatnonzero(m)
        sev = np.array([EVENT_KINDS.index(k) for k in kinds[idx]], np.int8)
        if len(idx) > MAX_EVENTS:  # keep the most severe, then the earliest
            pick = np.lexsort((ev.column("t_s").to_numpy()[idx], -sev))[:MAX_EVENTS]
            idx, sev = idx[pick], sev[pick]
        by_t = np.argsort(ev.column("t_s").to_numpy()[idx], kind="stable")  # the page bisects t
        idx, sev = idx[by_t], sev[by_t]

        def col(name: str) -> np.ndarray:
            return ev.column(name).to_numpy(zero_copy_only=False).astype(np.float64)[idx]

        epos = np.zeros((len(idx), 3), np.float32)
        if len(idx):
            epos[:, :2] = offsets(ex[idx], ey[idx])
            epos[:, 2] = np.nan_to_num(col("z_m"))
        ev_payload = {
            "n": len(idx),
            "kinds": list(EVENT_KINDS),
            "kind": _b64(sev.astype(np.uint8)),
            "pos": _b64(epos),
            "t": _b64(col("t_s").astype(np.float32)),
            "a": [int(v) for v in ev.column("agent_a").to_numpy()[idx]],
            "b": [int(v) for v in ev.column("agent_b").to_numpy()[idx]],
            "dh": _b64(np.nan_to_num(col("d_h_m"), nan=-1).astype(np.float32)),
            "dv": _b64(np.nan_to_num(col("d_v_m"), nan=-1).astype(np.float32)),
        }

    # buildings: rings as lon/lat offsets at the building's base height
    bld: list[dict[str, Any]] = []
    helipads: list[list[float]] = []
    if city is not None and city.building_count:
        import shapely

        rings, ring_of, counts = [], [], []
        for i, poly in enumerate(city.footprints):
            polys = getattr(poly, "geoms", [poly])
            for p in polys:
                for r in [p.exterior, *p.interiors]:
                    c = shapely.get_coordinates(r)
                    rings.append(c)
                    ring_of.append(i)
                    counts.append(len(c))
        allc = np.concatenate(rings)
        off = np.round(offsets(allc[:, 0], allc[:, 1]), 8)
        splits = np.split(off, np.cumsum(counts)[:-1])
        base = city.base_m
        tops = city.heights_m
        cur, last = None, -1
        for i, ring in zip(ring_of, splits, strict=True):
            b = float(base[i])
            pts = [[float(p[0]), float(p[1]), b] for p in ring]
            if i != last:
                top = float(tops[i])
                cur = {"p": [pts], "h": round(top - b, 2), "top": round(top, 1)}
                bld.append(cur)
                last = i
            else:
                cur["p"].append(pts)
        if len(city.helipads):
            hp = offsets(city.helipads[:, 0], city.helipads[:, 1])
            helipads = [[float(a), float(b), float(c)] for (a, b), c in
                        zip(hp, city.helipads[:, 2], strict=True)]  # fmt: skip

    # camera: on where the traffic flew (5-95 % of the samples), else on the city
    if len(x):
        lo = np.percentile(np.column_stack([x, y]), 5, axis=0)
        hi = np.percentile(np.column_stack([x, y]), 95, axis=0)
    elif city is not None:
        lo, hi = city.bounds[0, :2], city.bounds[1, :2]
    else:
        lo, hi = np.zeros(2), np.ones(2)
    cx, cy = (lo + hi) / 2
    c_off = offsets(np.array([cx]), np.array([cy]))[0]
    span = float(max(hi - lo)) * 1.15 + 400.0

    t_end = float(t.max()) if len(t) else 0.0
    payload = {
        "title": _title(man, len(ids), float(man.get("config", {}).get("run", {}).get(
            "duration_s", t_end))),  # fmt: skip
        "origin": [lon0, lat0],
        "osm": bool(city is not None and city.kind in ("geojson", "osm_pbf")),
        "camera": {"lon": lon0 + float(c_off[0]), "lat": lat0 + float(c_off[1]), "span_m": span},
        "t0": float(t.min()) if len(t) else 0.0,
        "t1": t_end,
        "names": {"fleet": fleet_names, "guidance": guid_names, "mode": mode_names,
                  "aircraft": aircraft_names},  # fmt: skip
        "flights": {
            "n": len(ids),
            "ids": [int(i) for i in ids],
            "start": _b64(starts),
            "fleet": _b64(fleet[starts].astype(np.uint8)),
            "guidance": _b64(guid[starts].astype(np.uint8)),
            "aircraft": _b64(aircraft.astype(np.uint8)),
        },
        "points": {
            "n": len(t),
            "pos": _b64(pos),
            "t": _b64(t.astype(np.float32)),
            "v": _b64(v.astype(np.float32)),
            "mode": _b64(mode.astype(np.uint8)),
        },
        "events": ev_payload,
        "buildings": bld,
        "helipads": helipads,
    }
    counts_ = {"agents": len(ids), "recorded": tr.num_rows, "drawn": len(t), "stride": stride,
               "events": int(ev_payload["n"]), "buildings": len(bld)}  # fmt: skip
    return payload, counts_


def _fill(template: str, values: dict[str, str]) -> str:
    """Replace each marker of the template (not of the inserted text) by its value."""
    import re

    pat = re.compile("|".join(re.escape(k) for k in values))
    return pat.sub(lambda m: values[m.group(0)], template)


def write_view(
    run_dir: Path,
    out_html: Path,
    city: City | None = None,
    *,
    max_points: int = 100_000,
    tiles: str | None = None,
) -> ViewStats:
    """Write the page for ``run_dir`` to ``out_html`` (atomically) and say what went in.

    Parameters
    ----------
    run_dir : Path
        A results folder (``airspace run``, a compare run, a Doctor-heli run).
    out_html : Path
        The page to write.
    city : City or None
        Buildings and the projection; without it positions use the manifest's origin.
    max_points : int
        Trajectory samples drawn at most (decimation above it); 0 keeps all.
    tiles : str or None
        A raster tile URL template (``{z}/{x}/{y}``) for a basemap; the page then loads tiles
        from that server. None: no basemap, nothing leaves the file.
    """
    payload, n = build_payload(run_dir, city, max_points=max_points)
    payload["tiles"] = tiles
    data = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    page = _fill(
        _TEMPLATE.read_text(encoding="utf-8"),
        {
            "<!--TITLE-->": html.escape(payload["title"]),
            "<!--DECKGL_VERSION-->": DECKGL_VERSION,
            "/*DECKGL*/": _BUNDLE.read_text(encoding="utf-8"),
            "/*DATA*/": data,
        },
    )
    out_html = Path(out_html)
    out_html.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_html.with_name(out_html.name + ".partial")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(out_html)
    return ViewStats(out_html, n["agents"], n["recorded"], n["drawn"], n["stride"], n["events"],
                     n["buildings"], out_html.stat().st_size)  # fmt: skip
