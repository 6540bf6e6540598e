"""The shortcuts of street-flight spawning against the plain computations they replace:
the path read-back kernel, the endpoint rows kept by the street graph, the cold starts kept
with each route, and the in-place compaction of the fleet table."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import airspace
from airspace.city.city import City
from airspace.city.streets import StreetGraph
from airspace.config import schema
from airspace.config.schema import CourseKeeping, Run
from airspace.ecs.table import Table
from airspace.kernels.compact import compact_rows
from airspace.kernels.paths import walk_back
from airspace.systems import streets
from airspace.systems.hashing import uniforms
from airspace.systems.resources import TypeTable
from airspace.systems.streets import StreetTraffic
from tests.engine.test_street_routes import grid


def _random_graph(rng, n=60, m=150):
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    keep = a != b
    w = rng.integers(1, 4, keep.sum()).astype(float)  # integer lengths: many equal paths
    return csr_matrix((w, (a[keep], b[keep])), shape=(n, n))


def _plain_walk(pred, start, dest):
    """A predecessor walk, one node at a time (the test oracle)."""
    path = [dest]
    cur = dest
    while cur != start:
        cur = pred[cur]
        if cur < 0:
            break
        path.append(cur)
    return path[::-1]


def test_walk_back_reads_back_the_shortest_paths():
    rng = np.random.default_rng(3)
    mat = _random_graph(rng)
    src = np.array([0, 5, 17])
    d, p = dijkstra(mat, directed=True, indices=src, return_predecessors=True)
    row = rng.integers(0, src.size, 400)
    dest = rng.integers(0, mat.shape[0], 400)
    dest[:3] = src[row[:3]]  # a path of one node
    paths, count = walk_back(p, row, src[row], dest)
    assert not np.isfinite(d[row, dest]).all()  # some destinations are unreachable
    for i in range(dest.size):
        want = _plain_walk(p[row[i]], src[row[i]], dest[i])
        assert count[i] == len(want)
        assert paths[i, : count[i]].tolist() == want
        assert (paths[i, count[i] :] == -1).all()
        if np.isfinite(d[row[i], dest[i]]):  # a whole path: its length is the distance
            assert want[0] == src[row[i]]
            length = sum(mat[u, v] for u, v in pairwise(want))
            assert length == pytest.approx(d[row[i], dest[i]])
    assert paths.shape[1] == count.max()


def _graph(mat, endpoints):
    n = mat.shape[0]
    z = np.zeros(0)
    return StreetGraph(np.zeros((n, 2)), z.astype(np.int64), z.astype(np.int64), z, z,
                       z.astype(np.int64), z, z, z, z.astype(bool), mat, z.astype(np.int64),
                       z.astype(np.int64), np.asarray(endpoints, np.int64), "test")


def test_endpoint_rows_kept_on_demand_equal_dijkstra_from_every_endpoint():
    rng = np.random.default_rng(5)
    mat = _random_graph(rng)
    ep = np.sort(rng.choice(mat.shape[0], 40, replace=False))
    full_d, full_p = dijkstra(mat, directed=True, indices=ep, return_predecessors=True)
    g = _graph(mat, ep)
    for k in (3, 10, 25, 40):  # rows asked for in pieces, some again
        src = rng.choice(ep, k, replace=False)
        d, p = g.from_origins(src)
        at = np.searchsorted(ep, src)
        np.testing.assert_array_equal(d, full_d[at].astype(np.float32).astype(np.float64))
        np.testing.assert_array_equal(p, full_p[at])
    # a node that is not an endpoint has no paths here (as when every row was computed)
    other = np.setdiff1d(np.arange(mat.shape[0]), ep)[:2]
    d, p = g.from_origins(other)
    assert np.isinf(d).all()
    assert (p == -9999).all()
    _, pred = g.all_pairs
    np.testing.assert_array_equal(pred[ep], full_p)


def _plain_waypoints(g, paths, count, rt, ground, a_dec=None):
    """Street waypoint lists with numpy alone, flights in parallel arrays (the oracle)."""
    n, width = paths.shape
    m = np.maximum(count - 1, 0)  # segments per flight
    fr, j = np.nonzero(np.arange(max(width - 1, 1))[None, :] < m[:, None])  # sorted by flight
    u, v = paths[fr, j], paths[fr, j + 1]
    arc = g.arcs_between(u, v)
    if np.any(arc < 0):  # pragma: no cover - a path only follows open arcs
        raise RuntimeError("street route left the open graph")
    z_arc = g.z[arc]
    hd = g.heading[arc]
    first = np.r_[True, fr[1:] != fr[:-1]]  # first segment of its flight
    last = np.r_[fr[1:] != fr[:-1], True]
    z_prev = np.where(first, z_arc, np.roll(z_arc, 1))
    z_next = np.where(last, z_arc, np.roll(z_arc, -1))
    z_start = np.minimum(z_prev, z_arc)  # node waypoints take the lower adjacent layer
    z_end = np.minimum(z_arc, z_next)
    turn = np.abs(np.angle(np.exp(1j * (hd - np.roll(hd, 1)))))
    sharp = ~first & (np.rad2deg(turn) > rt.turn_angle_deg) & (rt.turn_exit_m > 0)
    p0, p1 = g.nodes[u], g.nodes[v]
    seg = np.hypot(*(p1 - p0).T)
    unit = (p1 - p0) / np.maximum(seg, 1e-9)[:, None]
    climb = z_start < z_arc - 1e-9
    descend = z_end < z_arc - 1e-9
    e_in = np.minimum(np.maximum(np.where(sharp, rt.turn_exit_m, 0.0),
                                 np.where(climb, rt.layer_change_m, 0.0)), 0.5 * seg)  # fmt: skip
    e_out = np.minimum(np.where(descend, rt.layer_change_m, 0.0), seg - e_in)
    has_in = (sharp | climb) & (e_in >= streets.MIN_LEG_M)
    has_out = descend & (e_out >= streets.MIN_LEG_M) & (seg - e_out - e_in >= streets.MIN_LEG_M)
    in_xy = p0 + e_in[:, None] * unit
    out_xy = p1 - e_out[:, None] * unit
    org = paths[:, 0]
    dst = paths[np.arange(n), np.maximum(count - 1, 0)]
    z0 = np.full(n, ground + rt.layer_base_m)
    z0[fr[first]] = z_start[first]
    vc, vt = rt.cruise_speed_mps, rt.turn_speed_mps
    v_in = np.where(sharp, vt, vc)
    # rows: climb (order 0), per segment j entry (3j + 1), leave (3j + 2), end node (3j + 3),
    # landing (3m + 4); kind 1 marks the node waypoints where a sharp turn is
    is_turn_end = np.r_[sharp[1:], False] & ~last
    parts = [
        (np.arange(n), np.zeros(n), np.column_stack([g.nodes[org], z0, np.zeros(n)]), 0),
        (fr[has_in], 3 * j[has_in] + 1,
         np.column_stack([in_xy[has_in], z_arc[has_in], v_in[has_in]]), 0),
        (fr[has_out], 3 * j[has_out] + 2,
         np.column_stack([out_xy[has_out], z_arc[has_out], np.full(int(has_out.sum()), vc)]), 0),
        (fr, 3 * j + 3, np.column_stack([p1, z_end, np.full(fr.size, vc)]), 1),
        (np.arange(n), 3 * m + 4, np.column_stack([g.nodes[dst], np.full(n, ground),
                                                  np.zeros(n)]), 0),
    ]  # fmt: skip
    f_all = np.concatenate([x[0] for x in parts])
    o_all = np.concatenate([x[1] for x in parts])
    w_all = np.concatenate([x[2] for x in parts])
    node = np.concatenate([np.full(len(x[0]), x[3] == 1) for x in parts])
    turn_all = np.zeros(len(f_all), bool)
    n_head = n + int(has_in.sum()) + int(has_out.sum())
    turn_all[n_head : n_head + fr.size] = is_turn_end
    last_node = np.zeros(len(f_all), bool)
    last_node[n_head : n_head + fr.size] = last
    order = np.lexsort((o_all, f_all))
    w, f_s, node, turn_s, last_node = (x[order] for x in (w_all, f_all, node, turn_all,
                                                           last_node))  # fmt: skip
    # node waypoints too close after the previous waypoint are left out (not the last node
    # before the landing, which the landing needs)
    gap = np.full(len(w), np.inf)
    gap[1:] = np.hypot(*(w[1:, :2] - w[:-1, :2]).T)
    same = np.r_[False, f_s[1:] == f_s[:-1]]
    drop = node & same & (gap < streets.MIN_LEG_M) & ~last_node
    keep = ~drop
    turn_s[:-1] |= drop[1:] & turn_s[1:]  # a left-out turn node hands its turn back
    w, f_s, turn_s = w[keep], f_s[keep], turn_s[keep]
    cnt = np.bincount(f_s, minlength=n).astype(np.int64)
    ptr = np.concatenate([[0], np.cumsum(cnt)[:-1]]).astype(np.int64)
    # every waypoint within turn_exit_m (along the route) after a sharp turn is flown at the
    # turn speed: street nodes can be closer than that, and the turn is not over at the first
    step = np.zeros(len(w))
    step[1:] = np.hypot(*(w[1:, :2] - w[:-1, :2]).T)
    step[ptr[cnt > 0]] = 1e7  # flights apart
    s_along = np.cumsum(step)
    since = s_along - np.maximum.accumulate(np.where(turn_s, s_along, -np.inf))
    slow = (since <= rt.turn_exit_m) & (w[:, 3] > 0)
    w[slow, 3] = np.minimum(w[slow, 3], vt)
    if a_dec is not None:
        streets.slow_down(w, ptr, cnt, float(a_dec))
    return w, ptr, cnt


@pytest.mark.parametrize("rules", [{}, {"turn_exit_m": 0.0}, {"layer_change_m": 0.5},
                                   {"layer_change_m": 60.0, "turn_angle_deg": 5.0},
                                   {"turn_exit_m": 40.0, "turn_speed_mps": 2.0}])  # fmt: skip
def test_street_waypoint_kernel_equals_the_array_computation(tmp_path, rules):
    sim = airspace.Simulation(schema.load(grid(tmp_path, count=5, duration=5.0)))
    street = sim.world.resources[StreetTraffic]
    g = street.graphs[0]
    rt = sim.world.resources[schema.Resolved].scenario.fleets[0].routes.model_copy(update=rules)
    rng = np.random.default_rng(11)
    o = rng.choice(g.endpoints, 300)
    cand = rng.choice(g.endpoints, (300, 8))
    cand[:5] = o[:5, None]  # flights whose every candidate is their origin
    paths, count = streets._routes(g, o, cand, rt.min_length_m, rt.max_length_m)
    assert (count > 2).mean() > 0.9
    ground = sim.world.resources[City].ground_z_m
    for a_dec in (None, 0.9):
        got = streets.waypoints(g, paths, count, rt, ground, a_dec)
        want = _plain_waypoints(g, paths, count, rt, ground, a_dec)
        for x, y in zip(got, want, strict=True):
            np.testing.assert_array_equal(x, y)
    # one flight at a time gives the same lists as the batch (the turn speeds included)
    w, ptr, cnt = got
    for f in (0, 7, 150):
        one = streets.waypoints(g, paths[f : f + 1], count[f : f + 1], rt, ground, a_dec)[0]
        np.testing.assert_array_equal(one, w[ptr[f] : ptr[f] + cnt[f]])


def _plain_start(wps, ptr, cnt, warm, s01, a_dec, ground):
    """The first state of street flights from their waypoint lists alone, each batch on its
    own (the computation the planner now keeps with each route)."""
    n = ptr.size
    xy0 = wps[ptr, :2]
    second = wps[ptr + 1]
    heading = np.arctan2(second[:, 1] - xy0[:, 1], second[:, 0] - xy0[:, 0])
    pos = np.column_stack([xy0, np.full(n, ground)])
    vel = np.zeros((n, 3))
    base = np.zeros(n, np.int64)
    idx = np.zeros(n, np.int16)
    flight = np.repeat(np.arange(n), cnt)
    d = np.zeros(len(wps))
    d[1:] = np.hypot(*(wps[1:, :2] - wps[:-1, :2]).T)
    d[ptr] = 0.0
    d3 = np.zeros(len(wps))
    d3[1:] = np.sqrt(d[1:] ** 2 + (wps[1:, 2] - wps[:-1, 2]) ** 2)
    d3[ptr] = 0.0
    d3[ptr + 1] = wps[ptr + 1, 2] - ground + d[ptr + 1]
    cum = np.cumsum(d)
    cum0 = cum[ptr]
    total = cum[ptr + cnt - 1] - cum0
    length = np.bincount(flight, weights=d3, minlength=n) + (wps[ptr + cnt - 2, 2] - ground)
    w = np.asarray(warm, bool) & (total > 0)
    if w.any():
        rows = np.flatnonzero(w)
        target = cum0[rows] + (0.05 + 0.9 * s01[rows]) * total[rows]
        q = np.searchsorted(cum, target, side="left")
        q = np.clip(q, ptr[rows] + 1, ptr[rows] + cnt[rows] - 2)
        a, b = wps[q - 1], wps[q]
        lh = np.maximum(d[q], 1e-9)
        frac = np.clip((target - (cum[q] - d[q])) / lh, 0.0, 1.0)
        p = a[:, :3] + frac[:, None] * (b[:, :3] - a[:, :3])
        hd = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
        nxt = np.where(q + 1 < ptr[rows] + cnt[rows], wps[np.minimum(q + 1, len(wps) - 1), 3], 0)
        v0 = np.minimum(b[:, 3], np.sqrt(nxt**2 + 2.0 * a_dec * (1 - frac) * lh))
        pos[rows] = p
        vel[rows, 0], vel[rows, 1] = v0 * np.cos(hd), v0 * np.sin(hd)
        heading[rows] = hd
        base[rows] = q - 1 - ptr[rows]
        idx[rows] = 1
        rest = cum[ptr[rows] + cnt[rows] - 1] - target
        length[rows] = rest + (b[:, 2] - ground)
    return pos, vel, heading, base, idx, length


def test_street_plans_reused_for_waiting_flights_equal_plans_from_scratch(tmp_path):
    sim = airspace.Simulation(schema.load(grid(tmp_path, count=40, duration=5.0)))
    world = sim.world
    street = world.resources[StreetTraffic]
    slot = np.arange(500, 530)
    flight = np.arange(30) % 3
    cold = np.zeros(30, bool)
    first, extra = streets.plan(world, 0, slot, flight, cold)  # planned now
    # again, in another order with flights not planned yet among them, cold and warm
    slot2 = np.concatenate([slot[::-1], np.arange(600, 610)])
    flight2 = np.concatenate([flight[::-1], np.zeros(10, np.int64)])
    for warm in (np.zeros(40, bool), np.arange(40) % 2 == 0):
        for draw in (None, np.full(40, 3)):
            got, ext = streets.plan(world, 0, slot2, flight2, warm, draw)
            ptr, cnt = ext["street.ptr"], ext["street.cnt"]
            wps = np.concatenate([street.wp[p : p + c] for p, c in zip(ptr, cnt, strict=True)])
            local0 = np.concatenate([[0], np.cumsum(cnt)[:-1]])
            u = uniforms(world.resources[Run].seed, "d", slot2, flight2, 26)
            col = 9 if draw is None else 9 + draw
            s01 = u[np.arange(40), np.broadcast_to(col, (40,))]
            types = world.resources[TypeTable]
            a_dec = (world.resources[CourseKeeping].decel_fraction
                     * types.envelope["accel_max"][types.names.index("drone")])  # fmt: skip
            pos, vel, heading, base, idx, length = _plain_start(
                wps, local0, cnt, warm, s01, a_dec, world.resources[City].ground_z_m)
            for x, y in zip(got[:3], (pos, vel, heading), strict=True):
                np.testing.assert_array_equal(x, y)
            np.testing.assert_array_equal(ext["street.base"], base)
            np.testing.assert_array_equal(got[5], idx)
            np.testing.assert_array_equal(got[6], length)
            assert warm.any() == bool(idx.any())  # warm flights start in the air
    # the reused routes are the same routes
    back = {(s, k): (p, c) for s, k, p, c in zip(slot2, flight2, ptr, cnt, strict=True)}
    for s, k, p, c in zip(slot, flight, extra["street.ptr"], extra["street.cnt"], strict=True):
        assert back[(s, k)] == (p, c)
    for x, y in zip(first, streets.plan(world, 0, slot, flight, cold)[0], strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(("shape", "dtype"), [((), np.float64), ((), bool), ((), np.int16),
                                               ((3,), np.float64), ((32, 4), np.int8),
                                               ((8, 4), np.float64)])  # fmt: skip
def test_in_place_compaction_equals_the_masked_copy(shape, dtype):
    rng = np.random.default_rng(7)
    for _ in range(30):
        a = (rng.random((50, *shape)) * 100).astype(dtype)
        n = int(rng.integers(1, 51))
        gone = np.sort(rng.choice(n, int(rng.integers(1, n + 1)), replace=False))
        keep = np.ones(n, bool)
        keep[gone] = False
        want = a.copy()
        want[: n - gone.size] = a[:n][keep]
        got = a.copy()
        compact_rows(got, gone.astype(np.int64), n)
        np.testing.assert_array_equal(got, want)
    strided = np.arange(40.0).reshape(20, 2)[:, 0]  # not contiguous: the plain copy
    compact_rows(strided, np.array([0, 5]), 20)
    assert strided[:18].tolist() == [float(2 * i) for i in range(20) if i not in (0, 5)]


def test_despawn_keeps_every_column_of_the_survivors():
    from airspace.components import Kinematics, Route

    t = Table([Kinematics, Route], capacity=8)
    rng = np.random.default_rng(1)
    n = 30
    init = {k: rng.random((n, *t.spec[k].shape)).astype(t.spec[k].dtype) for k in t.spec}
    eids = t.spawn(n, init)
    gone = np.array([2, 9, 10, 29, 9])  # unsorted, one twice
    t.despawn_rows(gone)
    keep = np.setdiff1d(np.arange(n), gone)
    assert t.n == keep.size
    np.testing.assert_array_equal(t.eid, eids[keep])
    for k in t.spec:
        np.testing.assert_array_equal(t.column(k), init[k][keep])
    np.testing.assert_array_equal(t.entities.row[t.eid & 0xFFFFFFFF], np.arange(t.n))


def test_despawn_after_growth_and_new_columns_moves_the_current_arrays():
    from airspace.components import Kinematics
    from airspace.ecs.column import col

    t = Table([Kinematics], capacity=4)
    rng = np.random.default_rng(2)
    ref: dict[str, list] = {k: [] for k in t.spec}

    def spawn(m):
        init = {k: rng.random((m, *t.spec[k].shape)).astype(t.spec[k].dtype) for k in t.spec}
        t.spawn(m, init)
        for k in t.spec:
            ref[k].extend(init[k])

    def despawn(rows):
        t.despawn_rows(np.asarray(rows))
        for k in t.spec:
            ref[k] = [x for i, x in enumerate(ref[k]) if i not in set(rows)]

    spawn(3)
    despawn([1])  # the row views are made here
    spawn(10)  # growth: new arrays
    despawn([0, 5])
    t.add_columns("extra", {"flag": col(np.int16)})
    ref["extra.flag"] = [0] * t.n
    spawn(2)
    despawn([3, 4, 11])
    for k in t.spec:
        np.testing.assert_array_equal(t.column(k), np.asarray(ref[k]).reshape(t.column(k).shape))
