"""SPAWN and the end of flights: demand, routes, departures, arrivals, collisions.

Each fleet has ``count`` demand *slots*. Slot ``s`` flies flight 0, 1, 2, ... one after the other
(with ``replace_on_arrival``, the next departs as soon as the previous one ends), so ``count``
aircraft stay airborne. The route of flight ``k`` of slot ``s`` is a pure function of
``(seed, fleet, s, k)`` (a counter-based hash, not a shared RNG stream): every guidance plugin
flies exactly the same routes, and an extra fleet never changes another fleet's routes.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from airspace.components import ROUTE_K, Agent, Kinematics, Route
from airspace.config.schema import ExplicitRoute, Fleet, RandomRoutes
from airspace.ecs.schedule import Phase, system
from airspace.kernels import dynamics

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """Counter-based hash (SplitMix64 finaliser) of uint64 arrays; wraps modulo 2**64."""
    with np.errstate(over="ignore"):
        z = (np.asarray(x, np.uint64) + np.uint64(0x9E3779B97F4A7C15)) & _M64
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
        return z ^ (z >> np.uint64(31))


def uniforms(seed: int, fleet: str, slot: np.ndarray, k: np.ndarray, n: int) -> np.ndarray:
    """(len(slot), n) uniforms in [0, 1) keyed by (seed, fleet, slot, k, column)."""
    base = splitmix64(np.uint64(seed & 0xFFFFFFFFFFFFFFFF) ^ np.uint64(zlib.crc32(fleet.encode())))
    with np.errstate(over="ignore"):
        h = splitmix64(base ^ (np.asarray(slot, np.uint64) * np.uint64(0x100000001B3)))
        h = splitmix64(h ^ np.asarray(k, np.uint64))
        cols = splitmix64(h[:, None] ^ (np.arange(n, dtype=np.uint64)[None, :] + np.uint64(1)))
    return (cols >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


@dataclass
class Demand:
    """Pending departures: which (fleet, slot, flight) spawns at the next SPAWN phase."""

    fleet: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    slot: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    flight: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    warm: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    share_of_slot: list[np.ndarray] = field(default_factory=list)  # per fleet: slot -> plugin
    pools: list[np.ndarray] = field(default_factory=list)  # per fleet: (P, 2) endpoints

    def push(self, fleet, slot, flight, warm) -> None:
        self.fleet = np.concatenate([self.fleet, np.asarray(fleet, np.int64)])
        self.slot = np.concatenate([self.slot, np.asarray(slot, np.int64)])
        self.flight = np.concatenate([self.flight, np.asarray(flight, np.int64)])
        self.warm = np.concatenate([self.warm, np.asarray(warm, bool)])

    def pop(self):
        out = self.fleet, self.slot, self.flight, self.warm
        self.fleet, self.slot, self.flight, self.warm = (x[:0] for x in out)
        return out


def assign_shares(fleet: Fleet, seed: int) -> np.ndarray:
    """Slot -> index of the fleet's plugin share: exact counts, deterministic shuffle."""
    shares = fleet.shares()
    n = fleet.count
    want = np.array([s.fraction for s in shares]) * n
    counts = np.floor(want).astype(int)
    rest = n - counts.sum()
    counts[np.argsort(-(want - counts), kind="stable")[:rest]] += 1
    labels = np.repeat(np.arange(len(shares)), counts)
    from airspace.systems.resources import rng_stream

    return rng_stream(seed, "shares", fleet.name).permutation(labels)


def build_demand(sim, world) -> Demand:
    """Endpoint pools and the initial departures of every fleet."""
    scn = sim.scenario
    d = Demand()
    city = sim.city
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
        warm = isinstance(fleet.routes, RandomRoutes) and fleet.routes.warm_start
        n0 = 0 if fleet.routes.kind in ("flights", "replay") else fleet.count  # released by time
        d.push(np.full(n0, fi), np.arange(n0), np.zeros(n0), np.full(n0, warm))
    return d


def plan_random(sim, fi: int, slot: np.ndarray, flight: np.ndarray, warm: np.ndarray):
    """Routes for new flights of a random-route fleet, all at once.

    Returns ``(pos, vel, heading, wp, nwp, idx, length)``.
    """
    scn = sim.scenario
    fleet = scn.fleets[fi]
    rt: RandomRoutes = fleet.routes
    pool = sim.demand.pools[fi]
    n = slot.size
    u = uniforms(scn.run.seed, fleet.name, slot, flight, 12)
    o = pool[(u[:, 0] * len(pool)).astype(np.int64)]
    cand = pool[(u[:, 1:9] * len(pool)).astype(np.int64)]  # (n, 8, 2)
    length = np.linalg.norm(cand - o[:, None, :], axis=2)
    ok = (length >= rt.min_length_m) & (length <= rt.max_length_m)
    miss = np.abs(np.clip(length, rt.min_length_m, rt.max_length_m) - length)
    pick = np.where(ok.any(axis=1), ok.argmax(axis=1), miss.argmin(axis=1))
    dest = cand[np.arange(n), pick]
    ground = sim.city.ground_z_m
    top = sim.city.max_height_along(o, dest, radius_m=rt.clearance_radius_m)
    course = np.arctan2(dest[:, 1] - o[:, 1], dest[:, 0] - o[:, 0])
    quadrant = np.floor(np.mod(course, 2 * np.pi) / (np.pi / 2)).astype(np.int64) % 4
    z_c = np.maximum(top + rt.cruise_clearance_m, rt.cruise_alt_min_m) + rt.layer_step_m * quadrant
    z_c = np.minimum(z_c, rt.cruise_alt_max_m)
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
            scn.course_keeping.decel_fraction
            * sim.types.envelope["accel_max"][list(scn.aircraft_types).index(fleet.aircraft)]
        )
        v0 = np.minimum(v, np.sqrt(2.0 * a_dec * (1 - s) * lh))  # able to stop at the end
        vel[w, 0], vel[w, 1] = v0[w] * np.cos(heading[w]), v0[w] * np.sin(heading[w])
        idx[w] = 1
        length3[w] = (1 - s[w]) * lh[w] + (z_c[w] - ground)
    return pos, vel, heading, wp, nwp, idx, length3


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


def spawn_columns(sim, n: int, t: float, *, fleet, actype, slot, priority, transponder, pos, vel,
                  heading, wp, nwp, idx, length, v_cruise) -> dict[str, np.ndarray]:  # fmt: skip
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
        **{f"envelope.{c}": full(n, v[actype]) for c, v in sim.types.envelope.items()},
    }  # fmt: skip


@system(Phase.SPAWN, reads={"Demand", "City"}, writes={"Commands", "Events"})
def spawn_flights(world) -> None:
    """Turn pending departures into spawn commands (one batch per fleet)."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    from airspace.interop import timed

    if (tt := world.resources.get(timed.TimedTraffic)) is not None:
        tt.release_due(sim.demand, world.clock.t_s)  # flights and replays depart by time
    fl, slot, flight, warm = sim.demand.pop()
    if fl.size == 0:
        return
    scn = sim.scenario
    t = world.clock.t_s
    for fi in np.unique(fl):  # loops over fleets, never agents
        sel = fl == fi
        fleet = scn.fleets[fi]
        s, k, w = slot[sel], flight[sel], warm[sel]
        n = s.size
        extra = {}
        if isinstance(fleet.routes, RandomRoutes):
            pos, vel, heading, wp, nwp, idx, length = plan_random(sim, fi, s, k, w)
        elif fleet.routes.kind in ("flights", "replay"):
            pos, vel, heading, wp, nwp, idx, length, extra = timed.plan(world, sim, fi, s, t)
        else:
            pos, vel, heading, wp, nwp, idx, length = plan_explicit(fleet.routes, n)
        ti = list(scn.aircraft_types).index(fleet.aircraft)
        share = sim.demand.share_of_slot[fi][s] if fleet.count else np.zeros(n, np.int64)
        slot_base = sum(len(f.shares()) for f in scn.fleets[:fi])
        tx = sim.types.coop_tx[ti] if fleet.transponder is None else fleet.transponder
        v_cruise = (
            fleet.routes.cruise_speed_mps
            if isinstance(fleet.routes, RandomRoutes)
            else max(float(np.max(wp[0, :, 3])), 1e-3)
        )
        init = spawn_columns(sim, n, t, fleet=fi, actype=ti, slot=slot_base + share,
                             priority=fleet.priority, transponder=tx, pos=pos, vel=vel,
                             heading=heading, wp=wp, nwp=nwp, idx=idx, length=length,
                             v_cruise=v_cruise)  # fmt: skip
        init["agent.demand_slot"], init["agent.flight"] = s, k
        init.update(extra)
        world.commands.spawn(n, init)
        sim.stats["departures"] = sim.stats.get("departures", 0) + n


@system(
    Phase.INTEGRATE,
    after=("check_collisions",),
    reads={"kinematics.pos", "agent.collided", "agent.managed"},
    writes={"route.idx", "agent.arrived", "agent.leg_done", "Commands", "Events", "Demand"},
)
def advance_routes(world) -> None:
    """Waypoint switching; arrivals end the flight (despawn) and queue the slot's next flight."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n == 0:
        return
    k, r, a = f.view(Kinematics), f.view(Route), f.view(Agent)
    ck = sim.scenario.course_keeping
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
    a.leg_done[:] = arrived & a.managed  # a mission controller decides what happens next
    arrived &= ~a.managed
    rows = np.flatnonzero(arrived)
    if rows.size:
        a.arrived[rows] = True
        sim.events.add(world.clock.t_s, "arrival", f.eid[rows], pos=k.pos[rows])
        end_flights(world, sim, rows)


def end_flights(world, sim, rows: np.ndarray) -> None:
    """Despawn ``rows`` after RECORD and queue the next flight of their demand slots."""
    f = world.fleet
    a = f.view(Agent)
    world.commands.despawn_rows(rows)
    fl = a.fleet[rows].astype(np.int64)
    again = np.array(
        [f.replace_on_arrival and f.routes.kind not in ("flights", "replay")
         for f in sim.scenario.fleets]
    )  # fmt: skip
    keep = again[fl]
    if keep.any():
        sim.demand.push(
            fl[keep],
            a.demand_slot[rows][keep],
            a.flight[rows][keep] + 1,
            np.zeros(int(keep.sum()), bool),
        )


@system(
    Phase.INTEGRATE,
    after=("integrate_kinematics",),
    reads={"kinematics.pos", "envelope.radius", "City"},
    writes={"agent.collided", "Commands", "Events", "Demand"},
)
def check_collisions(world) -> None:
    """Building and ground collisions (truth). A collided aircraft is removed from the run."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n == 0:
        return
    k, a = f.view(Kinematics), f.view(Agent)
    building = np.zeros(f.n, bool)
    if sim.city.building_count:
        # the 2.5-D height grid (an upper bound) filters; the exact test runs on candidates only
        xy = k.pos[:, :2]
        cand = np.flatnonzero(k.pos[:, 2] <= sim.city.height_grid.at(xy))
        if cand.size:
            building[cand] = sim.city.inside(k.pos[cand])
    ground = k.pos[:, 2] < sim.city.ground_z_m - 1.0
    from airspace.interop.timed import ghosts

    hit = (building | ground) & ~a.collided & ~ghosts(world, a.fleet)  # replays never collide
    rows = np.flatnonzero(hit)
    if rows.size:
        a.collided[rows] = True
        a.min_clearance[rows] = np.minimum(a.min_clearance[rows], 0.0)  # it touched a building
        kind_b = rows[building[rows]]
        kind_g = rows[~building[rows]]
        sim.events.add(world.clock.t_s, "collision", f.eid[kind_b], pos=k.pos[kind_b])
        sim.events.add(world.clock.t_s, "ground_collision", f.eid[kind_g], pos=k.pos[kind_g])
        end_flights(world, sim, rows)


@system(
    Phase.SENSE, reads={"agent.t_spawn", "kinematics.pos"}, writes={"agent.announced", "Events"}
)
def announce_departures(world) -> None:
    """One departure event for every agent spawned this step (their ids exist only now)."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    a = world.fleet.view(Agent)
    rows = np.flatnonzero(~a.announced)
    if rows.size:
        a.announced[rows] = True
        sim.events.add(
            world.clock.t_s,
            "departure",
            world.fleet.eid[rows],
            pos=world.fleet.column("kinematics.pos")[rows],
        )


PHASES = ("climb", "cruise", "descent")  # ids 0, 1, 2; mission controllers append their own


@system(
    Phase.INTEGRATE,
    after=("advance_routes",),
    reads={"kinematics.pos", "route.*", "agent.managed"},
    writes={"agent.phase"},
)
def update_phase(world) -> None:
    """Flight phase of every agent not managed by a mission controller, from its current leg."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n == 0:
        return
    k, r, a = f.view(Kinematics), f.view(Route), f.view(Agent)
    tgt = r.wp[np.arange(f.n), r.idx.astype(np.int64)]
    dz = tgt[:, 2] - k.pos[:, 2]
    vertical = (
        np.hypot(tgt[:, 0] - k.pos[:, 0], tgt[:, 1] - k.pos[:, 1])
        < 2.0 * sim.scenario.course_keeping.arrive_radius_m
    )
    vertical &= np.abs(dz) > sim.scenario.course_keeping.dz_switch_m
    phase = np.where(vertical, np.where(dz > 0, 0, 2), 1).astype(np.int8)
    free = ~a.managed
    a.phase[free] = phase[free]
