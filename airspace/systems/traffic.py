"""SPAWN and the end of flights: demand, routes, departures, arrivals, collisions.

Each fleet has ``count`` demand *slots*. Slot ``s`` flies flight 0, 1, 2, ... one after the other
(with ``replace_on_arrival``, the next departs as soon as the previous one ends), so ``count``
aircraft stay airborne. The route of flight ``k`` of slot ``s`` is a pure function of
``(seed, fleet, s, k)`` (a counter-based hash, not a shared RNG stream): every guidance plugin
flies exactly the same routes, and an extra fleet never changes another fleet's routes.
"""

from __future__ import annotations

import numpy as np

from airspace.city.city import City
from airspace.components import ROUTE_K, Agent, Kinematics, Route
from airspace.config.schema import CourseKeeping, ExplicitRoute, RandomRoutes, Run, Separation
from airspace.config.streets import StreetRoutes
from airspace.ecs.schedule import Phase, system
from airspace.interop.timed import TimedTraffic
from airspace.kernels import dynamics
from airspace.systems import streets
from airspace.systems.air import AirMass, fly
from airspace.systems.streets import StreetTraffic
from airspace.systems.flights import (
    END_FLIGHT_READS,
    END_FLIGHT_WRITES,
    assign_shares,
    end_flights,
)
from airspace.systems.resources import Demand, EventLog, Fleets, RunStats, TypeTable

from airspace.systems.hashing import splitmix64, uniforms  # noqa: F401 (re-exported)


def build_demand(scn, city) -> Demand:
    """Endpoint pools and the initial departures of every fleet."""
    d = Demand()
    from airspace.systems.resources import rng_stream

    for fi, fleet in enumerate(scn.fleets):
        d.share_of_slot.append(assign_shares(fleet, scn.run.seed))
        pool = np.zeros((0, 2))
        if isinstance(fleet.routes, RandomRoutes):
            rng = rng_stream(scn.run.seed, "endpoints", fleet.name)
            free = city.sample_free_points(rng, 4096, margin_m=40.0)
            pads = city.helipads[:, :2] if len(city.helipads) else np.zeros((0, 2))
            ep = fleet.routes.endpoints
            pool = pads if ep == "helipads" and len(pads) else free
            if ep == "mixed" and len(pads):
                pool = np.concatenate([free, np.repeat(pads, max(1, 512 // len(pads)), axis=0)])
        d.pools.append(pool)
        warm = isinstance(fleet.routes, RandomRoutes | StreetRoutes) and fleet.routes.warm_start
        n0 = 0 if fleet.routes.kind in ("flights", "replay") else fleet.count  # released by time
        d.push(np.full(n0, fi), np.arange(n0), np.zeros(n0), np.full(n0, warm))
    return d


#: Warm-start positions tried along the leg before a flight of the initial traffic waits.
WARM_DRAWS = 16


def plan_random(world, fi: int, slot: np.ndarray, flight: np.ndarray, warm: np.ndarray,
                draw: np.ndarray | None = None):  # fmt: skip
    """Routes for new flights of a random-route fleet, all at once.

    ``draw`` (per flight, ``0..WARM_DRAWS-1``) picks which of the flight's warm-start
    positions along its leg is used (0: the first; others when it would start in conflict).
    Returns ``(pos, vel, heading, wp, nwp, idx, length)``.
    """
    res = world.resources
    city, types, types_ck = res[City], res[TypeTable], res[CourseKeeping]
    fleet = res[Fleets].specs[fi]
    rt: RandomRoutes = fleet.routes
    pool = res[Demand].pools[fi]
    n = slot.size
    u = uniforms(res[Run].seed, fleet.name, slot, flight, 11 + WARM_DRAWS)
    if draw is not None:  # column 9 is the first draw, 12.. the others (10, 11 are spare)
        col = np.where(draw == 0, 9, 11 + draw)
        u[:, 9] = u[np.arange(n), col]
    o = pool[(u[:, 0] * len(pool)).astype(np.int64)]
    cand = pool[(u[:, 1:9] * len(pool)).astype(np.int64)]  # (n, 8, 2)
    length = np.linalg.norm(cand - o[:, None, :], axis=2)
    ok = (length >= rt.min_length_m) & (length <= rt.max_length_m)
    miss = np.abs(np.clip(length, rt.min_length_m, rt.max_length_m) - length)
    pick = np.where(ok.any(axis=1), ok.argmax(axis=1), miss.argmin(axis=1))
    low = np.zeros(n, bool)
    if rt.cruise == "below_roofs":  # the first candidate whose straight corridor allows it
        z_low, free = below_roof_legs(world, fi, o, cand)
        good = ok & free
        low = good.any(axis=1)
        pick = np.where(low, good.argmax(axis=1), pick)
    dest = cand[np.arange(n), pick]
    ground = city.ground_z_m
    top = res[Demand].corridor_top(fi, slot, flight, lambda rows: city.max_height_along(
        o[rows], dest[rows], radius_m=rt.clearance_radius_m))  # fmt: skip
    course = np.arctan2(dest[:, 1] - o[:, 1], dest[:, 0] - o[:, 0])
    quadrant = np.floor(np.mod(course, 2 * np.pi) / (np.pi / 2)).astype(np.int64) % 4
    z_c = np.maximum(top + rt.cruise_clearance_m, rt.cruise_alt_min_m) + rt.layer_step_m * quadrant
    z_c = np.minimum(z_c, rt.cruise_alt_max_m)
    if low.any():
        z_c[low] = z_low[np.arange(n), pick][low]
    v = rt.cruise_speed_mps
    wp = np.zeros((n, ROUTE_K, 4))
    wp[:, 0, :2], wp[:, 0, 2], wp[:, 0, 3] = o, z_c, 0.0
    wp[:, 1, :2], wp[:, 1, 2], wp[:, 1, 3] = dest, z_c, v
    wp[:, 2, :2], wp[:, 2, 2], wp[:, 2, 3] = dest, ground, 0.0
    nwp = np.full(n, 3, np.int16)
    leg = dest - o
    lh = np.linalg.norm(leg, axis=1)
    heading = np.arctan2(leg[:, 1], leg[:, 0])
    length3 = lh + 2 * (z_c - ground)
    pos = np.column_stack([o, np.full(n, ground)])
    vel = np.zeros((n, 3))
    idx = np.zeros(n, np.int16)
    if warm.any():  # initial traffic: already in cruise somewhere along its leg
        s = 0.05 + 0.9 * u[:, 9]
        w = warm
        pos[w, :2] = o[w] + s[w, None] * leg[w]
        pos[w, 2] = z_c[w]
        a_dec = (
            types_ck.decel_fraction
            * types.envelope["accel_max"][types.names.index(fleet.aircraft)]
        )
        v0 = np.minimum(v, np.sqrt(2.0 * a_dec * (1 - s) * lh))  # able to stop at the end
        vel[w, 0], vel[w, 1] = v0[w] * np.cos(heading[w]), v0[w] * np.sin(heading[w])
        idx[w] = 1
        length3[w] = (1 - s[w]) * lh[w] + (z_c[w] - ground)
    return pos, vel, heading, wp, nwp, idx, length3


def below_roof_legs(world, fi: int, o: np.ndarray, cand: np.ndarray):
    """Below-roof cruise altitude of each candidate leg ``o -> cand`` and whether it is free.

    The altitude is ``cruise_alt_min_m`` plus the layer of the leg's course (as above the
    roofs); the leg is free when no roof within the rotor radius plus ``wall_clearance_m`` of
    the straight leg (the conservative height grid) is higher than ``wall_clearance_m`` below
    it, so the rotor disc keeps ``wall_clearance_m`` from every wall and roof on the way, the
    vertical climb and descent over the end points included. Returns (n, C) arrays.
    """
    res = world.resources
    fleet = res[Fleets].specs[fi]
    rt: RandomRoutes = fleet.routes
    n, c = cand.shape[:2]
    types = res[TypeTable]
    reach = float(types.envelope["radius"][types.names.index(fleet.aircraft)]) + rt.wall_clearance_m
    a = np.repeat(o, c, axis=0)
    b = cand.reshape(-1, 2)
    top = res[City].max_height_along(a, b, radius_m=reach).reshape(n, c)
    course = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
    quadrant = np.floor(np.mod(course, 2 * np.pi) / (np.pi / 2)).astype(np.int64) % 4
    z = np.minimum(rt.cruise_alt_min_m + rt.layer_step_m * quadrant.reshape(n, c),
                   rt.cruise_alt_max_m)  # fmt: skip
    return z, top + rt.wall_clearance_m <= z


def plan_explicit(rt: ExplicitRoute, n: int):
    """The same fixed flight for ``n`` agents."""
    wps = np.asarray(rt.waypoints, float)
    if len(wps) > ROUTE_K:
        from airspace.errors import ConfigError

        raise ConfigError(f"explicit route: at most {ROUTE_K} waypoints, got {len(wps)}")
    wp = np.zeros((n, ROUTE_K, 4))
    wp[:, : len(wps)] = wps
    start = np.asarray(rt.start_m, float)
    h = np.deg2rad(rt.start_heading_deg)
    pos = np.tile(start, (n, 1))
    vel = np.tile([rt.start_speed_mps * np.cos(h), rt.start_speed_mps * np.sin(h), 0.0], (n, 1))
    pts = np.concatenate([start[None], wps[:, :3]])
    length = np.full(n, np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return (
        pos,
        vel,
        np.full(n, h),
        wp,
        np.full(n, len(wps), np.int16),
        np.zeros(n, np.int16),
        length,
    )


def spawn_columns(types: TypeTable, n: int, t: float, *, fleet, actype, slot, priority,
                  transponder, pos, vel, heading, wp, nwp, idx, length,
                  v_cruise) -> dict[str, np.ndarray]:  # fmt: skip
    """The spawn columns of ``n`` new agents: state, route, labels and the type's envelope.

    Shared by every system that spawns aircraft (demand flights here, mission helicopters in
    ``airspace.missions``); scalars are broadcast to ``(n,)``.
    """
    full = np.full
    return {
        "kinematics.pos": pos, "kinematics.vel": vel, "kinematics.heading": heading,
        "route.wp": wp, "route.idx": idx, "route.n": nwp, "route.length": length,
        "route.v_cruise": full(n, v_cruise),
        "agent.fleet": full(n, fleet), "agent.actype": full(n, actype),
        "agent.slot": np.broadcast_to(slot, (n,)).copy(), "agent.priority": full(n, priority),
        "agent.cooperative": full(n, transponder), "agent.t_spawn": full(n, t),
        **{f"envelope.{c}": full(n, v[actype]) for c, v in types.envelope.items()},
    }  # fmt: skip


#: A departure also waits while it would come within the NMAC cylinder of anyone within this
#: time on straight lines (an NMAC that no guidance could prevent, made by the spawn itself).
SPAWN_LOOKAHEAD_S = 10.0


def spawn_conflicts(existing: np.ndarray, new: np.ndarray, horizontal_m: float,
                    vertical_m: float, existing_vel: np.ndarray | None = None,
                    new_vel: np.ndarray | None = None,
                    lookahead_s: float = 0.0) -> np.ndarray:  # fmt: skip
    """Which of ``new`` (m, 3) would start in conflict, (m,) bool.

    A new aircraft conflicts when, flying straight on at its velocity (``new_vel``, zero if not
    given) while the others do the same (``existing_vel``), it would be inside the separation
    cylinder (horizontal distance below ``horizontal_m`` and vertical below ``vertical_m``) of
    an existing aircraft or of a new one earlier in ``new`` at some time in
    ``[0, lookahead_s]`` (0: now only). Of two new aircraft in conflict with each other the
    first may go. Vectorised: the existing aircraft within reach of the new ones' bounding box
    are tested against the new ones (the test of ``kernels.api.detect_conflicts``).
    """
    from airspace.kernels import cpa
    from airspace.kernels.api import conflict_pads

    m = len(new)
    out = np.zeros(m, bool)
    if m == 0:
        return out
    nv = np.zeros_like(new) if new_vel is None else new_vel
    ev = np.zeros_like(existing) if existing_vel is None else existing_vel
    vmax = float(max(np.abs(nv).max(initial=0.0), np.abs(ev).max(initial=0.0)))
    reach = horizontal_m + 2.0 * np.sqrt(2.0) * vmax * lookahead_s
    lo, hi = new[:, :2].min(axis=0) - reach, new[:, :2].max(axis=0) + reach
    near = np.all((existing[:, :2] >= lo) & (existing[:, :2] <= hi), axis=1)
    pos = np.ascontiguousarray(np.concatenate([new, existing[near]]), dtype=np.float64)
    vel = np.ascontiguousarray(np.concatenate([nv, ev[near]]), dtype=np.float64)
    if len(pos) < 2:
        return out
    # only the pairs with a new aircraft (the others' conflicts among themselves do not matter)
    pad_h, pad_v = conflict_pads(pos, vel, horizontal_m, vertical_m, lookahead_s)
    cpa.new_conflict_flags(pos, vel, m, float(horizontal_m), float(vertical_m),
                           float(lookahead_s), pad_h, pad_v, out,
                           np.full(m, -1, np.int64))  # fmt: skip
    return out


def departure_conflicts(existing: np.ndarray, existing_vel: np.ndarray, new: np.ndarray,
                        new_vel: np.ndarray, sep: Separation,
                        lookahead_s: float = SPAWN_LOOKAHEAD_S, known: np.ndarray | None = None,
                        blocker: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """Which of ``new`` would start in loss of separation now, or come within the NMAC
    cylinder within ``lookahead_s`` on straight lines: (m,) bool.

    Exactly ``spawn_conflicts(existing, new, h, v) | spawn_conflicts(existing, new, nmac_h,
    nmac_v, existing_vel, new_vel, lookahead_s)``, with one gathering of the aircraft within
    reach of the new ones for both tests, and the look-ahead test run only on the new aircraft
    the first leaves free.

    ``known``: (m,) bool, new aircraft already known to be in loss of separation now with an
    earlier new one (not tested again). ``blocker``: (m,) int64, filled with the row the first
    test found each flagged new aircraft in conflict with (``< m``: a new one; ``>= m``: an
    aircraft flying; -1: none, or flagged by the look-ahead test only); rows of ``known`` keep
    what the caller put there.
    """
    from airspace.kernels import cpa

    m = len(new)
    out = np.zeros(m, bool) if known is None else known.copy()
    blk = np.full(m, -1, np.int64) if blocker is None else blocker
    if m == 0 or out.all():
        return out
    f64 = np.float64
    cpa.departure_flags(np.ascontiguousarray(new, f64), np.ascontiguousarray(new_vel, f64),
                        np.ascontiguousarray(existing, f64),
                        np.ascontiguousarray(existing_vel, f64), float(sep.horizontal_m),
                        float(sep.vertical_m), float(sep.nmac_horizontal_m),
                        float(sep.nmac_vertical_m), float(lookahead_s), out, blk)  # fmt: skip
    return out


def random_plans(world, fi: int, slot: np.ndarray, flight: np.ndarray, warm: np.ndarray):
    """:func:`plan_random` of these flights, with the cold plans of the flights that waited
    at the previous step taken from ``Demand.plans`` (drawn once, not at every step).

    The flights that waited depart again first, in the same order (they are pushed back in
    order before any other departure of the fleet), so the cache is checked against the first
    flights by key and used by position; anything else is planned afresh."""
    cache = world.resources[Demand].plans.get(fi)
    if cache is None:
        return plan_random(world, fi, slot, flight, warm)
    keys, have, cached = cache
    w_n = keys.size
    key = (slot[:w_n].astype(np.int64) << np.int64(32)) | flight[:w_n].astype(np.int64)
    if slot.size < w_n or not np.array_equal(key, keys) or warm[:w_n].any():
        return plan_random(world, fi, slot, flight, warm)
    if slot.size == w_n and have.all():
        return cached
    hit = np.zeros(slot.size, bool)
    hit[:w_n] = have
    miss = np.flatnonzero(~hit)
    fresh = plan_random(world, fi, slot[miss], flight[miss], warm[miss])
    out = []
    for x, c in zip(fresh, cached, strict=True):
        y = np.empty((slot.size, *x.shape[1:]), x.dtype)
        y[miss] = x
        y[:w_n][have] = c
        out.append(y)
    return tuple(out)


def keep_plans(world, fi: int, slot: np.ndarray, flight: np.ndarray, cold: np.ndarray,
               plan) -> None:  # fmt: skip
    """Keep, for the next step, the keys of fleet ``fi``'s waiting flights (in order) and the
    plans of those waiting at their origin (``cold``, aligned with them)."""
    demand = world.resources[Demand]
    if not slot.size:
        demand.plans.pop(fi, None)
        return
    key = (slot.astype(np.int64) << np.int64(32)) | flight.astype(np.int64)
    demand.plans[fi] = (key, cold, plan)


@system(
    Phase.SPAWN,
    reads={City, Fleets, Run, Separation, CourseKeeping, TypeTable, "kinematics.pos",
           "kinematics.vel", TimedTraffic},
    writes={Demand, RunStats, "Commands", EventLog, StreetTraffic},
)  # fmt: skip
def spawn_flights(world) -> None:
    """Turn pending departures into spawn commands (one batch per fleet).

    Departures are conflict-free: a flight that would start inside the separation cylinder of
    an aircraft already flying (or of another flight departing in the same step), or come
    within the NMAC cylinder within ``SPAWN_LOOKAHEAD_S`` on straight lines, waits and is
    tried again at the next step
    (``stats["spawn_waits"]`` counts these flight-steps); the initial traffic first tries up
    to ``WARM_DRAWS`` points along its leg, and one that finds none waits and departs from its
    origin like any other flight. So no run starts with a loss of separation or an
    NMAC made by its own spawning.
    """
    from airspace.interop import timed

    res = world.resources
    demand, stats, types = res[Demand], res[RunStats], res[TypeTable]
    fleets = res[Fleets].specs
    if (tt := res.get(timed.TimedTraffic)) is not None:
        tt.release_due(demand, world.clock.t_s)  # flights and replays depart by time
    fl, slot, flight, warm = demand.pop()
    if fl.size == 0:
        return
    t = world.clock.t_s
    plans = []
    for fi in np.flatnonzero(np.bincount(fl)):  # over fleets (in order), never agents
        sel = fl == fi
        fleet = fleets[fi]
        s, k, w = slot[sel], flight[sel], warm[sel]
        n = s.size
        extra = {}
        if isinstance(fleet.routes, RandomRoutes):
            plan = random_plans(world, fi, s, k, w)
        elif isinstance(fleet.routes, StreetRoutes):
            plan, extra = streets.plan(world, fi, s, k, w)
        elif fleet.routes.kind in ("flights", "replay"):
            *plan, extra = timed.plan(world, fi, s, t)
        else:
            plan = plan_explicit(fleet.routes, n)
        plans.append((fi, s, k, w, plan, extra))
    sep = res[Separation]
    here = world.fleet.column("kinematics.pos")
    here_v = world.fleet.column("kinematics.vel")

    def conflicts(pos, vel, new, new_vel):  # in LoS now, or an NMAC within the look-ahead
        return departure_conflicts(pos, vel, new, new_vel, sep, SPAWN_LOOKAHEAD_S)

    offs = np.cumsum([0] + [p[1].size for p in plans])
    gkey, static = _flight_keys(plans, fleets)
    known, blk = _known_blocked(demand, gkey, static, plans, offs)
    wait = departure_conflicts(here, here_v, np.concatenate([p[4][0] for p in plans]),
                               np.concatenate([p[4][1] for p in plans]), sep,
                               SPAWN_LOOKAHEAD_S, known, blk)  # fmt: skip
    for q, p in enumerate(plans):  # timed flights and replays keep their recorded start
        if fleets[p[0]].routes.kind in ("flights", "replay"):
            wait[offs[q] : offs[q + 1]] = False
    for d in range(1, WARM_DRAWS):  # initial traffic: other positions along the leg
        retry = [np.flatnonzero(wait[offs[q] : offs[q + 1]] & p[3]) for q, p in enumerate(plans)]
        if not sum(r.size for r in retry):
            break
        go = [~wait[offs[q] : offs[q + 1]] for q in range(len(plans))]
        flying = np.concatenate([here] + [p[4][0][g] for p, g in zip(plans, go, strict=True)])
        flying_v = np.concatenate([here_v] + [p[4][1][g] for p, g in zip(plans, go, strict=True)])
        alt = [_replan(world, p, r, d) if r.size else None
               for p, r in zip(plans, retry, strict=True)]  # fmt: skip
        still = conflicts(flying, flying_v, np.concatenate([a[0] for a in alt if a is not None]),
                          np.concatenate([a[1] for a in alt if a is not None]))  # fmt: skip
        at = 0
        for q, (r, a) in enumerate(zip(retry, alt, strict=True)):
            if a is None:
                continue
            ok = ~still[at : at + r.size]
            at += r.size
            for x, y in zip(plans[q][4], a, strict=True):
                x[r[ok]] = y[ok]
            for c, y in getattr(a, "extra", {}).items():  # street flights: their paging columns
                plans[q][5][c][r[ok]] = y[ok]
            wait[offs[q] + r[ok]] = False
    _keep_blocked(demand, gkey, static, blk, wait)
    for q, (fi, s, k, w, plan, extra) in enumerate(plans):
        go = ~wait[offs[q] : offs[q + 1]]
        if isinstance(fleets[fi].routes, RandomRoutes):
            cold = ~go & ~w  # waiting at the origin: the same plan at the next step
            keep_plans(world, fi, s[~go], k[~go], ~w[~go],
                       plan if cold.all() else tuple(x[cold] for x in plan))  # fmt: skip
            # the corridors of the others (warm starts that found no place: their cold plan
            # is drawn at the next step)
            demand.keep_corridor(fi, s[~go & w], k[~go & w])
        else:
            demand.keep_corridor(fi, s[~go], k[~go])
        if not go.all():
            n_wait = int((~go).sum())
            # initial traffic that found no free place along its leg departs from its origin
            # like any other flight (it does not draw its leg again at every step)
            demand.push(np.full(n_wait, fi), s[~go], k[~go], np.zeros(n_wait, bool))
            stats["spawn_waits"] = stats.get("spawn_waits", 0) + n_wait
        if not go.any():
            continue
        fleet = fleets[fi]
        s, k = s[go], k[go]
        pos, vel, heading, wp, nwp, idx, length = (x[go] for x in plan)
        extra = {c: v[go] for c, v in extra.items()}
        n = s.size
        ti = types.names.index(fleet.aircraft)
        share = demand.share_of_slot[fi][s] if fleet.count else np.zeros(n, np.int64)
        slot_base = sum(len(f.shares()) for f in fleets[:fi])
        tx = types.coop_tx[ti] if fleet.transponder is None else fleet.transponder
        v_cruise = (
            fleet.routes.cruise_speed_mps
            if isinstance(fleet.routes, RandomRoutes | StreetRoutes)
            else max(float(np.max(wp[0, :, 3])), 1e-3)
        )
        init = spawn_columns(types, n, t, fleet=fi, actype=ti, slot=slot_base + share,
                             priority=fleet.priority, transponder=tx, pos=pos, vel=vel,
                             heading=heading, wp=wp, nwp=nwp, idx=idx, length=length,
                             v_cruise=v_cruise)  # fmt: skip
        init["agent.demand_slot"], init["agent.flight"] = s, k
        init.update(extra)
        world.commands.spawn(n, init)
        stats["departures"] = stats.get("departures", 0) + n


def _flight_keys(plans, fleets) -> tuple[np.ndarray, np.ndarray]:
    """One int64 key per departing flight (fleet, slot, flight), and whether its start is
    static: the origin of a random-route flight that is not a warm start (a pure function of
    the flight, the same at every step while it waits)."""
    i64 = np.int64
    gkey = np.concatenate([(i64(p[0]) << i64(56)) | (p[1].astype(i64) << i64(32))
                           | p[2].astype(i64) for p in plans])  # fmt: skip
    static = np.concatenate([np.full(p[1].size, isinstance(fleets[p[0]].routes, RandomRoutes))
                             & ~p[3] for p in plans])  # fmt: skip
    if len(fleets) >= 128 or any(p[1].size and (p[1].max() >= 1 << 24 or p[2].max() >= 1 << 32)
                                 for p in plans):  # fmt: skip
        static[:] = False  # the key cannot hold them: nothing is taken as known
    return gkey, static


def _known_blocked(demand, gkey, static, plans, offs) -> tuple[np.ndarray, np.ndarray]:
    """The departures known to be in loss of separation now with an earlier departure.

    A static departure that was, at the previous step, in loss of separation with an earlier
    static departure (``Demand.blocked``) still is when that one departs again before it in
    this step's order: both stand at the same place, and the test now is on positions only.
    The flights that waited come first in their fleet's departures, in the same order (checked
    by key); returns the (m,) known flags and the blocker row of each (-1: none)."""
    m = gkey.size
    known, blk = np.zeros(m, bool), np.full(m, -1, np.int64)
    keys, pb = demand.blocked
    if not keys.size or not (pb >= 0).any():
        return known, blk
    now = np.full(keys.size, -1, np.int64)  # row of each waiting flight in this step's order
    fl_w = keys >> np.int64(56)
    for q, p in enumerate(plans):  # over fleets
        seg = np.flatnonzero(fl_w == p[0])
        if seg.size and p[1].size >= seg.size:
            rows = offs[q] + np.arange(seg.size)
            if np.array_equal(gkey[rows], keys[seg]):
                now[seg] = rows
    w = np.flatnonzero(pb >= 0)
    qr, er = now[w], now[pb[w]]
    ok = (qr >= 0) & (er >= 0) & (er < qr)
    qr, er = qr[ok], er[ok]
    ok = static[qr] & static[er]
    known[qr[ok]] = True
    blk[qr[ok]] = er[ok]
    return known, blk


def _keep_blocked(demand, gkey, static, blk, wait) -> None:
    """Remember the waiting departures (keys, in order) and, for the static ones in loss of
    separation with an earlier static one that waits too, that one's place among them."""
    m = gkey.size
    rows = np.flatnonzero(wait)
    at = np.full(m, -1, np.int64)
    at[rows] = np.arange(rows.size)
    b = blk[rows]
    ok = static[rows] & (b >= 0) & (b < m)
    ok[ok] &= static[b[ok]] & wait[b[ok]]
    pb = np.full(rows.size, -1, np.int64)
    pb[ok] = at[b[ok]]
    demand.blocked = (gkey[rows], pb)


class _Plan(tuple):
    """A plan tuple that carries extra spawn columns (street flights' paging columns)."""


def _replan(world, p, r, d):
    """Another warm-start draw ``d`` for rows ``r`` of plan ``p`` (random or street routes)."""
    fi = p[0]
    draw = np.full(r.size, d)
    if isinstance(world.resources[Fleets].specs[fi].routes, StreetRoutes):
        plan, extra = streets.plan(world, fi, p[1][r], p[2][r], p[3][r], draw)
        out = _Plan(plan)
        out.extra = extra
        return out
    return plan_random(world, fi, p[1][r], p[2][r], p[3][r], draw)


@system(
    Phase.INTEGRATE,
    after=("check_collisions",),
    reads={CourseKeeping, "kinematics.pos", "route.wp", "route.n", "route.managed",
           "agent.collided", *END_FLIGHT_READS},
    writes={"route.idx", "route.leg_done", "agent.arrived", EventLog, *END_FLIGHT_WRITES},
)  # fmt: skip
def advance_routes(world) -> None:
    """Waypoint switching; arrivals end the flight (despawn) and queue the slot's next flight."""
    f = world.fleet
    if f.n == 0:
        return
    k, r, a = f.view(Kinematics), f.view(Route), f.view(Agent)
    ck = world.resources[CourseKeeping]
    arrived = np.zeros(f.n, bool)
    dynamics.advance_routes(
        k.pos,
        r.wp,
        r.idx,
        r.n,
        ck.switch_radius_m,
        ck.dz_switch_m,
        ck.arrive_radius_m,
        ck.arrive_dz_m,
        arrived,
    )
    arrived &= ~a.collided
    r.leg_done[:] = arrived & r.managed  # the route's feature decides what happens next
    arrived &= ~r.managed
    rows = np.flatnonzero(arrived)
    if rows.size:
        a.arrived[rows] = True
        world.resources[EventLog].add(world.clock.t_s, "arrival", f.eid[rows], pos=k.pos[rows])
        end_flights(world, rows)


@system(
    Phase.INTEGRATE,
    after=("integrate_kinematics",),
    reads={"kinematics.pos", "envelope.radius", City, TimedTraffic, *END_FLIGHT_READS},
    writes={"agent.collided", "agent.min_clearance", EventLog, *END_FLIGHT_WRITES},
)
def check_collisions(world) -> None:
    """Building and ground collisions (truth). A collided aircraft is removed from the run.

    A building collision is the rotor disc (``radius_m`` of the aircraft type, horizontal,
    centred on the aircraft) touching a building: a rotor tip at a wall counts, not only the
    centre inside. Roofs are not part of the building (an aircraft may stand on a rooftop pad).
    """
    from airspace.components import Envelope

    f = world.fleet
    if f.n == 0:
        return
    city, events = world.resources[City], world.resources[EventLog]
    k, a = f.view(Kinematics), f.view(Agent)
    building = np.zeros(f.n, bool)
    if city.building_count:
        # the 2.5-D height grid (an upper bound of the roofs within the largest disc) filters;
        # the exact disc test runs on candidates only
        radius = f.view(Envelope).radius
        r_max = float(radius.max())
        top = roof_bound(city.height_grid, k.pos, r_max)
        cand = np.flatnonzero(k.pos[:, 2] <= top)
        if cand.size:  # the square of cells passes whole street canyons: the corridor query
            xy = k.pos[cand, :2]
            cand = cand[k.pos[cand, 2] <= city.height_grid.max_along(xy, xy, r_max)]
        if cand.size:  # ... and, below the roofs, the wall-distance bound (it holds for every
            # altitude from the aircraft's up): farther from every wall than the radius is clear
            far = city.wall_distance.lower_bound(k.pos[cand, None, :2], k.pos[cand, 2])
            cand = cand[far[:, 0] <= radius[cand] + 1e-6]
        if cand.size:
            building[cand] = city.disc_collides(k.pos[cand], radius[cand])
    ground = k.pos[:, 2] < city.ground_z_m - 1.0
    from airspace.interop.timed import ghosts

    hit = (building | ground) & ~a.collided & ~ghosts(world, a.fleet)  # replays never collide
    rows = np.flatnonzero(hit)
    if rows.size:
        a.collided[rows] = True
        a.min_clearance[rows] = np.minimum(a.min_clearance[rows], 0.0)  # it touched a building
        kind_b = rows[building[rows]]
        kind_g = rows[~building[rows]]
        events.add(world.clock.t_s, "collision", f.eid[kind_b], pos=k.pos[kind_b])
        events.add(world.clock.t_s, "ground_collision", f.eid[kind_g], pos=k.pos[kind_g])
        end_flights(world, rows)


def roof_bound(grid, pos: np.ndarray, radius_m: float, exact: bool = False) -> np.ndarray:
    """(n,) an upper bound of the roofs within ``radius_m`` of each point (n, 3), never below
    ``grid.max_along(xy, xy, radius_m)``: the highest cell within ``ceil(radius / cell) + 1``
    cells of the point's cell (a square of cells, no row spans), so a filter on it passes every
    point that filter passes. Where a point is above the blocks of the grid's block maximum
    that cover that square, their maximum is returned instead (a larger bound that the point
    is above all the same: ``z <= bound`` selects the same points), unless ``exact``."""
    from airspace.city.grid import BLOCK
    from airspace.kernels.broadphase import roof_within_cells

    reach = int(np.ceil(radius_m / grid.cell_m)) + 1
    out = np.empty(len(pos))
    p = np.ascontiguousarray(pos, np.float64)
    if exact:
        p = p.copy()
        p[:, 2] = -np.inf
    roof_within_cells(grid.heights, grid.block_max, BLOCK, float(grid.x0), float(grid.y0),
                      float(grid.cell_m), reach, float(grid.floor_z), p, out)  # fmt: skip
    if np.isnan(out).any():  # a coordinate that is not a number: as the corridor query says
        bad = np.flatnonzero(np.isnan(out))
        out[bad] = grid.max_along(pos[bad, :2], pos[bad, :2], radius_m)
    return out


#: Columns of a flight's first state that define its unimpeded flight.
FIRST_STATE = ("eid", "kinematics.pos", "kinematics.vel", "kinematics.heading", "route.wp",
               "route.idx", "route.n", *(f"envelope.{c}" for c in (
                   "accel_max", "accel_box", "v_min", "v_max", "climb_max", "descent_max",
                   "vz_accel_max", "turn_rate_max")), "agent.t_spawn")  # fmt: skip


@system(
    Phase.SENSE,
    reads={"agent.t_spawn", "route.managed", "street.*", *FIRST_STATE[1:]},
    writes={"agent.announced", EventLog, Demand},
)
def announce_departures(world) -> None:
    """One departure event for every agent spawned this step (their ids exist only now)."""
    a = world.fleet.view(Agent)
    rows = np.flatnonzero(~a.announced)
    if rows.size:
        a.announced[rows] = True
        world.resources[EventLog].add(
            world.clock.t_s,
            "departure",
            world.fleet.eid[rows],
            pos=world.fleet.column("kinematics.pos")[rows],
        )
        own = rows[~world.fleet.column("route.managed")[rows]]  # re-planned routes: no baseline
        f = world.fleet
        store = world.resources[Demand].first_states
        for key in FIRST_STATE + (streets.FIRST_STATE if "street.cnt" in f.spec else ()):
            store.setdefault(key, []).append(
                f.eid[own].copy() if key == "eid" else f.column(key)[own].copy()
            )


def unimpeded_flights(world, eids: np.ndarray, max_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Time and 3-D distance of each flight's route flown alone, with course keeping only.

    The baseline of ``delay_s`` and ``extra_distance_m``: the same first state, route and
    aircraft type, flown through the engine's own course-keeping, envelope, integration and
    waypoint kernels at the run's time step, with no other traffic and no guidance, until it
    arrives (so climb, cruise, deceleration, descent and approach are all included, and a
    ``none`` flight in empty airspace has a delay and extra distance of 0). All flights are
    flown together as one batch (vectorised over flights; a loop over time steps only), and
    a flight leaves the batch when it arrives. NaN for flights that were not recorded at
    departure (mission helicopters) or that do not arrive within ``max_s``.
    """
    eids = np.asarray(eids, np.int64)
    t_out, d_out = np.full(eids.size, np.nan), np.full(eids.size, np.nan)
    demand = world.resources.get(Demand)
    store = demand.first_states if demand is not None else {}
    if not eids.size or not store.get("eid"):
        return t_out, d_out
    first = {k: np.concatenate(v) for k, v in store.items()}
    if not first["eid"].size:
        return t_out, d_out
    order = np.argsort(first["eid"])
    at = np.minimum(np.searchsorted(first["eid"], eids, sorter=order), order.size - 1)
    found = first["eid"][order[at]] == eids
    src = order[at[found]]
    dest = np.flatnonzero(found)
    c = {k: np.ascontiguousarray(v[src]) for k, v in first.items()}
    ck = world.resources[CourseKeeping]
    dt = world.resources[Run].dt_s
    m = dest.size
    flown = np.zeros(m)
    acc_ck, acc = np.zeros((m, 3)), np.zeros((m, 3))
    psi_ref, v_ref = np.zeros(m), np.zeros(m)
    live = np.arange(m)  # positions in dest of the flights still flying
    air = world.resources.get(AirMass) or AirMass()  # the run's air: the same wind
    t0, wind = c["agent.t_spawn"], np.zeros((m, 3))
    pos, vel, hd = c["kinematics.pos"], c["kinematics.vel"], c["kinematics.heading"]
    wp, idx, nwp = c["route.wp"], c["route.idx"], c["route.n"]
    env = {k.split(".")[1]: v for k, v in c.items() if k.startswith("envelope.")}
    paged = [c[k] for k in streets.FIRST_STATE] if "street.cnt" in c else []
    for step in range(1, int(np.ceil(max_s / dt)) + 1):  # over time steps, not flights
        if live.size == 0:
            break
        dynamics.course_keeping(pos, vel, hd, wp, idx, nwp, env["accel_max"], env["climb_max"],
                                env["descent_max"], ck.k_v_per_s, ck.k_psi_per_s, ck.k_z_per_s,
                                ck.k_vz_per_s, ck.decel_fraction, ck.arrive_radius_m, acc_ck,
                                psi_ref, v_ref, wind)  # fmt: skip
        dynamics.apply_envelope(acc_ck, vel - wind, env["accel_max"], env["accel_box"],
                                env["v_min"], env["v_max"], env["vz_accel_max"],
                                env["turn_rate_max"], dt, acc)  # fmt: skip
        fly(air, t0 + (step - 1) * dt, pos, vel, hd, wind, acc, dt, env["v_max"],
            env["climb_max"], env["descent_max"], flown)  # fmt: skip
        arrived = np.zeros(live.size, bool)
        dynamics.advance_routes(pos, wp, idx, nwp, ck.switch_radius_m, ck.dz_switch_m,
                                ck.arrive_radius_m, ck.arrive_dz_m, arrived)  # fmt: skip
        if paged:  # street routes: their windows page forward as in the run
            streets.page_windows(world.resources[StreetTraffic], wp, idx, nwp, *paged)
        if arrived.any():
            t_out[dest[live[arrived]]] = step * dt
            d_out[dest[live[arrived]]] = flown[arrived]
            keep = ~arrived
            live = live[keep]
            pos, vel, hd, wp, idx, nwp, flown, acc_ck, acc, psi_ref, v_ref, wind, t0 = (
                np.ascontiguousarray(x[keep])
                for x in (pos, vel, hd, wp, idx, nwp, flown, acc_ck, acc, psi_ref, v_ref, wind,
                          t0)  # fmt: skip
            )
            env = {k: np.ascontiguousarray(v[keep]) for k, v in env.items()}
            paged = [np.ascontiguousarray(x[keep]) for x in paged]
    return t_out, d_out


PHASES = ("climb", "cruise", "descent")  # ids 0, 1, 2; mission controllers append their own


@system(
    Phase.INTEGRATE,
    after=("advance_routes",),
    reads={"kinematics.pos", "route.*", CourseKeeping},
    writes={"agent.phase"},
)
def update_phase(world) -> None:
    """Flight phase of every agent on an unmanaged route, from its current leg."""
    ck = world.resources[CourseKeeping]
    f = world.fleet
    if f.n == 0:
        return
    k, r, a = f.view(Kinematics), f.view(Route), f.view(Agent)
    tgt = r.wp[np.arange(f.n), r.idx.astype(np.int64)]
    dz = tgt[:, 2] - k.pos[:, 2]
    vertical = (
        np.hypot(tgt[:, 0] - k.pos[:, 0], tgt[:, 1] - k.pos[:, 1])
        < 2.0 * ck.arrive_radius_m
    )
    vertical &= np.abs(dz) > ck.dz_switch_m
    phase = np.where(vertical, np.where(dz > 0, 0, 2), 1).astype(np.int8)
    free = ~r.managed
    a.phase[free] = phase[free]
