"""Street networks and the street graph that routes fly on, below the roofs.

A :class:`StreetNetwork` is the raw street centre-line geometry: nodes (x, y) in the city frame
and undirected segments between them. It comes from the procedural city's own street grid
(:func:`grid_network`), the ``highway`` ways of an OpenStreetMap ``.osm.pbf`` (:func:`osm_network`,
optional ``osmium`` package) or GeoJSON ``LineString`` features (:func:`geojson_network`).

A :class:`StreetGraph` fits a network to a city for one aircraft and one layer rule: each
segment gets its free half-width (distance to the nearest building footprint) and the rooftop
height of its street (the median roof within the corridor); segments too narrow for the rotor
disc plus the wall clearance are dropped; each direction of a segment flies the altitude layer of
its heading and is open only when that layer is far enough below the street's roofs. Shortest
paths run on the directed graph with ``scipy.sparse.csgraph`` (Dijkstra, batched over origins)
and are read back for all flights at once (a loop over path steps, vectorised over flights).
Nothing here imports the engine.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from airspace.errors import AssetError, ConfigError

__all__ = [
    "StreetGraph",
    "StreetNetwork",
    "build_street_graph",
    "geojson_network",
    "grid_network",
    "heading_sector",
    "osm_network",
]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Way tags that take a street off the open sky (below ground, inside or under a building).
_COVERED = {"tunnel", "covered", "indoor"}

OSMIUM_MISSING = (
    "streets from an OpenStreetMap .osm.pbf need the optional package osmium "
    "(pip install 'airspace[osm]'); without it, give the streets as GeoJSON LineStrings "
    "(network: geojson)"
)


@dataclass(frozen=True)
class StreetNetwork:
    """Street centre lines: ``nodes`` (N, 2) [m] in the city frame, ``edges`` (E, 2) node pairs."""

    nodes: F64
    edges: I64
    source: str

    @staticmethod
    def from_polylines(lines: list[F64], source: str, snap_m: float = 0.01) -> StreetNetwork:
        """Nodes shared by polylines (equal within ``snap_m``) become intersections."""
        if not lines:
            return StreetNetwork(np.zeros((0, 2)), np.zeros((0, 2), np.int64), source)
        pts = np.concatenate(lines)
        key = np.round(pts / snap_m).astype(np.int64)
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inv = inv.ravel()
        sizes = np.array([len(x) for x in lines])
        start = np.concatenate([[0], np.cumsum(sizes)])
        a = np.concatenate([inv[s : e - 1] for s, e in pairwise(start)])
        b = np.concatenate([inv[s + 1 : e] for s, e in pairwise(start)])
        return StreetNetwork(pts[first], _unique_edges(a, b), source)


def _unique_edges(a: I64, b: I64) -> I64:
    e = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0).astype(np.int64).reshape(-1, 2)


def grid_network(extent_m, block_m: float, street_m: float) -> StreetNetwork:
    """The street grid of a procedural city (``airspace.city.procedural``): the centre lines
    between its lots, one node per intersection."""
    ex, ey = extent_m
    pitch = block_m + street_m
    nx, ny = int(ex // pitch), int(ey // pitch)
    xs = np.arange(nx + 1) * pitch - 0.5 * nx * pitch
    ys = np.arange(ny + 1) * pitch - 0.5 * ny * pitch
    gx, gy = np.meshgrid(xs, ys, indexing="xy")  # node (j, i) = j * (nx + 1) + i
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    ids = np.arange(nodes.shape[0]).reshape(ny + 1, nx + 1)
    east = np.column_stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()])
    north = np.column_stack([ids[:-1, :].ravel(), ids[1:, :].ravel()])
    return StreetNetwork(nodes, np.concatenate([east, north]).astype(np.int64), "grid")


def osm_network(path: Path, proj, highways) -> StreetNetwork:
    """Street ways of an ``.osm.pbf`` (``highway`` in ``highways``; tunnels, covered and indoor
    ways, areas and ways below ground left out), projected with ``proj``. Needs ``osmium``."""
    try:
        import osmium
    except ImportError:
        raise ConfigError(OSMIUM_MISSING) from None
    keep = set(highways)
    ids: list[NDArray[np.int64]] = []
    lon: list[float] = []
    lat: list[float] = []
    refs: dict[int, int] = {}
    try:
        fp = (
            osmium.FileProcessor(str(path))
            .with_locations()
            .with_filter(osmium.filter.KeyFilter("highway"))
        )
        for o in fp:  # OSM ways at world build time, not agents
            if not o.is_way():
                continue
            t = o.tags
            if t.get("highway") not in keep or t.get("area") == "yes":
                continue
            if any(t.get(k, "no") != "no" for k in _COVERED):
                continue
            try:
                if float(t.get("layer", "0")) < 0:
                    continue
            except ValueError:
                pass
            way = []
            for nd in o.nodes:
                if not nd.location.valid():
                    continue
                j = refs.get(nd.ref)
                if j is None:
                    j = refs[nd.ref] = len(lon)
                    lon.append(nd.location.lon)
                    lat.append(nd.location.lat)
                way.append(j)
            if len(way) >= 2:
                ids.append(np.asarray(way, np.int64))
    except RuntimeError as exc:
        raise AssetError(f"{path}: not readable as OSM PBF: {exc}") from exc
    if not ids:
        return StreetNetwork(np.zeros((0, 2)), np.zeros((0, 2), np.int64), str(path))
    nodes = proj.from_latlon(np.asarray(lat), np.asarray(lon))
    a = np.concatenate([w[:-1] for w in ids])
    b = np.concatenate([w[1:] for w in ids])
    return StreetNetwork(np.asarray(nodes, float), _unique_edges(a, b), str(path))


def geojson_network(path: Path, proj) -> StreetNetwork:
    """``LineString`` / ``MultiLineString`` features of a GeoJSON file (lon/lat, RFC 7946)."""
    try:
        gj = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AssetError(f"{path}: not readable as GeoJSON: {exc}") from exc
    feats = gj.get("features", []) if isinstance(gj, dict) else []
    lines: list[F64] = []
    for f in feats:  # features at world build time
        g = (f or {}).get("geometry") or {}
        parts = {"LineString": [g.get("coordinates")], "MultiLineString": g.get("coordinates")}
        for c in parts.get(g.get("type"), []) or []:
            arr = np.asarray(c, dtype=float)
            if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[1] < 2:
                continue
            if np.any(np.abs(arr[:, 0]) > 180) or np.any(np.abs(arr[:, 1]) > 90):
                raise AssetError(f"{path}: a street position is off the globe (lon, lat)")
            lines.append(np.asarray(proj.from_latlon(arr[:, 1], arr[:, 0]), float))
    return StreetNetwork.from_polylines(lines, str(path))


@dataclass
class StreetGraph:
    """A street network fitted to a city for one aircraft size and one layer rule.

    Arcs are directed segments ``tail -> head``; ``layer`` is the altitude layer of its heading
    sector, ``z`` that layer's altitude, ``roof`` the rooftop height of its street (``inf``:
    no building within the corridor), ``width`` the distance from the centre line to the
    nearest footprint. Only open arcs (wide enough, layer below the roofs) are in ``matrix``;
    ``endpoints`` are the nodes of the largest strongly connected component of the open arcs.
    """

    nodes: F64  # (N, 2) [m]
    tail: I64  # (A,)
    head: I64  # (A,)
    length: F64  # (A,) [m]
    heading: F64  # (A,) [rad], CCW from east
    layer: I64  # (A,)
    z: F64  # (A,) layer altitude [m]
    roof: F64  # (A,) street rooftop height [m]
    width: F64  # (A,) free half-width [m]
    open: NDArray[np.bool_]  # (A,)
    matrix: csr_matrix  # (N, N) open arc lengths
    arc_key: I64  # sorted tail * N + head of the open arcs
    arc_sorted: I64  # their arc indices
    endpoints: I64  # (P,) node ids usable as origins and destinations
    source: str

    #: graphs up to this many nodes keep the shortest paths from every endpoint asked for
    #: (predecessors int32, lengths float32: 8 bytes per node pair, 72 MB at the limit)
    ALL_PAIRS_MAX = 3000

    @cached_property
    def _pair_rows(self) -> tuple[NDArray[np.float32], NDArray[np.int32], NDArray[np.bool_]] | None:
        """``(dist, pred, done)`` (N, N) shortest open paths from the endpoints, filled row by
        row as origins are asked for (``done``), or None for large graphs."""
        n = self.nodes.shape[0]
        if n > self.ALL_PAIRS_MAX or self.endpoints.size == 0:
            return None
        return (np.full((n, n), np.inf, np.float32), np.full((n, n), -9999, np.int32),
                np.zeros(n, bool))  # fmt: skip

    def _fill_rows(self, src: I64) -> None:
        """Run Dijkstra for the endpoints among ``src`` whose rows are not yet kept."""
        dist, pred, done = self._pair_rows
        is_ep = np.zeros(done.size, bool)
        is_ep[self.endpoints] = True
        todo = np.unique(src[~done[src] & is_ep[src]])
        if todo.size:
            d, p = dijkstra(self.matrix, directed=True, indices=todo, return_predecessors=True)
            dist[todo], pred[todo] = d, p
            done[todo] = True

    @property
    def all_pairs(self) -> tuple[NDArray[np.float32], NDArray[np.int32]] | None:
        """``(dist, pred)`` (N, N) of every shortest open path from an endpoint (other rows:
        ``inf`` and -9999), or None for large graphs."""
        if self._pair_rows is None:
            return None
        self._fill_rows(self.endpoints)
        return self._pair_rows[:2]

    def from_origins(self, src: I64):
        """``(dist, pred)`` rows of the shortest open paths from ``src`` (distinct nodes).

        On graphs up to ``ALL_PAIRS_MAX`` nodes the rows of the endpoints are computed once,
        when first asked for, and kept (Dijkstra from one source does not depend on the
        others); other nodes' rows are ``inf`` and -9999 there."""
        src = np.asarray(src, np.int64)
        if self._pair_rows is not None:
            self._fill_rows(src)
            dist, pred, _ = self._pair_rows
            return dist[src].astype(np.float64), pred[src]
        return dijkstra(self.matrix, directed=True, indices=src, return_predecessors=True)

    def arcs_between(self, u: I64, v: I64) -> I64:
        """Open arc index of each node pair (u[i] -> v[i])."""
        u, v = np.asarray(u, np.int64), np.asarray(v, np.int64)
        if u.size == 0:
            return np.zeros(0, np.int64)
        key = u * self.nodes.shape[0] + v
        at = np.minimum(np.searchsorted(self.arc_key, key), max(self.arc_key.size - 1, 0))
        if self.arc_key.size == 0:
            return np.full(u.size, -1, np.int64)
        return np.where(self.arc_key[at] == key, self.arc_sorted[at], -1)

    def shortest_paths(self, origins: I64, dests: I64, max_nodes: int = 100_000):
        """Node sequences of the shortest open paths ``origins[i] -> dests[i]``.

        Returns ``(paths, count, dist)``: ``paths`` (n, L) int64 node ids padded with -1,
        ``count`` (n,) nodes on each path (0 where ``dests[i]`` is unreachable), ``dist`` (n,)
        path length [m]. Dijkstra runs once per distinct origin, in chunks.
        """
        origins = np.asarray(origins, np.int64)
        dests = np.asarray(dests, np.int64)
        n = origins.size
        uo, inv = np.unique(origins, return_inverse=True)
        pred_rows = np.full((n, self.nodes.shape[0]), -9999, np.int32)
        dist = np.full(n, np.inf)
        chunk = max(1, 2_000_000 // max(self.nodes.shape[0], 1))
        for c0 in range(0, uo.size, chunk):  # chunks of origins, never single flights
            src = uo[c0 : c0 + chunk]
            d, p = self.from_origins(src)
            rows = np.flatnonzero((inv >= c0) & (inv < c0 + src.size))
            pred_rows[rows] = p[inv[rows] - c0]
            dist[rows] = d[inv[rows] - c0, dests[rows]]
        ok = np.isfinite(dist)
        # walk back from the destinations, all flights at once
        back = [dests.copy()]
        cur = dests.copy()
        live = ok & (cur != origins)
        steps = 0
        while live.any() and steps < max_nodes:
            nxt = np.where(live, pred_rows[np.arange(n), np.maximum(cur, 0)], -1)
            cur = np.where(live, nxt, -1)
            back.append(cur.copy())
            live = live & (cur != origins) & (cur >= 0)
            steps += 1
        rev = np.stack(back, axis=1)  # (n, L): dest, ..., origin, -1 ...
        count = np.where(ok, (rev >= 0).sum(axis=1), 0)
        paths = np.full_like(rev, -1)
        col = count[:, None] - 1 - np.arange(rev.shape[1])[None, :]
        valid = col >= 0
        paths[valid] = rev[np.nonzero(valid)[0], col[valid]]
        return paths, count, dist


def heading_sector(heading: F64, k: int) -> I64:
    """Sector of each heading (rad, CCW from east) among ``k`` equal sectors centred on the
    directions ``i * 360 / k`` deg: for four, east is sector 0 (-45 to 45 deg), north 1, west 2,
    south 3, so streets along the cardinal directions sit in the middle of their sector."""
    w = 2 * np.pi / k
    return (np.floor(np.mod(np.asarray(heading) + 0.5 * w, 2 * np.pi) / w).astype(np.int64)) % k


def _median_by(group: I64, value: F64, n: int) -> F64:
    """Median of ``value`` per ``group`` in ``0..n-1`` (``inf`` for empty groups)."""
    out = np.full(n, np.inf)
    if group.size == 0:
        return out
    order = np.lexsort((value, group))
    g, v = group[order], value[order]
    start = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    cnt = np.diff(np.r_[start, g.size])
    out[g[start]] = 0.5 * (v[start + (cnt - 1) // 2] + v[start + cnt // 2])
    return out


def build_street_graph(net: StreetNetwork, city, *, clearance_m: float, corridor_m: float,
                       layer_z, roof_margin_m: float) -> StreetGraph:  # fmt: skip
    """Fit ``net`` to ``city``: widths, street roofs, heading layers, open arcs, endpoints.

    A segment is kept when every footprint is farther than ``clearance_m`` (the rotor radius
    plus the wall clearance) from its centre line; the rooftop height of its street is the
    median roof (``city.heights_m``) of the footprints within ``corridor_m`` (the median, so
    that one kiosk does not close a street of six-storey blocks). Its direction
    with heading ``h`` flies layer ``k = heading_sector(h, K)`` at ``layer_z[k]`` above the
    ground and is open when ``ground + layer_z[k] + roof_margin_m <= roof``.
    """
    nodes = np.asarray(net.nodes, float).reshape(-1, 2)
    e = np.asarray(net.edges, np.int64).reshape(-1, 2)
    ground = float(city.ground_z_m)
    lines = shapely.linestrings(np.stack([nodes[e[:, 0]], nodes[e[:, 1]]], axis=1))
    width = np.full(len(e), np.inf)
    roof = np.full(len(e), np.inf)
    # centre lines inside the world extent only
    lo, hi = city.bounds[0, :2], city.bounds[1, :2]
    inside = np.all((nodes[e[:, 0]] >= lo) & (nodes[e[:, 0]] <= hi), axis=1) & np.all(
        (nodes[e[:, 1]] >= lo) & (nodes[e[:, 1]] <= hi), axis=1
    )
    if city.building_count and len(e):
        tree = shapely.STRtree(np.asarray(city.footprints, dtype=object))
        li, bi = tree.query_nearest(lines, all_matches=False)
        width[li] = shapely.distance(lines[li], np.asarray(city.footprints, dtype=object)[bi])
        li, bi = tree.query(lines, predicate="dwithin", distance=float(corridor_m))
        roof = _median_by(li, np.asarray(city.heights_m)[bi], len(e))
    keep = (width > clearance_m) & inside
    e, width, roof = e[keep], width[keep], roof[keep]
    tail = np.concatenate([e[:, 0], e[:, 1]])
    head = np.concatenate([e[:, 1], e[:, 0]])
    width = np.concatenate([width, width])
    roof = np.concatenate([roof, roof])
    d = nodes[head] - nodes[tail]
    length = np.hypot(d[:, 0], d[:, 1])
    heading = np.arctan2(d[:, 1], d[:, 0])
    zl = np.asarray(layer_z, float)
    nk = zl.size
    layer = heading_sector(heading, nk)
    z = ground + zl[layer]
    opened = (z + roof_margin_m <= roof) & (length > 0)
    n = nodes.shape[0]
    oa = np.flatnonzero(opened)
    matrix = csr_matrix((length[oa], (tail[oa], head[oa])), shape=(n, n))
    key = tail[oa] * n + head[oa]
    srt = np.argsort(key)
    endpoints = np.zeros(0, np.int64)
    if oa.size:
        _, lab = connected_components(matrix, directed=True, connection="strong")
        used = np.zeros(n, bool)
        used[tail[oa]] = True
        big = np.bincount(lab[used]).argmax()
        endpoints = np.flatnonzero(used & (lab == big)).astype(np.int64)
    return StreetGraph(nodes, tail, head, length, heading, layer, z, roof, width, opened, matrix,
                       key[srt], oa[srt].astype(np.int64), endpoints, net.source)  # fmt: skip
