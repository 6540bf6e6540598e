"""Low-level scene approach and departure of mission helicopters (``missions.approach``).

The part of a HEMS mission that flies below the roofs is the approach to a scene among
buildings and the departure from it. With ``missions.approach`` set, the leg to the scene
cruises above the rooftops only to an entry node of a street graph, descends vertically into
the street and follows the streets below the roofs to the scene; the leg from the scene climbs
out the same way (:class:`~airspace.missions.spec.Approach`). The street graph, the shortest
paths and the waypoint rules are those of street routes (:mod:`airspace.city.streets`,
:mod:`airspace.systems.streets`, with one layer at the approach height); the straight link from
the last street node to the site is checked with the building guard's ray test
(:func:`airspace.systems.guard.first_contact`). Legs are longer than the engine's route window
(``ROUTE_K``): their waypoint lists live in :class:`ApproachPlan` and the window is paged
forward as for street routes (:func:`airspace.systems.streets.page_windows`).

Leg layout (``z_c`` the cruise height, ``z_a`` the approach level, ``V`` the cruise speed, hover
points are two waypoints over one point, so the engine stops over them)::

    to the scene:   (o, z_c, 0) (E, z_c, V) (E, z_a, 0) (E, z_a, 0) street nodes ... N
                    (site, z_a, v_turn) (site, land, 0)
    from the scene: (site, z_a, 0) N street nodes ... X (X, z_c, 0) (X, z_c, 0)
                    (H, z_c, V) (H, land, 0)

Python loops here run over the missions of one step (a handful), never over agents.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from airspace.components import ROUTE_K
from airspace.errors import ConfigError
from airspace.missions.profile import horizontal_time_s, nominal_leg_s, plan_legs, vertical_time_s
from airspace.systems import streets
from airspace.systems.guard import first_contact

#: Street nodes tried per site for the link (nearest first).
LINK_CANDIDATES = 8
#: Segments of the link's ray test.
LINK_SEGMENTS = 8
#: First global route index of the below-roof part of a leg to the scene (after the climb, the
#: cruise and the descent over the entry node).
LOW_FROM_OUTBOUND = 3


@dataclass
class ApproachPlan:
    """The street graph of the approach, each mission's scene node and the leg store."""

    spec: object  # Approach
    rt: object  # StreetRoutes with the approach's one layer
    graph: object  # StreetGraph
    store: streets.StreetTraffic  # waypoint lists of the legs with a low part
    z_low: float  # approach level [m]
    clearance_m: float  # rotor radius + wall clearance
    a_dec: float  # planned deceleration of the mission aircraft [m/s^2]
    scene_node: np.ndarray  # (M,) scene node of each mission (-1: no link, default profile)
    low: np.ndarray  # (M,) bool: the leg to the scene was flown low


def setup(spec, resolved, city, radius_m: float, accel_max: float, ck, site: np.ndarray):
    """The :class:`ApproachPlan` of ``spec.approach`` (``ConfigError`` located at it)."""
    from airspace.city.streets import build_street_graph

    ap = spec.approach
    where = "missions.approach"
    if max(ck.switch_radius_m, ck.arrive_radius_m) > ap.wall_clearance_m:
        raise ConfigError(
            f"{where}.wall_clearance_m: course_keeping.switch_radius_m "
            f"({ck.switch_radius_m:g} m) and arrive_radius_m ({ck.arrive_radius_m:g} m) may not "
            f"exceed it ({ap.wall_clearance_m:g} m): a waypoint switch cuts a street corner by "
            "up to the switch radius; street flying needs tight course keeping "
            "(see worlds/helsinki_streets.yaml)"
        )
    rt = ap.street_routes()
    net = streets.network_of(resolved.scenario, None, resolved.base_dir, rt=rt, at=where)
    clearance = radius_m + ap.wall_clearance_m
    g = build_street_graph(net, city, clearance_m=clearance, corridor_m=ap.corridor_m,
                           layer_z=rt.layer_z(), roof_margin_m=ap.roof_margin_m)  # fmt: skip
    if g.endpoints.size < 2:
        raise ConfigError(
            f"{where}: no street of {net.source} is open for the mission aircraft (radius "
            f"{radius_m:g} m + wall_clearance_m {ap.wall_clearance_m:g} m, height_m "
            f"{ap.height_m:g} m below the roofs by roof_margin_m {ap.roof_margin_m:g} m)"
        )
    z_low = float(city.ground_z_m) + ap.height_m
    nodes = link_nodes(city, g, site, z_low, clearance, ap.link_m)
    return ApproachPlan(spec=ap, rt=rt, graph=g, store=streets.StreetTraffic(), z_low=z_low,
                        clearance_m=clearance, a_dec=ck.decel_fraction * accel_max,
                        scene_node=nodes, low=np.zeros(site.shape[0], bool))  # fmt: skip


def link_nodes(city, g, site: np.ndarray, z: float, clearance: float, link_m: float):
    """The nearest street node of each site (within ``link_m``) whose straight link at ``z``
    keeps ``clearance`` from every wall, and over which the site's vertical climb is clear;
    -1 where there is none. Vectorised over sites (one batched ray call)."""
    m = site.shape[0]
    out = np.full(m, -1, np.int64)
    ep = g.endpoints
    if m == 0 or ep.size == 0:
        return out
    k = min(LINK_CANDIDATES, ep.size)
    dist, j = cKDTree(g.nodes[ep]).query(site, k=k)
    dist, j = dist.reshape(m, k), j.reshape(m, k)
    near = np.isfinite(dist) & (dist <= link_m)
    cand = ep[np.minimum(j, ep.size - 1)]
    t = np.linspace(0.0, 1.0, LINK_SEGMENTS + 1)
    p0, p1 = site[:, None, :], g.nodes[cand]
    path = p0[:, :, None, :] + (p1 - p0)[:, :, None, :] * t[None, None, :, None]
    clear = first_contact(city, path, np.full(m, z), np.full(m, clearance)) == LINK_SEGMENTS
    # the climb over the site: the rotor disc plus the clearance is free of walls up to z
    zs = np.linspace(city.ground_z_m + 1.0, z, 4)
    pts = np.column_stack([np.repeat(site, zs.size, axis=0), np.tile(zs, m)])
    free = ~city.disc_collides(pts, clearance).reshape(m, zs.size).any(axis=1)
    ok = near & clear & free[:, None]
    has = ok.any(axis=1)
    out[has] = cand[has, ok[has].argmax(axis=1)]  # candidates come nearest first
    return out


def _paths(ap: ApproachPlan, src: np.ndarray, dst: np.ndarray):
    """Waypoint rows (x, y, z_a, v) of the street paths ``src[i] -> dst[i]`` (no slow-down,
    no landing row): a list of (c_i, 4) arrays."""
    g = ap.graph
    paths, count, _ = g.shortest_paths(src, dst)
    w, ptr, cnt = streets.waypoints(g, paths, count, ap.rt, ap.z_low - ap.spec.height_m, None)
    return [w[p : p + c - 1].copy() for p, c in zip(ptr, cnt, strict=True)]  # drop the landing


def _pick(ap: ApproachPlan, scene: np.ndarray, site: np.ndarray, toward: np.ndarray,
          reverse: bool) -> np.ndarray:  # fmt: skip
    """Per mission, the node within ``distance_m`` along the streets of its scene node (to it
    when ``reverse``, else from it) nearest the point ``distance_m`` from the site towards
    ``toward`` (n, 2), or half way there when that is closer (a scene near the base is not
    reached along the streets all the way)."""
    g = ap.graph
    mat = g.matrix.T.tocsr() if reverse else g.matrix
    u, inv = np.unique(scene, return_inverse=True)
    d = dijkstra(mat, directed=True, indices=u)[inv.ravel()]  # (n, N)
    ok = np.isfinite(d) & (d <= ap.spec.distance_m)
    e = toward - site
    dist = np.hypot(e[:, 0], e[:, 1])
    aim = site + e * (np.minimum(ap.spec.distance_m, 0.5 * dist) / np.maximum(dist, 1e-9))[:, None]
    far = ((g.nodes[None, :, :] - aim[:, None, :]) ** 2).sum(-1)
    return np.where(ok, far, np.inf).argmin(axis=1)


def _store(ap: ApproachPlan, lists: list[np.ndarray]):
    """Store whole lists; return (wp window (n, ROUTE_K, 4), nwp, ptr, cnt)."""
    cnt = np.array([len(x) for x in lists], np.int64)
    ptr = np.array([ap.store.store(x) for x in lists], np.int64)  # one per leg of this step
    k = np.arange(ROUTE_K)
    take = ptr[:, None] + np.minimum(k[None, :], (cnt - 1)[:, None])
    wp = ap.store.wp[take].copy()
    return wp, np.minimum(cnt, ROUTE_K).astype(np.int16), ptr, cnt


def _slow(ap: ApproachPlan, w: np.ndarray, lo: int, hi: int) -> None:
    """Street routes' backward speed pass over rows ``lo..hi`` of one list (in place)."""
    part = w[lo : hi + 1]
    streets.slow_down(part, np.zeros(1, np.int64), np.array([part.shape[0]], np.int64),
                      float(ap.a_dec))  # fmt: skip
    w[lo : hi + 1] = part


def _length(start: np.ndarray, w: np.ndarray) -> float:
    pts = np.concatenate([start[None, :], w[:, :3]])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def outbound(ap: ApproachPlan, city, spec, env: dict, ck, o: np.ndarray, site: np.ndarray,
             site_z: np.ndarray, scene: np.ndarray) -> dict:  # fmt: skip
    """Legs pad -> scene with the low approach, for missions whose ``scene`` node is known.

    ``o`` (n, 3) pads, ``site`` (n, 2), ``site_z`` (n,). Returns the route window and paging
    columns, the 3-D lengths, the nominal traffic-free times and the horizontal distances.
    """
    n = o.shape[0]
    entry = _pick(ap, scene, site, o[:, :2], reverse=True)
    wp3, _, z_c = plan_legs(city, spec, o[:, :2], o[:, 2], ap.graph.nodes[entry],
                            np.full(n, city.ground_z_m))  # fmt: skip
    street = _paths(ap, entry, scene)
    vt = ap.spec.turn_speed_mps
    lists, length, nominal = [], np.zeros(n), np.zeros(n)
    for i in range(n):  # missions lifting off in this step
        s = street[i]
        land = site_z[i] + spec.pad_clearance_m
        low = np.concatenate([s[:1], s, [[site[i, 0], site[i, 1], ap.z_low, vt]]])
        low[:2, 3] = 0.0  # the hover point over the entry node (two rows: the engine stops)
        low[-2, 3] = min(low[-2, 3], vt)  # the scene node: a turn into the link
        _slow(ap, low, 0, low.shape[0] - 1)
        w = np.concatenate([wp3[i, :2], low, [[site[i, 0], site[i, 1], land, 0.0]]])
        lists.append(w)
        start = o[i].copy()
        start[2] += spec.pad_clearance_m
        length[i] = _length(start, w)
        d_low = float(np.hypot(*np.diff(low[1:, :2], axis=0).T).sum())
        a = env["accel_max"]
        nominal[i] = (
            nominal_leg_s(np.hypot(*(low[0, :2] - o[i, :2])), start[2], z_c[i], ap.z_low, env, ck,
                          spec.cruise_speed_mps)
            + horizontal_time_s(max(d_low - ck.arrive_radius_m, 0.0), ap.spec.speed_mps, a,
                                ck.decel_fraction * a, ck.k_v_per_s)
            + vertical_time_s(ap.z_low - land, env["descent_max"], ck.k_z_per_s, ck.dz_switch_m,
                              env["vz_accel_max"])
        )  # fmt: skip
    wp, nwp, ptr, cnt = _store(ap, lists)
    return {"wp": wp, "nwp": nwp, "ptr": ptr, "cnt": cnt, "length": length,
            "nominal": nominal, "low_from": np.full(n, LOW_FROM_OUTBOUND), "low_to": cnt - 1,
            "gate": cnt - 1}  # fmt: skip


def departure(ap: ApproachPlan, city, spec, site: np.ndarray, site_z: np.ndarray,
              scene: np.ndarray, h: np.ndarray) -> dict:  # fmt: skip
    """Legs scene -> hospital pad ``h`` (n, 3) with the low climb-out."""
    n = site.shape[0]
    exit_ = _pick(ap, scene, site, h[:, :2], reverse=False)
    xy = ap.graph.nodes[exit_]
    wp3, _, _ = plan_legs(city, spec, xy, np.full(n, city.ground_z_m), h[:, :2], h[:, 2])
    street = _paths(ap, scene, exit_)
    vt = ap.spec.turn_speed_mps
    lists, length, low_to = [], np.zeros(n), np.zeros(n, np.int64)
    for i in range(n):  # missions leaving a scene in this step
        s = street[i].copy()
        s[0, 3] = vt  # the scene node: flown by, at the turn speed, from the link
        low = np.concatenate([[[site[i, 0], site[i, 1], ap.z_low, 0.0]], s])
        _slow(ap, low, 0, low.shape[0] - 1)
        w = np.concatenate([low, wp3[i, :1], wp3[i, :3]])  # the climb over X twice: a hover point
        lists.append(w)
        length[i] = _length(np.array([site[i, 0], site[i, 1], site_z[i]]), w)
        low_to[i] = low.shape[0] - 1
    wp, nwp, ptr, cnt = _store(ap, lists)
    return {"wp": wp, "nwp": nwp, "ptr": ptr, "cnt": cnt, "length": length,
            "low_from": np.zeros(n, np.int64), "low_to": low_to, "gate": cnt - 2}  # fmt: skip
