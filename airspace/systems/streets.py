"""Street-routed flights: planning on the street graph and paging of their long routes.

A fleet with ``routes: {kind: streets}`` (:class:`~airspace.config.streets.StreetRoutes`) flies
origin-destination flights between nodes of its street graph (:mod:`airspace.city.streets`):
climb over the origin node to the layer of the first street, follow the shortest open path with
a waypoint at every node (a turn sharper than ``turn_angle_deg`` adds a slow exit point on the
new street), change layer at the nodes where the heading sector changes, and land on the
destination node. The origin of flight ``k`` of slot ``s`` and its destination candidates are a
pure function of ``(seed, fleet, s, k)``, as for random routes.

At a node between two streets the waypoint takes the lower of the two layers, so a descent into
a lower layer happens on the street being left and a climb on the street being entered: every
segment of a route stays at or below the layer of the street it follows, hence below that
street's roofs by at least ``roof_margin_m``.

Routes have any number of waypoints; the engine's route window holds ``ROUTE_K``. Every
flight's whole waypoint list is kept in :class:`StreetTraffic` and the window is paged forward
by :func:`page_street_routes` (one gather for all rows near the end of their window).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from airspace.components import ROUTE_K, Route
from airspace.config.streets import StreetRoutes
from airspace.ecs.column import col
from airspace.ecs.schedule import Phase, system
from airspace.errors import AirspaceError, ConfigError
from airspace.kernels.paths import street_waypoints, walk_back

#: Columns this module adds to the fleet table (owner ``street``).
COLUMNS = {
    "ptr": col(np.int64),  # offset of the flight's waypoint 0 in StreetTraffic.wp
    "cnt": col(np.int64),  # waypoints of the whole route (0: not a street flight)
    "base": col(np.int64),  # route index of window slot 0
}

#: Shortest leg between two waypoints of a street route [m] (closer node waypoints are left
#: out: the engine takes two waypoints within 1 m of each other for a hover point).
MIN_LEG_M = 1.05
#: Paging columns kept with a flight's first state (its unimpeded flight pages the same way).
FIRST_STATE = ("street.ptr", "street.cnt", "street.base")
#: Destination candidates drawn per flight (the first whose path length is in range is taken).
CANDIDATES = 8
#: Warm-start positions tried along the route before a flight of the initial traffic waits.
WARM_DRAWS = 16


def has_streets(scn) -> bool:
    return any(isinstance(f.routes, StreetRoutes) for f in scn.fleets)


@dataclass
class StreetTraffic:
    """Street graphs of the street fleets and the waypoint lists of their flights."""

    graphs: dict[int, object] = field(default_factory=dict)  # fleet -> StreetGraph
    wp: np.ndarray = field(default_factory=lambda: np.zeros((1024, 4)))
    used: int = 0
    # fleet -> (sorted keys slot * 2**32 + flight, ptr, cnt) of the routes planned so far
    cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    # fleet -> (heading, length) of the cold start (on the ground at the origin) of the same
    # routes, aligned with ``cache``: a flight that waits at its origin departs with them
    cold: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    # horizontal length of the leg to each waypoint of ``wp`` from the one before (0 at a
    # flight's first), kept by the route planner
    leg: np.ndarray = field(default_factory=lambda: np.zeros(1024))

    def store(self, lists: np.ndarray, leg: np.ndarray | None = None) -> int:
        """Append waypoints (m, 4) and optionally their leg lengths (m,); return the offset of
        the first."""
        m = len(lists)
        if self.used + m > len(self.wp):
            size = max(2 * len(self.wp), self.used + m)
            grow = np.zeros((size, 4))
            grow[: self.used] = self.wp[: self.used]
            self.wp = grow
        if self.used + m > len(self.leg):
            grow = np.zeros(len(self.wp))
            grow[: self.used] = self.leg[: self.used]
            self.leg = grow
        at = self.used
        self.wp[at : at + m] = lists
        if leg is not None:
            self.leg[at : at + m] = leg
        self.used += m
        return at


def network_of(scn, fi: int | None, base_dir, rt: StreetRoutes | None = None,
               at: str | None = None):  # fmt: skip
    """The street network of fleet ``fi`` (``ConfigError`` located at its routes), or of the
    street rules ``rt`` located at ``at`` (the missions' low-level approach)."""
    from pathlib import Path

    from airspace.city.config import ProceduralCity
    from airspace.city.geodesy import LocalProjection
    from airspace.city.streets import geojson_network, grid_network, osm_network

    rt = scn.fleets[fi].routes if rt is None else rt
    at = f"fleets.{fi}.routes" if at is None else at
    city = scn.city
    kind = rt.network
    if kind in ("auto", "grid"):
        if not isinstance(city, ProceduralCity):
            raise ConfigError(f"{at}.network: the street grid exists only in a procedural city; "
                              f"give network: osm_pbf or geojson with a path")  # fmt: skip
        return grid_network(city.extent_m, city.block_m, city.street_m)
    path = Path(rt.path)
    path = path if path.is_absolute() else Path(base_dir) / path
    if not path.is_file():
        raise ConfigError(f"{at}.path: no such file: {path}")
    proj = LocalProjection(city.origin.lat_deg, city.origin.lon_deg)
    try:
        if kind == "osm_pbf":
            return osm_network(path, proj, rt.highways)
        return geojson_network(path, proj)
    except AirspaceError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(at) else f"{at}.path: {msg}") from None


def setup(resolved, city) -> StreetTraffic:
    """The street graph of every street fleet (errors name the scenario position); a resource
    of every run (empty without street fleets)."""
    scn = resolved.scenario
    street = StreetTraffic()
    for fi, fleet in enumerate(scn.fleets):
        rt = fleet.routes
        if not isinstance(rt, StreetRoutes):
            continue
        try:
            net = network_of(scn, fi, resolved.base_dir)
            radius = scn.aircraft_types[fleet.aircraft].radius_m
            from airspace.city.streets import build_street_graph  # scipy: only when used

            g = build_street_graph(net, city, clearance_m=radius + rt.wall_clearance_m,
                                   corridor_m=rt.corridor_m, layer_z=rt.layer_z(),
                                   roof_margin_m=rt.roof_margin_m)  # fmt: skip
            if g.endpoints.size < 2:
                raise ConfigError(
                    f"fleets.{fi}.routes: no street of {net.source} is open for "
                    f"{fleet.aircraft!r} (radius {radius} m + wall_clearance_m "
                    f"{rt.wall_clearance_m} m, layers {rt.layer_z()} m below the roofs by "
                    f"roof_margin_m {rt.roof_margin_m} m); lower them or check the network"
                )
        except ConfigError as exc:
            msg = str(exc)
            dotted = msg.split(":", 1)[0]
            loc = tuple(int(p) if p.isdigit() else p for p in dotted.split("."))
            raise ConfigError(f"{resolved.where(loc)}: {msg}") from None
        street.graphs[fi] = g
    return street


def plan(world, fi: int, slot: np.ndarray, flight: np.ndarray, warm: np.ndarray,
         draw: np.ndarray | None = None):  # fmt: skip
    """Spawn state, first route window and paging columns of new street flights.

    Returns ``((pos, vel, heading, wp, nwp, idx, length), extra)`` like the other planners;
    ``draw`` picks another warm-start position along the same route.
    """
    from airspace.systems.hashing import uniforms

    from airspace.city.city import City
    from airspace.config.schema import CourseKeeping, Run
    from airspace.systems.resources import Fleets, TypeTable

    res = world.resources
    street: StreetTraffic = res[StreetTraffic]
    g = street.graphs[fi]
    fleet = res[Fleets].specs[fi]
    rt: StreetRoutes = fleet.routes
    n = slot.size
    warm = np.asarray(warm, bool)
    types = res[TypeTable]
    ti = types.names.index(fleet.aircraft)
    a_dec = res[CourseKeeping].decel_fraction * types.envelope["accel_max"][ti]
    ground = res[City].ground_z_m
    # the route of (slot, flight) is planned once: a departure that waits, or tries another
    # warm-start position, reuses it
    key = np.asarray(slot, np.int64) * (1 << 32) + np.asarray(flight, np.int64)
    ck, cp, cc = street.cache.get(fi, (np.zeros(0, np.int64),) * 3)
    ch, cl = street.cold.get(fi, (np.zeros(0),) * 2)
    at = np.minimum(np.searchsorted(ck, key), max(ck.size - 1, 0))
    hit = (ck.size > 0) & (ck[at] == key) if ck.size else np.zeros(n, bool)
    new = np.flatnonzero(~hit)
    # the uniforms of a flight: only where a route is drawn or a warm start placed
    drawn = np.flatnonzero(~hit | warm)
    u = np.zeros((n, 2 + CANDIDATES + WARM_DRAWS))
    if drawn.size:
        u[drawn] = uniforms(res[Run].seed, fleet.name, slot[drawn], flight[drawn], u.shape[1])
    ptr = np.where(hit, cp[at] if ck.size else 0, 0).astype(np.int64)
    cnt = np.where(hit, cc[at] if ck.size else 0, 0).astype(np.int64)
    head0 = np.where(hit, ch[at] if ck.size else 0.0, 0.0)
    len0 = np.where(hit, cl[at] if ck.size else 0.0, 0.0)
    if new.size:
        ep = g.endpoints
        o = ep[(u[new, 0] * ep.size).astype(np.int64)]
        cand = ep[(u[new, 1 : 1 + CANDIDATES] * ep.size).astype(np.int64)]
        paths, count = _routes(g, o, cand, rt.min_length_m, rt.max_length_m)
        wps, ptr_local, cnt_new = waypoints(g, paths, count, rt, ground, a_dec)
        head0[new], len0[new], leg = _cold_start(wps, ptr_local, cnt_new, ground)
        ptr[new] = street.store(wps, leg) + ptr_local
        cnt[new] = cnt_new
        ck, cp, cc, ch, cl = (np.concatenate(x) for x in (
            (ck, key[new]), (cp, ptr[new]), (cc, cnt[new]), (ch, head0[new]), (cl, len0[new])))
        order = np.argsort(ck, kind="stable")
        _, first = np.unique(ck[order], return_index=True)
        ck, cp, cc, ch, cl = (x[order][first] for x in (ck, cp, cc, ch, cl))
        street.cache[fi] = (ck, cp, cc)
        street.cold[fi] = (ch, cl)
    if warm.any():
        # this batch's waypoint lists back to back
        rows = np.repeat(np.arange(n), cnt)
        local0 = np.concatenate([[0], np.cumsum(cnt)[:-1]]).astype(np.int64)
        gather = ptr[rows] + (np.arange(rows.size) - local0[rows])
        col = 1 + CANDIDATES if draw is None else 1 + CANDIDATES + np.asarray(draw, np.int64)
        s01 = u[np.arange(n), np.broadcast_to(col, (n,))]
        pos, vel, heading, base, idx, length = _start(
            street.wp, gather, street.leg[gather], local0, cnt, warm, s01, a_dec, ground,
            head0, len0)  # fmt: skip
    else:  # every flight starts cold: the start kept with its route
        pos = np.column_stack([street.wp[ptr, :2], np.full(n, ground)])
        vel = np.zeros((n, 3))
        heading, length = head0, len0
        base = np.zeros(n, np.int64)
        idx = np.zeros(n, np.int16)
    k = np.arange(ROUTE_K)
    take = ptr[:, None] + base[:, None] + np.minimum(k[None, :], (cnt - base - 1)[:, None])
    wp = street.wp[take].copy()
    nwp = np.minimum(cnt - base, ROUTE_K).astype(np.int16)
    extra = {"street.ptr": ptr, "street.cnt": cnt, "street.base": base}
    return (pos, vel, heading, wp, nwp, idx, length), extra


def _routes(g, o, cand, lo_m: float, hi_m: float):
    """Shortest paths from ``o`` to the first candidate with a path length in range (else the
    nearest to the range). Returns padded node paths and node counts."""
    n = o.size
    uo, inv = np.unique(o, return_inverse=True)
    nn = g.nodes.shape[0]
    chunk = max(1, 2_000_000 // max(nn, 1))
    dest = np.zeros(n, np.int64)
    pieces = []
    for c0 in range(0, uo.size, chunk):  # chunks of distinct origins, never single flights
        src = uo[c0 : c0 + chunk]
        d, p = g.from_origins(src)
        rows = np.flatnonzero((inv >= c0) & (inv < c0 + src.size))
        r = inv[rows] - c0
        dc = d[r[:, None], cand[rows]]  # (m, C) path lengths
        ok = (dc >= lo_m) & (dc <= hi_m)
        miss = np.abs(np.clip(dc, lo_m, hi_m) - dc)
        miss[~np.isfinite(dc) | (dc <= 0)] = np.inf
        pick = np.where(ok.any(axis=1), ok.argmax(axis=1), miss.argmin(axis=1))
        dd = cand[rows, pick]
        # a flight whose every candidate is its own origin takes the farthest reachable node
        bad = ~np.isfinite(miss[np.arange(rows.size), pick])
        if bad.any():
            far = np.where(np.isfinite(d[r[bad]]), d[r[bad]], -1.0)
            dd[bad] = far.argmax(axis=1)
        dest[rows] = dd
        # walk back from the destinations, all flights of the chunk at once (a kernel over
        # flights)
        pieces.append((rows, *walk_back(p, r, src[r], dd)))
    width = max(pc[1].shape[1] for pc in pieces)
    paths = np.full((n, width), -1, np.int64)
    count = np.zeros(n, np.int64)
    for rows, pc, cn in pieces:  # over chunks of origins
        paths[rows, : pc.shape[1]] = pc
        count[rows] = cn
    return paths, count


def waypoints(g, paths: np.ndarray, count: np.ndarray, rt: StreetRoutes, ground: float,
              a_dec: float | None = None):  # fmt: skip
    """Whole waypoint lists ``(x, y, z, v)`` of flights along node ``paths``.

    Returns ``(wp, ptr, cnt)``: all flights' waypoints back to back (M, 4), the offset of each
    flight's first waypoint and its count. Per flight: the climb point over the origin node;
    per street segment its end node, at the lower of the layers of the two segments that meet
    there, and where needed an entry point (after a sharp turn, ``turn_exit_m`` in and flown at
    ``turn_speed_mps``; after a lower node, ``layer_change_m`` in, where the climb to the
    segment's layer ends) and a leave point (``layer_change_m`` before a lower end node, where
    the descent starts), both at the segment's layer; then the landing point on the
    destination node. Node waypoints less than ``MIN_LEG_M`` after the previous waypoint are
    left out (the engine would take two waypoints that close for a hover point). With
    ``a_dec``, speeds are lowered so that every turn and stop ahead is reached slow enough
    (:func:`slow_down`).
    """
    width = paths.shape[1]
    m = np.maximum(count - 1, 0)  # segments per flight
    fr, j = np.nonzero(np.arange(max(width - 1, 1))[None, :] < m[:, None])  # sorted by flight
    u, v = paths[fr, j], paths[fr, j + 1]
    arc = g.arcs_between(u, v)
    if np.any(arc < 0):  # pragma: no cover - a path only follows open arcs
        raise RuntimeError("street route left the open graph")
    hd = g.heading[arc]
    first = np.r_[True, fr[1:] != fr[:-1]]  # first segment of its flight
    turn = np.abs(np.angle(np.exp(1j * (hd - np.roll(hd, 1)))))
    sharp = ~first & (np.rad2deg(turn) > rt.turn_angle_deg) & (rt.turn_exit_m > 0)
    w, cnt = street_waypoints(np.ascontiguousarray(paths, np.int64),
                              np.ascontiguousarray(count, np.int64),
                              np.ascontiguousarray(g.nodes, np.float64), g.z[arc], sharp,
                              float(ground + rt.layer_base_m), float(ground),
                              float(rt.turn_exit_m), float(rt.layer_change_m),
                              float(rt.cruise_speed_mps), float(rt.turn_speed_mps),
                              MIN_LEG_M)  # fmt: skip
    ptr = np.concatenate([[0], np.cumsum(cnt)[:-1]]).astype(np.int64)
    if a_dec is not None:
        slow_down(w, ptr, cnt, float(a_dec))
    return w, ptr, cnt


@nb.njit(cache=True)
def slow_down(wp, ptr, cnt, a_dec):
    """Lower each waypoint's speed so that a turn or stop any number of waypoints ahead can be
    reached at its speed decelerating at ``a_dec``: ``v_k <= sqrt(v_{k+1}^2 + 2 a_dec d_k)``
    with ``d_k`` the horizontal leg after waypoint ``k`` (course keeping looks one waypoint
    ahead only, and street nodes can be a few metres apart). In place; a backward pass over
    waypoint positions, vectorised over flights."""
    for f in range(ptr.size):  # a numba kernel over flights
        for k in range(ptr[f] + cnt[f] - 2, ptr[f], -1):
            if wp[k, 3] <= 0.0:  # hover points keep their 0
                continue
            d = math.hypot(wp[k + 1, 0] - wp[k, 0], wp[k + 1, 1] - wp[k, 1])
            cap = math.sqrt(wp[k + 1, 3] * wp[k + 1, 3] + 2.0 * a_dec * d)
            if cap < wp[k, 3]:
                wp[k, 3] = cap


def _cold_start(wps, ptr, cnt, ground: float):
    """Heading and remaining flight length of flights starting on the ground at their origin
    (``_start`` of flights that are not warm), each from its own waypoints only, and the
    horizontal length of each leg (waypoint q-1 -> q of a flight at q; 0 at its first)."""
    n = ptr.size
    xy0 = wps[ptr, :2]
    second = wps[ptr + 1]
    heading = np.arctan2(second[:, 1] - xy0[:, 1], second[:, 0] - xy0[:, 0])
    flight = np.repeat(np.arange(n), cnt)
    d = np.zeros(len(wps))  # horizontal leg lengths
    d[1:] = np.hypot(*(wps[1:, :2] - wps[:-1, :2]).T)
    d[ptr] = 0.0
    d3 = np.zeros(len(wps))
    d3[1:] = np.sqrt(d[1:] ** 2 + (wps[1:, 2] - wps[:-1, 2]) ** 2)
    d3[ptr] = 0.0
    d3[ptr + 1] = wps[ptr + 1, 2] - ground + d[ptr + 1]  # the climb and the first leg
    length = np.bincount(flight, weights=d3, minlength=n) + (wps[ptr + cnt - 2, 2] - ground)
    return heading, length, d


def _start(store, gather, d, ptr, cnt, warm, s01, a_dec: float, ground: float, heading,
           length):  # fmt: skip
    """First state of each flight: on the ground at the origin, or (warm) mid-route.

    The flights' waypoints are ``store[gather]`` back to back (flight ``i`` from ``ptr[i]``,
    ``cnt[i]`` of them), ``d`` their leg lengths, ``heading`` and ``length`` their cold start
    (:func:`_cold_start`). A warm flight starts at fraction ``0.05 + 0.9 s01`` of its
    horizontal route length, on its leg at the leg's altitude, flying along it at the leg's
    speed (no faster than it can slow to the next waypoint's speed); its window starts at the
    leg's first waypoint.
    """
    n = ptr.size
    heading, length = heading.copy(), length.copy()
    pos = np.column_stack([store[gather[ptr], :2], np.full(n, ground)])
    vel = np.zeros((n, 3))
    base = np.zeros(n, np.int64)
    idx = np.zeros(n, np.int16)
    cum = np.cumsum(d)
    cum0 = cum[ptr]
    total = cum[ptr + cnt - 1] - cum0
    w = np.asarray(warm, bool) & (total > 0)
    if w.any():
        rows = np.flatnonzero(w)
        target = cum0[rows] + (0.05 + 0.9 * s01[rows]) * total[rows]
        q = np.searchsorted(cum, target, side="left")  # batch index of the leg's end
        q = np.clip(q, ptr[rows] + 1, ptr[rows] + cnt[rows] - 2)
        a, b = store[gather[q - 1]], store[gather[q]]
        lh = np.maximum(d[q], 1e-9)
        frac = np.clip((target - (cum[q] - d[q])) / lh, 0.0, 1.0)
        p = a[:, :3] + frac[:, None] * (b[:, :3] - a[:, :3])
        hd = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
        nxt = np.where(q + 1 < ptr[rows] + cnt[rows],
                       store[gather[np.minimum(q + 1, len(gather) - 1)], 3], 0)  # fmt: skip
        v0 = np.minimum(b[:, 3], np.sqrt(nxt**2 + 2.0 * a_dec * (1 - frac) * lh))
        pos[rows] = p
        vel[rows, 0], vel[rows, 1] = v0 * np.cos(hd), v0 * np.sin(hd)
        heading[rows] = hd
        base[rows] = q - 1 - ptr[rows]
        idx[rows] = 1
        rest = cum[ptr[rows] + cnt[rows] - 1] - target
        length[rows] = rest + (b[:, 2] - ground)
    return pos, vel, heading, base, idx, length


def page_system(after: tuple[str, ...]):
    """The paging system, ordered after the named SPAWN systems."""

    @system(
        Phase.SPAWN,
        after=after,
        reads={"street.*", "route.*", StreetTraffic},
        writes={"route.wp", "route.idx", "route.n", "street.base"},
    )
    def page_street_routes(world) -> None:
        """Move the route window of street flights near its end forward (one gather)."""
        street: StreetTraffic | None = world.resources.get(StreetTraffic)
        f = world.fleet
        if street is None or f.n == 0:
            return
        r = f.view(Route)
        cnt = f.column("street.cnt")
        base = f.column("street.base")
        rows = np.flatnonzero((cnt > 0) & (r.idx >= ROUTE_K - 2) & (base + r.n < cnt))
        if rows.size == 0:
            return
        ptr = f.column("street.ptr")[rows]
        nb = base[rows] + r.idx[rows].astype(np.int64) - 1
        left = cnt[rows] - nb
        k = np.arange(ROUTE_K)
        take = ptr[:, None] + nb[:, None] + np.minimum(k[None, :], left[:, None] - 1)
        r.wp[rows] = street.wp[take]
        r.n[rows] = np.minimum(left, ROUTE_K)
        r.idx[rows] = 1
        base[rows] = nb

    return page_street_routes


def page_windows(street: StreetTraffic, wp, idx, nwp, ptr, cnt, base) -> None:
    """The same paging for plain arrays (the unimpeded-flight baseline); in place."""
    rows = np.flatnonzero((cnt > 0) & (idx >= ROUTE_K - 2) & (base + nwp < cnt))
    if rows.size == 0:
        return
    nb = base[rows] + idx[rows].astype(np.int64) - 1
    left = cnt[rows] - nb
    k = np.arange(ROUTE_K)
    take = ptr[rows][:, None] + nb[:, None] + np.minimum(k[None, :], left[:, None] - 1)
    wp[rows] = street.wp[take]
    nwp[rows] = np.minimum(left, ROUTE_K)
    idx[rows] = 1
    base[rows] = nb
