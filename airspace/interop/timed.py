"""Timed fleets: explicit flights with their own departure times, and replayed recordings.

Two route kinds fly a fixed list once instead of keeping ``count`` aircraft airborne:

``flights``
    each flight departs at ``t_departure_s`` from its start state and flies its own waypoints
    (any number: the route window of ``ROUTE_K`` waypoints is paged forward as the flight
    progresses); ``t_end_s`` removes it (BlueSky's ``DEL``).
``replay``
    recorded trajectories, interpolated linearly in time, written into the state of their
    agents at the start of every step: the sensors, detection and safety monitors see them like
    any aircraft, but their guidance and course keeping have no effect (their envelope allows
    no acceleration, so the integrator carries them on the recorded velocity until the next
    step's sample) and they never collide with buildings.

Everything per step is vectorised: one ``np.searchsorted`` over all replay samples, one gather
for the paged routes; Python loops run over fleets only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from airspace.components import ROUTE_K, Agent, Kinematics, Route
from airspace.config.schema import FlightList, ReplayRoutes
from airspace.ecs.column import col
from airspace.ecs.schedule import Phase, system
from airspace.errors import AssetError
from airspace.systems.flights import assign_shares, end_flights
from airspace.systems.resources import Demand, EventLog, Fleets

TIMED_KINDS = ("flights", "replay")
FAR_M = 1.0e8  # a replay agent's only waypoint: never reached, so it never "arrives"

#: Columns this module adds to the fleet table (owner ``plan``).
PLAN_COLUMNS = {
    "base": col(np.int64),  # plan index of route window slot 0 (flights)
    "t_end": col(np.float64, default=np.inf, unit="s"),  # removed at this time
}


@dataclass
class TimedTraffic:
    """The preloaded plans of every timed fleet (a world resource)."""

    n_fleets: int
    is_flights: np.ndarray  # (fleets,) bool
    is_replay: np.ndarray  # (fleets,) bool
    base: np.ndarray  # (fleets,) int64: global index of the fleet's flight/track 0
    # release queue, per timed fleet: slots sorted by departure time and a cursor
    release: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    cursor: dict[int, int] = field(default_factory=dict)
    # flights, global over all flights fleets
    fptr: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    fwp: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    fstart: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    fvel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    fhead: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flen: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fend: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fvmax: np.ndarray = field(default_factory=lambda: np.zeros(0))  # fastest planned speed
    # replay samples, global over all replay fleets, sorted by (track, t)
    rptr: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    rkey: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    rdist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t_lo: float = 0.0
    width: float = 1.0

    def release_due(self, demand, t: float) -> None:
        """Queue the departures due by time ``t`` (departure time <= t)."""
        for fi, (t_dep, slots) in self.release.items():
            c = self.cursor[fi]
            j = int(np.searchsorted(t_dep, t + 1e-9, side="right"))
            if j > c:
                demand.push(np.full(j - c, fi), slots[c:j], np.zeros(j - c), np.zeros(j - c, bool))
                self.cursor[fi] = j

    def replay_state(self, g: np.ndarray, t: float):
        """Interpolated ``(pos, vel, flown, ended)`` of global tracks ``g`` at time ``t``."""
        lo, hi = self.rptr[g], self.rptr[g + 1]
        q = g * self.width + (t - self.t_lo)
        j = np.searchsorted(self.rkey, q, side="right") - 1
        j = np.clip(j, lo, hi - 2)
        t0, t1 = self.rt[j], self.rt[j + 1]
        s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        p0, p1 = self.rpos[j], self.rpos[j + 1]
        pos = p0 + s[:, None] * (p1 - p0)
        vel = (p1 - p0) / (t1 - t0)[:, None]
        flown = self.rdist[j] + s * (self.rdist[j + 1] - self.rdist[j])
        ended = t > self.rt[hi - 1] + 1e-9
        return pos, vel, flown, ended


def has_timed(scn) -> bool:
    return any(f.routes.kind in TIMED_KINDS for f in scn.fleets)


def setup(scn, city, base_dir, demand) -> TimedTraffic:
    """Preload every timed fleet's plans; queue nothing (departures are released by time).

    Without timed fleets this is an empty :class:`TimedTraffic` (releases nothing, no ghosts).
    """
    nf = len(scn.fleets)
    tt = TimedTraffic(
        n_fleets=nf,
        is_flights=np.array([f.routes.kind == "flights" for f in scn.fleets]),
        is_replay=np.array([f.routes.kind == "replay" for f in scn.fleets]),
        base=np.zeros(nf, np.int64),
    )
    fw, fs, fv, fh, fl, fe, fn = [], [], [], [], [], [], []
    tracks: list[tuple[np.ndarray, np.ndarray]] = []
    for fi, fleet in enumerate(scn.fleets):
        rt = fleet.routes
        if isinstance(rt, FlightList):
            tt.base[fi] = len(fs)
            t_dep = np.array([f.t_departure_s for f in rt.flights])
            for f in rt.flights:
                w = np.asarray(f.waypoints, float)
                start = np.asarray(f.start_m, float)
                h = np.deg2rad(f.start_heading_deg)
                fw.append(w)
                fn.append(len(w))
                fs.append(start)
                fv.append([f.start_speed_mps * np.cos(h), f.start_speed_mps * np.sin(h), 0.0])
                fh.append(h)
                pts = np.concatenate([start[None], w[:, :3]])
                fl.append(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()))
                fe.append(np.inf if f.t_end_s is None else f.t_end_s)
        elif isinstance(rt, ReplayRoutes):
            tt.base[fi] = len(tracks)
            try:
                from airspace.interop.recorded import load_tracks  # pyarrow.compute: lazily

                got = load_tracks(rt, city, scn.city, base_dir)
            except AssetError as exc:  # located by the CLI at fleets.<i>.routes.path
                raise AssetError(f"fleets.{fi}.{exc}") from None
            tracks.extend(got)
            t_dep = np.array([tr[0][0] for tr in got])
        else:
            continue
        n = len(t_dep)
        order = np.argsort(t_dep, kind="stable")
        tt.release[fi] = (t_dep[order], order.astype(np.int64))
        tt.cursor[fi] = 0
        demand.share_of_slot[fi] = assign_shares(fleet.model_copy(update={"count": n}),
                                                     scn.run.seed)  # fmt: skip
    if fs:
        tt.fptr = np.concatenate([[0], np.cumsum(fn)]).astype(np.int64)
        tt.fwp = np.concatenate(fw)
        tt.fstart, tt.fvel = np.asarray(fs), np.asarray(fv)
        tt.fhead, tt.flen, tt.fend = np.asarray(fh), np.asarray(fl), np.asarray(fe)
        tt.fvmax = np.maximum.reduceat(tt.fwp[:, 3], tt.fptr[:-1])
    if tracks:
        lens = np.array([len(t) for t, _ in tracks])
        tt.rptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        tt.rt = np.concatenate([t for t, _ in tracks])
        tt.rpos = np.concatenate([p for _, p in tracks])
        seg = np.zeros(len(tt.rt))
        seg[1:] = np.linalg.norm(np.diff(tt.rpos, axis=0), axis=1)
        seg[tt.rptr[:-1]] = 0.0  # no distance across track boundaries
        cum = np.cumsum(seg)
        tt.rdist = cum - np.repeat(cum[tt.rptr[:-1]], lens)
        tt.t_lo = float(tt.rt.min())
        tt.width = float(tt.rt.max() - tt.t_lo) + 1.0
        tt.rkey = np.repeat(np.arange(len(tracks)), lens) * tt.width + (tt.rt - tt.t_lo)
    return tt


def ghosts(world, fleet_of_row: np.ndarray) -> np.ndarray:
    """(n,) bool: rows of replay fleets (they never collide with buildings or the ground)."""
    tt = world.resources.get(TimedTraffic)
    if tt is None or not tt.is_replay.any():
        return np.zeros(fleet_of_row.shape, bool)
    return tt.is_replay[fleet_of_row.astype(np.int64)]


def plan(world, fi: int, slot: np.ndarray, t: float):
    """Spawn state and route window of timed-fleet flights ``slot`` of fleet ``fi``.

    Returns ``(pos, vel, heading, wp, nwp, idx, length, extra)`` where ``extra`` holds the
    additional spawn columns (plan columns; replay envelopes).
    """
    tt: TimedTraffic = world.resources[TimedTraffic]
    g = tt.base[fi] + np.asarray(slot, np.int64)
    n = g.size
    wp = np.zeros((n, ROUTE_K, 4))
    if tt.is_flights[fi]:
        lo, cnt = tt.fptr[g], tt.fptr[g + 1] - tt.fptr[g]
        k = np.arange(ROUTE_K)
        take = lo[:, None] + np.minimum(k[None, :], cnt[:, None] - 1)
        wp[:] = tt.fwp[take]
        nwp = np.minimum(cnt, ROUTE_K).astype(np.int16)
        extra = {"plan.base": np.zeros(n, np.int64), "plan.t_end": tt.fend[g],
                 "route.v_cruise": np.maximum(tt.fvmax[g], 1e-3)}  # fmt: skip
        return (tt.fstart[g].copy(), tt.fvel[g].copy(), tt.fhead[g].copy(), wp, nwp,
                np.zeros(n, np.int16), tt.flen[g].copy(), extra)  # fmt: skip
    pos, vel, _, _ = tt.replay_state(g, t)
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    wp[:, 0] = [FAR_M, FAR_M, 0.0, 0.0]
    wp[:, 0, 2] = pos[:, 2]
    hi = tt.rptr[g + 1] - 1
    extra = {
        "plan.base": np.zeros(n, np.int64),
        "plan.t_end": np.full(n, np.inf),  # a replay ends (arrives) with its recording
        # its mean speed: a replay has no delay
        "route.v_cruise": np.maximum(
            tt.rdist[hi] / np.maximum(tt.rt[hi] - tt.rt[tt.rptr[g]], 1e-9), 1e-3
        ),
        # no acceleration, no limits that bite: the recorded motion is imposed each step
        "envelope.accel_max": np.zeros(n),
        "envelope.vz_accel_max": np.zeros(n),
        "envelope.v_min": np.zeros(n),
        "envelope.v_max": np.full(n, 1e4),
        "envelope.climb_max": np.full(n, 1e4),
        "envelope.descent_max": np.full(n, 1e4),
        "envelope.turn_rate_max": np.full(n, 1e3),
    }
    return (pos, vel, heading, wp, np.ones(n, np.int16), np.zeros(n, np.int16),
            tt.rdist[hi].copy(), extra)  # fmt: skip


@system(
    Phase.SPAWN,
    after=("spawn_flights",),
    reads={"agent.*", "plan.*", "route.*", TimedTraffic, Fleets},
    writes={"route.wp", "route.idx", "route.n", "kinematics.*", "agent.flown", "agent.arrived",
            "Commands", EventLog, Demand},
)  # fmt: skip
def timed_traffic(world) -> None:
    """Page flight routes forward, impose replayed states, end flights at their end time."""
    tt: TimedTraffic | None = world.resources.get(TimedTraffic)
    f = world.fleet
    if tt is None or f.n == 0:
        return
    t = world.clock.t_s
    a, r, k = f.view(Agent), f.view(Route), f.view(Kinematics)
    fleet = a.fleet.astype(np.int64)
    base = f.column("plan.base")
    t_end = f.column("plan.t_end")
    # paging: a flight near the end of its window that has more waypoints moves the window so
    # that the waypoint just reached is slot 0 and the one being flown to is slot 1
    fl = tt.is_flights[fleet]
    if fl.any():
        g = tt.base[fleet] + a.demand_slot
        g = np.where(fl, g, 0)
        total = np.where(fl, tt.fptr[np.minimum(g + 1, len(tt.fptr) - 1)] - tt.fptr[g], 0)
        rows = np.flatnonzero(fl & (r.idx >= ROUTE_K - 2) & (base + r.n < total))
        if rows.size:
            nb = base[rows] + r.idx[rows].astype(np.int64) - 1
            cnt = total[rows] - nb
            kk = np.arange(ROUTE_K)
            take = tt.fptr[g[rows]][:, None] + nb[:, None] + np.minimum(kk, cnt[:, None] - 1)
            r.wp[rows] = tt.fwp[take]
            r.n[rows] = np.minimum(cnt, ROUTE_K)
            r.idx[rows] = 1
            base[rows] = nb
    rp = tt.is_replay[fleet]
    ended = np.zeros(f.n, bool)
    if rp.any():
        rows = np.flatnonzero(rp)
        pos, vel, flown, done = tt.replay_state(tt.base[fleet[rows]] + a.demand_slot[rows], t)
        k.pos[rows] = pos
        k.vel[rows] = vel
        moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.5
        k.heading[rows[moving]] = np.arctan2(vel[moving, 1], vel[moving, 0])
        a.flown[rows] = flown
        ended[rows[done]] = True
    arrived = ended & ~a.collided
    if arrived.any():  # a recording that ended: its flight arrived
        rows = np.flatnonzero(arrived)
        a.arrived[rows] = True
        world.resources[EventLog].add(t, "arrival", f.eid[rows], pos=k.pos[rows])
    gone = np.flatnonzero((ended | (t_end <= t + 1e-9)) & ~a.collided)
    if gone.size:
        end_flights(world, gone)
