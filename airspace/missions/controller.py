"""The mission controller: dispatch, spawn and the phase machine of managed helicopters.

Mission helicopters and loop helicopters fly *managed* routes (``route.managed``): the engine
flies their current leg and sets ``route.leg_done`` when its last waypoint is reached; the
systems here decide what comes next, for all such rows at once.

Per-agent state lives in fleet-table columns ``missions.*`` (declared in :data:`COLUMNS`, added
by the missions feature); per-mission records live in :class:`MissionState` (a resource), arrays
indexed by mission number, written vectorised when rows change stage.

Stages (each one a flight phase of the results, ``agent.phase`` = ``phase_base + stage``):

=============  ========================================================================
dh_liftoff     vertical climb over the base pad, up to ``liftoff_height_m`` above it
dh_climb       the rest of the climb to cruise height over the pad
dh_cruise      cruise to the point over the incident site
dh_descent     descent and landing at the scene (ends when the landing switch is reached)
dh_on_scene    on the ground for ``on_scene_s`` (guidance commands are overridden: parked)
dh_to_hospital the whole leg from the scene to the receiving hospital
dh_at_hospital patient handover, ``handover_s`` (parked)
dh_return      the leg back to base; the agent is removed when it lands
loop           loop traffic (sightseeing / news / police)
dh_approach    with ``missions.approach``: below the roofs along the streets to the scene,
               and the landing there (after ``dh_descent`` over the entry node)
dh_climbout    with ``missions.approach``: from the scene below the roofs to the exit node
=============  ========================================================================

Python loops here run over the dispatches being assigned in a step (O(dispatches) over a run),
never over agents.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airspace.city.city import City
from airspace.components import ROUTE_K, Agent, Control, Kinematics, Route
from airspace.config.schema import CourseKeeping, Run
from airspace.ecs.column import col
from airspace.ecs.schedule import Phase, system
from airspace.errors import ConfigError
from airspace.missions.dispatch import draw_sites, poisson_times, site_pool
from airspace.missions.profile import nominal_leg_s, plan_legs
from airspace.missions.spec import MissionsSpec
from airspace.systems import streets, traffic
from airspace.systems.resources import EventLog, Fleets, RunStats, TypeTable, rng_stream

STAGES = ("dh_liftoff", "dh_climb", "dh_cruise", "dh_descent", "dh_on_scene", "dh_to_hospital",
          "dh_at_hospital", "dh_return", "loop")  # fmt: skip
LIFTOFF, CLIMB, CRUISE, DESCENT, ON_SCENE, TO_HOSPITAL, AT_HOSPITAL, RETURN, LOOP = range(9)
#: Stages of the low-level approach (their phases exist only with ``missions.approach``).
LOW_STAGES = ("dh_approach", "dh_climbout")
APPROACH, CLIMBOUT = 9, 10

#: Mission status codes (``MissionState.status``).
STATUS = ("pending", "assigned", "airborne", "done", "lost")
PENDING, ASSIGNED, AIRBORNE, DONE, LOST = range(5)

COLUMNS = {
    "mission": col(np.int64, default=-1),  # mission number, -1 for loop agents
    "loop": col(np.int64, default=-1),  # loop agent number, -1 for missions
    "stage": col(np.int8, default=0),  # STAGES id
    "t_until": col(np.float64, unit="s"),  # end of the current ground stage
    "z_origin": col(np.float64, unit="m"),  # pad height of the current leg's origin
    "avoid_mark": col(np.float64, unit="s"),  # agent.t_avoid at the last lift-off
}
#: Columns of legs with a low part (``missions.approach``): their whole waypoint list in
#: ``ApproachPlan.store`` (``cnt`` 0: a leg of the default profile), the window's base, the
#: global route indices of the low part and the first one where the pad approach may engage.
LOW_COLUMNS = {
    "ptr": col(np.int64),
    "cnt": col(np.int64),
    "base": col(np.int64),
    "low_from": col(np.int64),
    "low_to": col(np.int64),
    "gate": col(np.int64),
}


@dataclass
class MissionState:
    """Everything the controller keeps besides the ``missions.*`` columns."""

    spec: MissionsSpec
    fleet: int  # index of the mission fleet in scenario.fleets
    actype: int
    slot: int  # guidance plugin instance of the mission fleet
    priority: int
    transponder: bool
    envelope: dict[str, float]  # the mission aircraft type's envelope columns
    phase_base: int  # PhaseNames index of STAGES[0]
    base_names: list[str]
    base_xyz: np.ndarray  # (B, 3) pad positions [m]
    recv_names: list[str]
    recv_xyz: np.ndarray  # (R, 3)
    ac_base: np.ndarray  # (A,) base of each aircraft
    ac_busy: np.ndarray  # (A,) bool
    # per mission (M,)
    t_dispatch: np.ndarray
    site: np.ndarray  # (M, 2) [m]
    site_z: np.ndarray  # (M,) pad height at the site (ground) [m]
    hospital: np.ndarray  # receiving hospital (index into recv_*)
    status: np.ndarray  # int8 STATUS code
    aircraft: np.ndarray  # -1 until assigned
    base: np.ndarray
    eid: np.ndarray
    times: dict[str, np.ndarray]  # t_assigned_s, t_liftoff_s, ... (NaN until it happens)
    avoid_s: np.ndarray  # time in avoidance modes while airborne [s]
    dist_to_scene_m: np.ndarray
    nominal_to_scene_s: np.ndarray
    # loops
    loop_fleets: list[int]
    loop_count: int = 0
    approach: object = None  # airspace.missions.approach.ApproachPlan (missions.approach)

    @property
    def n(self) -> int:
        return self.t_dispatch.size


TIMES = ("t_assigned_s", "t_liftoff_s", "t_on_scene_s", "t_leave_scene_s", "t_at_hospital_s",
         "t_leave_hospital_s", "t_end_s")  # fmt: skip


def _fleet_index(scn, name: str, what: str) -> int:
    names = [f.name for f in scn.fleets]
    if name not in names:
        raise ConfigError(f"{what}: fleet {name!r} is not in fleets ({', '.join(names)})")
    fi = names.index(name)
    f = scn.fleets[fi]
    if f.count != 0:
        raise ConfigError(f"{what}: fleet {name!r} must have count: 0 (the missions spawn it)")
    if f.replace_on_arrival:
        raise ConfigError(f"{what}: fleet {name!r} must have replace_on_arrival: false")
    if len(f.shares()) != 1:
        raise ConfigError(f"{what}: fleet {name!r} must use a single guidance plugin")
    return fi


def _pads(city, names: list[str], what: str) -> np.ndarray:
    known = list(city.helipad_names)
    idx = []
    for nm in names:
        if nm not in known:
            raise ConfigError(f"{what}: helipad {nm!r} is not in the city ({', '.join(known)})")
        idx.append(known.index(nm))
    return city.helipads[np.asarray(idx, np.int64)].reshape(-1, 3)


def setup(spec: MissionsSpec, scn, city, types: TypeTable, phase_names: list[str],
          resolved=None) -> MissionState:  # fmt: skip
    """Check cross references, draw the dispatches, append the mission phases to ``phase_names``.

    ``resolved`` (the scenario with its file) is needed for ``missions.approach``.

    Returns the :class:`MissionState` (the missions feature adds the ``missions.*`` columns)."""
    fi = _fleet_index(scn, spec.fleet, "missions.fleet")
    fleet = scn.fleets[fi]
    ti = list(scn.aircraft_types).index(fleet.aircraft)
    slot = sum(len(f.shares()) for f in scn.fleets[:fi])
    tx = bool(types.coop_tx[ti] if fleet.transponder is None else fleet.transponder)
    env = {c: float(v[ti]) for c, v in types.envelope.items()}
    base_names = [b.helipad for b in spec.bases]
    base_xyz = _pads(city, base_names, "missions.bases")
    recv_names = list(spec.receiving) if spec.receiving is not None else list(city.helipad_names)
    if not recv_names:
        raise ConfigError("missions.receiving: the city has no helipads; add some")
    recv_xyz = _pads(city, recv_names, "missions.receiving")
    ac_base = np.repeat(np.arange(len(spec.bases)), [b.aircraft for b in spec.bases])
    loop_fleets = [_fleet_index(scn, lp.fleet, f"missions.loops.{i}.fleet")
                   for i, lp in enumerate(spec.loops)]  # fmt: skip

    seed = scn.run.seed
    t_end = spec.dispatch_until_s or scn.run.duration_s
    t_p = poisson_times(rng_stream(seed, "missions", "dispatch"), spec.dispatch_rate_per_h, t_end)
    pts, p = site_pool(city, spec.incidents, rng_stream(seed, "missions", "site_pool"))
    s_p = draw_sites(rng_stream(seed, "missions", "sites"), pts, p, t_p.size)
    t_x = np.array([d.t_s for d in spec.dispatches], float)
    s_x = np.array([d.site_m for d in spec.dispatches], float).reshape(-1, 2)
    t_all = np.concatenate([t_x, t_p])
    order = np.argsort(t_all, kind="stable")
    t_d, site = t_all[order], np.concatenate([s_x, s_p])[order]
    m = t_d.size
    d2 = ((site[:, None, :] - recv_xyz[None, :, :2]) ** 2).sum(-1)
    hospital = np.argmin(d2, axis=1) if m else np.zeros(0, np.int64)
    site_z = np.full(m, city.ground_z_m)
    state = MissionState(
        spec=spec, fleet=fi, actype=ti, slot=slot, priority=int(fleet.priority), transponder=tx,
        envelope=env, phase_base=len(phase_names), base_names=base_names, base_xyz=base_xyz,
        recv_names=recv_names, recv_xyz=recv_xyz, ac_base=ac_base,
        ac_busy=np.zeros(ac_base.size, bool), t_dispatch=t_d, site=site, site_z=site_z,
        hospital=hospital, status=np.zeros(m, np.int8), aircraft=np.full(m, -1, np.int64),
        base=np.full(m, -1, np.int64), eid=np.full(m, -1, np.int64),
        times={k: np.full(m, np.nan) for k in TIMES}, avoid_s=np.zeros(m),
        dist_to_scene_m=np.full(m, np.nan), nominal_to_scene_s=np.full(m, np.nan),
        loop_fleets=loop_fleets,
    )  # fmt: skip
    phase_names.extend(STAGES)
    if spec.approach is not None:
        from airspace.missions import approach

        state.approach = approach.setup(spec, resolved, city, env["radius"], env["accel_max"],
                                     scn.course_keeping, site)  # fmt: skip
        phase_names.extend(LOW_STAGES)
    return state


# ---------------------------------------------------------------------------- spawning


def _init(types: TypeTable, n: int, t: float, fleet: int, actype: int, slot: int,
          priority: int, tx: bool, pos, vel, heading, wp, nwp, idx, length,
          v_cruise: float) -> dict:  # fmt: skip
    """Spawn columns of managed agents: the engine's own, plus ``route.managed``."""
    init = traffic.spawn_columns(types, n, t, fleet=fleet, actype=actype, slot=slot,
                                 priority=priority, transponder=tx, pos=pos, vel=vel,
                                 heading=heading, wp=wp, nwp=nwp, idx=idx, length=length,
                                 v_cruise=v_cruise)  # fmt: skip
    init["route.managed"] = np.ones(n, bool)
    return init


def _assign(state: MissionState, t: float) -> None:
    """Give due dispatches (FIFO) the nearest free aircraft; O(dispatches this step)."""
    due = np.flatnonzero((state.status == PENDING) & (state.t_dispatch <= t))
    for m in due:  # dispatches, not agents
        free = np.flatnonzero(~state.ac_busy)
        if free.size == 0:
            return
        d = np.linalg.norm(state.base_xyz[state.ac_base[free], :2] - state.site[m], axis=1)
        a = free[np.argmin(d)]
        state.ac_busy[a] = True
        state.aircraft[m], state.base[m], state.status[m] = a, state.ac_base[a], ASSIGNED
        state.times["t_assigned_s"][m] = t


@system(Phase.SPAWN, after=("spawn_flights",),
        reads={City, CourseKeeping, Fleets, Run, TypeTable, "kinematics.pos", "missions.mission"},
        writes={"Commands", MissionState, EventLog, RunStats})  # fmt: skip
def dispatch_missions(world) -> None:
    """Assign dispatches to aircraft; spawn the ones whose lift-off delay is over; loops at t=0."""
    res = world.resources
    state: MissionState = res[MissionState]
    stats = res[RunStats]
    spec = state.spec
    t = world.clock.t_s
    if world.clock.step == 0 and spec.loops:
        _spawn_loops(world, state)
    new = np.flatnonzero((state.status == PENDING) & (state.t_dispatch <= t)
                         & ~(state.t_dispatch <= t - world.clock.dt_s))  # fmt: skip
    if new.size:
        res[EventLog].add(t, "mission_dispatch", np.full(new.size, -1),
                       pos=np.column_stack([state.site[new], state.site_z[new]]))  # fmt: skip
    _assign(state, t)
    ready = state.times["t_assigned_s"] + spec.liftoff_delay_s <= t + 1e-9
    go = np.flatnonzero((state.status == ASSIGNED) & ready)
    if go.size and spec.departure_separation_m > 0:
        go = _sequence(world, state, go)
    if go.size == 0:
        return
    n = go.size
    o = state.base_xyz[state.base[go]]
    o_z = o[:, 2] + spec.pad_clearance_m
    wp, length, z_c = plan_legs(res[City], spec, o[:, :2], o[:, 2], state.site[go], state.site_z[go])
    dh = np.linalg.norm(state.site[go] - o[:, :2], axis=1)
    state.dist_to_scene_m[go] = dh
    state.nominal_to_scene_s[go] = nominal_leg_s(dh, o_z, z_c, state.site_z[go] + spec.pad_clearance_m,
                                              state.envelope, res[CourseKeeping],
                                              spec.cruise_speed_mps)  # fmt: skip
    leg = state.site[go] - o[:, :2]
    init = _init(res[TypeTable], n, t, state.fleet, state.actype, state.slot, state.priority, state.transponder,
                 np.column_stack([o[:, :2], o_z]), np.zeros((n, 3)),
                 np.arctan2(leg[:, 1], leg[:, 0]), wp, np.full(n, 3, np.int16),
                 np.zeros(n, np.int16), length, spec.cruise_speed_mps)  # fmt: skip
    init.update({"missions.mission": go, "missions.stage": np.full(n, LIFTOFF, np.int8),
                 "missions.z_origin": o[:, 2], "agent.demand_slot": state.aircraft[go],
                 "agent.flight": go})  # fmt: skip
    if state.approach is not None:
        _low_outbound(state, res, init, go, o)
    world.commands.spawn(n, init)
    state.status[go] = AIRBORNE
    state.times["t_liftoff_s"][go] = t
    stats["departures"] = stats.get("departures", 0) + n


def _low_init(init: dict, low: np.ndarray, leg: dict) -> None:
    """Write a low leg's route window and paging columns into ``init`` rows ``low``."""
    init["route.wp"][low] = leg["wp"]
    init["route.n"][low] = leg["nwp"]
    init["route.length"][low] = leg["length"]
    for key in ("ptr", "cnt", "low_from", "low_to", "gate"):
        init.setdefault(f"missions.{key}", np.zeros(len(init["route.n"]), np.int64))
        init[f"missions.{key}"][low] = leg[key]


def _low_outbound(state: MissionState, res, init: dict, go: np.ndarray, o: np.ndarray) -> None:
    """Missions of ``go`` whose scene has a street link fly the low approach."""
    from airspace.missions import approach

    ap = state.approach
    low = np.flatnonzero(ap.scene_node[go] >= 0)
    if low.size == 0:
        return
    m = go[low]
    leg = approach.outbound(ap, res[City], state.spec, state.envelope, res[CourseKeeping], o[low],
                            state.site[m], state.site_z[m], ap.scene_node[m])  # fmt: skip
    _low_init(init, low, leg)
    state.nominal_to_scene_s[m] = leg["nominal"]
    ap.low[m] = True


def _sequence(world, state: MissionState, go: np.ndarray) -> np.ndarray:
    """Departures whose pad is clear: no mission helicopter (flying, or departing earlier in
    this batch) within ``departure_separation_m`` of it. O(departures x mission helicopters)."""
    f = world.fleet
    busy = f.column("kinematics.pos")[f.column("missions.mission")[: f.n] >= 0, :2]
    pads = state.base_xyz[state.base[go], :2]
    r2 = state.spec.departure_separation_m**2
    clear = ((pads[:, None, :] - busy[None, :, :]) ** 2).sum(-1).min(axis=1, initial=np.inf) > r2
    keep = np.zeros(go.size, bool)
    for i in np.flatnonzero(clear):  # departures of this step (a handful), not agents
        prev = pads[keep]
        keep[i] = prev.size == 0 or ((prev - pads[i]) ** 2).sum(axis=1).min() > r2
    return go[keep]


def _spawn_loops(world, state: MissionState) -> None:
    """All loop agents at t = 0, airborne on their loops (one batch per loop spec)."""
    res = world.resources
    city, types, fleets, stats = res[City], res[TypeTable], res[Fleets].specs, res[RunStats]
    lo, hi = city.bounds[0, :2], city.bounds[1, :2]
    for li, (lp, fi) in enumerate(zip(state.spec.loops, state.loop_fleets, strict=True)):  # specs
        n = lp.count
        if n == 0:
            continue
        rng = rng_stream(res[Run].seed, "missions", "loops", li)
        r = rng.uniform(lp.radius_min_m, lp.radius_max_m, n)
        c = rng.uniform(lo + r[:, None], np.maximum(hi - r[:, None], lo + r[:, None] + 1.0))
        phi0 = rng.uniform(0, 2 * np.pi, n)
        sense = np.where(rng.uniform(size=n) < 0.5, 1.0, -1.0)
        z = rng.uniform(lp.alt_min_m, lp.alt_max_m, n)
        ang = phi0[:, None] + sense[:, None] * (2 * np.pi / ROUTE_K) * np.arange(ROUTE_K)
        pts = c[:, None, :] + r[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], axis=2)
        a_xy = pts.reshape(-1, 2)
        b_xy = np.roll(pts, -1, axis=1).reshape(-1, 2)
        top = city.max_height_along(a_xy, b_xy, radius_m=60.0).reshape(n, ROUTE_K).max(axis=1)
        z = np.minimum(np.maximum(z, top + lp.rooftop_clearance_m), city.bounds[1, 2])
        wp = np.zeros((n, ROUTE_K, 4))
        wp[:, :, :2], wp[:, :, 2], wp[:, :, 3] = pts, z[:, None], lp.speed_mps
        chord = pts[:, 1] - pts[:, 0]
        heading = np.arctan2(chord[:, 1], chord[:, 0])
        pos = np.column_stack([0.5 * (pts[:, 0] + pts[:, 1]), z])
        vel = lp.speed_mps * np.column_stack([np.cos(heading), np.sin(heading), np.zeros(n)])
        fleet = fleets[fi]
        ti = types.names.index(fleet.aircraft)
        slot = sum(len(f.shares()) for f in fleets[:fi])
        tx = bool(types.coop_tx[ti] if fleet.transponder is None else fleet.transponder)
        length = np.full(n, float(np.linalg.norm(chord, axis=1).mean()) * ROUTE_K)
        init = _init(types, n, 0.0, fi, ti, slot, int(fleet.priority), tx, pos, vel,
                     heading, wp, np.full(n, ROUTE_K, np.int16), np.ones(n, np.int16), length,
                     lp.speed_mps)  # fmt: skip
        init.update({"missions.loop": state.loop_count + np.arange(n),
                     "missions.stage": np.full(n, LOOP, np.int8),
                     "agent.demand_slot": np.arange(n)})  # fmt: skip
        world.commands.spawn(n, init)
        state.loop_count += n
        stats["departures"] = stats.get("departures", 0) + n


# ---------------------------------------------------------------------------- per step


#: Approach controller gains: position -> velocity [1/s], velocity -> acceleration [1/s].
K_POS_PER_S, K_VEL_PER_S = 0.25, 0.5
APPROACH_RADIUS_M = 600.0  # inside this horizontal distance of its pad a helicopter lands


@system(Phase.DECIDE, after=("run_guidance", "building_guard"),  # its pad approach wins
        reads={"missions.*", "control.acc_ck", "control.v_ref", "kinematics.*", "route.*",
               "envelope.*", "agent.*", CourseKeeping, MissionState, City},
        writes={"control.acc_cmd", "agent.mode"})  # fmt: skip
def approach_and_park(world) -> None:
    """Precision approach and pad hold of managed helicopters.

    The engine's course keeping turns with ``a_y = V k_psi (psi_R - psi)``, which cannot move a
    hovering aircraft sideways, so a hover point it overshoots is never reached. Inside
    ``APPROACH_RADIUS_M`` of the end of their leg (current waypoint past the climb), mission
    helicopters whose horizontal command is still course keeping (the plugin left it alone:
    course mode, or a vertical-only manoeuvre such as a TCAS RA) instead fly a damped position
    loop to the pad, ``v_des = e_hat min(v_cruise, sqrt(2 a_b d), K_POS d)``,
    ``a = K_VEL (v_des - v)`` (``a_b`` the braking of course keeping), rotated into body axes;
    the vertical command is left as it is (course keeping or the plugin's). A plugin's own
    horizontal manoeuvre is never overridden. Landed helicopters (on scene, at the hospital)
    always hold their pad this way and are kept in course mode: guidance cannot move them.
    """
    f = world.fleet
    if f.n == 0:
        return
    stages = f.column("missions.stage")
    a = f.view(Agent)
    ground = (stages == ON_SCENE) | (stages == AT_HOSPITAL)
    rows = np.flatnonzero(f.column("route.managed") & (f.column("missions.mission") >= 0))
    if rows.size == 0:
        return
    k, r, c = f.view(Kinematics), f.view(Route), f.view(Control)
    last = r.wp[rows, r.n[rows].astype(np.int64) - 1]
    e = last[:, :2] - k.pos[rows, :2]
    d = np.hypot(e[:, 0], e[:, 1])
    ck_h = np.all(c.acc_cmd[rows, :2] == c.acc_ck[rows, :2], axis=1)
    near = (r.idx[rows] >= 1) & (d < APPROACH_RADIUS_M) & ck_h
    if world.resources[MissionState].approach is not None:
        # legs with a low part: only from their gate on (the final landing of the leg to the
        # scene, the cruise and landing at the hospital), on the window that ends the leg
        cnt, base = f.column("missions.cnt")[rows], f.column("missions.base")[rows]
        gi = base + r.idx[rows]
        near &= (cnt == 0) | ((base + r.n[rows] >= cnt) & (gi >= f.column("missions.gate")[rows]))
    use = ground[rows] | near
    if world.resources[MissionState].approach is not None:
        # course keeping's command, or the plugin in course mode (the guard may have changed it)
        _street_loop(world, rows[~use & (ck_h | (a.mode[rows] == 0))])
    rows, e, d = rows[use], e[use], d[use]
    if rows.size == 0:
        return
    acc_max = f.column("envelope.accel_max")[rows]
    a_b = world.resources[CourseKeeping].decel_fraction * acc_max
    speed = np.minimum.reduce([r.v_cruise[rows], np.sqrt(2 * a_b * d), K_POS_PER_S * d])
    u = e / np.maximum(d, 1e-9)[:, None]
    aw = K_VEL_PER_S * (u * speed[:, None] - k.vel[rows, :2])
    h = k.heading[rows]
    ch, sh = np.cos(h), np.sin(h)
    c.acc_cmd[rows, 0] = aw[:, 0] * ch + aw[:, 1] * sh
    c.acc_cmd[rows, 1] = -aw[:, 0] * sh + aw[:, 1] * ch
    g = rows[ground[rows]]
    c.acc_cmd[g, 2] = c.acc_ck[g, 2]
    a.mode[g] = 0


#: Gain of the velocity loop that flies the low part of a leg [1/s].
K_STREET_PER_S = 1.0


def _street_loop(world, rows: np.ndarray) -> None:
    """The low part of legs (``missions.approach``) flown by a velocity-vector loop.

    Course keeping's heading law turns a slow helicopter only as it moves along its heading,
    so leaving a hover point or turning at a street node it drifts ahead towards the walls. On
    the low part of a leg, rows whose horizontal command is still course keeping fly
    ``v_des = e_hat v_ref`` (``e_hat`` towards the current waypoint, ``v_ref`` course keeping's
    speed with its slow-downs), ``a = K_STREET (v_des - v)`` in body axes. The command is kept
    only where the building guard's own test (its prediction and rays) finds it clear;
    elsewhere the command the guard left stands.
    """
    from airspace.systems import guard

    f = world.fleet
    r, k, c = f.view(Route), f.view(Kinematics), f.view(Control)
    gi = f.column("missions.base")[rows] + r.idx[rows]
    low = ((f.column("missions.cnt")[rows] > 0) & (gi >= f.column("missions.low_from")[rows])
           & (gi <= f.column("missions.low_to")[rows]))  # fmt: skip
    rows = rows[low]
    if rows.size == 0:
        return
    tgt = r.wp[rows, r.idx[rows].astype(np.int64), :2]
    e = tgt - k.pos[rows, :2]
    d = np.hypot(e[:, 0], e[:, 1])
    u = e / np.maximum(d, 1e-9)[:, None]
    v_des = u * np.minimum(c.v_ref[rows], K_POS_PER_S * 4.0 * d)[:, None]
    aw = K_STREET_PER_S * (v_des - k.vel[rows, :2])
    h = k.heading[rows]
    ch, sh = np.cos(h), np.sin(h)
    cmd = np.column_stack([aw[:, 0] * ch + aw[:, 1] * sh, -aw[:, 0] * sh + aw[:, 1] * ch])
    env = {x: f.column(f"envelope.{x}")[rows] for x in ("accel_max", "accel_box", "v_min",
                                                           "v_max", "turn_rate_max", "radius")}
    cand = guard._clip(cmd[:, None, :], env["accel_max"], env["accel_box"])
    v = np.hypot(k.vel[rows, 0], k.vel[rows, 1])
    horizon = np.clip(v / np.maximum(env["accel_max"], 1e-6) + 1.0, guard.GUARD_HORIZON_MIN_S,
                      guard.GUARD_HORIZON_MAX_S)  # fmt: skip
    paths = guard.predict_paths(k.pos[rows, :2], k.vel[rows, :2], h, cand, horizon,
                                env["v_min"], env["v_max"], env["turn_rate_max"])  # fmt: skip
    city = world.resources[City]
    clear = guard.first_contact(city, paths, k.pos[rows, 2],
                                env["radius"] + guard.GUARD_MARGIN_M)[:, 0] == guard.GUARD_SEGMENTS
    c.acc_cmd[rows[clear], :2] = cand[clear, 0]


def _low_stages(f, r, ro: np.ndarray, low: np.ndarray) -> None:
    """Stages of outbound rows on a leg with a low part, from the global route index."""
    lo = f.column("missions.cnt")[ro] > 0
    if not lo.any():
        return
    rl = ro[lo]
    gi = f.column("missions.base")[rl] + r.idx[rl]
    f.column("missions.stage")[rl] = np.select(
        [gi == 0, gi == 1, gi < f.column("missions.low_from")[rl]],
        [np.where(low[lo], LIFTOFF, CLIMB), CRUISE, DESCENT], APPROACH)


def _park(r, rows: np.ndarray, f=None) -> None:
    """Replace the route of ``rows`` by one hover point: their landing point."""
    land = r.wp[rows, r.n[rows].astype(np.int64) - 1].copy()
    r.wp[rows] = 0.0
    r.wp[rows, 0] = land
    r.n[rows] = 1
    r.idx[rows] = 0
    if f is not None:  # missions.approach: the parked route is not paged
        f.column("missions.cnt")[rows] = 0
        f.column("missions.base")[rows] = 0


def _new_leg(state, world, rows, mission, o_xyz, d_xy, d_z, stage) -> None:
    """Start the next leg of ``rows``: route from the pad they stand on to ``d``."""
    f = world.fleet
    r, a = f.view(Route), f.view(Agent)
    spec = state.spec
    wp, length, _ = plan_legs(world.resources[City], spec, o_xyz[:, :2], o_xyz[:, 2], d_xy, d_z)
    r.wp[rows], r.n[rows], r.idx[rows] = wp, 3, 0
    ap = state.approach
    if ap is not None and stage == TO_HOSPITAL and ap.spec.departure == "streets":
        from airspace.missions import approach

        low = np.flatnonzero(ap.low[mission])  # scenes reached low are left low
        if low.size:
            leg = approach.departure(ap, world.resources[City], spec, o_xyz[low, :2],
                                     o_xyz[low, 2], ap.scene_node[mission[low]],
                                     np.column_stack([d_xy[low], d_z[low]]))  # fmt: skip
            rl = rows[low]
            r.wp[rl], r.n[rl] = leg["wp"], leg["nwp"]
            length = length.copy()
            length[low] = leg["length"]
            for key in ("ptr", "cnt", "low_from", "low_to", "gate"):
                f.column(f"missions.{key}")[rl] = leg[key]
            f.column("missions.base")[rl] = 0
            stage = np.full(rows.size, stage, np.int8)
            stage[low] = CLIMBOUT
    r.length[rows] += length
    f.column("missions.stage")[rows] = stage
    f.column("missions.z_origin")[rows] = o_xyz[:, 2]
    f.column("missions.avoid_mark")[rows] = a.t_avoid[rows]


@system(Phase.INTEGRATE, after=("update_phase",),
        reads={"kinematics.*", "agent.*", "route.*", "missions.*", City,
               *traffic.END_FLIGHT_READS},
        writes={"route.*", "agent.phase", "agent.arrived", "missions.*", MissionState, EventLog,
                *traffic.END_FLIGHT_WRITES})  # fmt: skip
def mission_step(world) -> None:
    """Stage of every managed row; leg ends, ground timers and the next legs; loop wrap-around."""
    state: MissionState = world.resources[MissionState]
    events = world.resources[EventLog]
    f = world.fleet
    if f.n == 0:
        return
    spec = state.spec
    t = world.clock.t_s + world.clock.dt_s  # the state now held is that of t + dt
    k, r, a = f.view(Kinematics), f.view(Route), f.view(Agent)
    mis = f.column("missions.mission")
    stages = f.column("missions.stage")
    until = f.column("missions.t_until")
    rows = np.flatnonzero(mis >= 0)
    if rows.size:
        m = mis[rows]
        state.eid[m] = f.eid[rows]
        s = stages[rows]
        # collided: the engine removes them; the mission is lost, its aircraft stays busy
        lost = a.collided[rows]
        if lost.any():
            state.status[m[lost]] = LOST
            state.times["t_end_s"][m[lost]] = t
            rl = rows[lost]
            state.avoid_s[m[lost]] += a.t_avoid[rl] - f.column("missions.avoid_mark")[rl]
        ok = ~lost
        outbound, to_hosp = s <= DESCENT, s == TO_HOSPITAL
        if state.approach is not None:
            outbound, to_hosp = outbound | (s == APPROACH), to_hosp | (s == CLIMBOUT)
        out = ok & outbound
        if out.any():  # phases of the outbound leg from the route position
            ro = rows[out]
            idx = r.idx[ro]
            low = k.pos[ro, 2] < f.column("missions.z_origin")[ro] + spec.liftoff_height_m
            stages[ro] = np.where(idx == 0, np.where(low, LIFTOFF, CLIMB),
                              np.where(idx == 1, CRUISE, DESCENT))  # fmt: skip
            if state.approach is not None:
                _low_stages(f, r, ro, low)
        done = ok & r.leg_done[rows]
        landed = rows[done & outbound]
        at_hosp = rows[done & to_hosp]
        home = rows[done & (s == RETURN)]
        for grp, stage, dur, key in ((landed, ON_SCENE, spec.on_scene_s, "t_on_scene_s"),
                                     (at_hosp, AT_HOSPITAL, spec.handover_s, "t_at_hospital_s")):
            if grp.size:
                mm = mis[grp]
                state.times[key][mm] = t
                state.avoid_s[mm] += a.t_avoid[grp] - f.column("missions.avoid_mark")[grp]
                stages[grp] = stage
                until[grp] = t + dur
                _park(r, grp, f if state.approach is not None else None)
                events.add(t, "mission_" + STAGES[stage][3:], f.eid[grp], pos=k.pos[grp])
        # ground timers
        s = stages[rows]
        leave_scene = rows[ok & (s == ON_SCENE) & (until[rows] <= t + 1e-9)]
        if leave_scene.size:
            mm = mis[leave_scene]
            state.times["t_leave_scene_s"][mm] = t
            o = np.column_stack([state.site[mm], state.site_z[mm]])
            h = state.recv_xyz[state.hospital[mm]]
            _new_leg(state, world, leave_scene, mm, o, h[:, :2], h[:, 2], TO_HOSPITAL)
        leave_hosp = rows[ok & (s == AT_HOSPITAL) & (until[rows] <= t + 1e-9)]
        end = [home]
        if leave_hosp.size:
            mm = mis[leave_hosp]
            state.times["t_leave_hospital_s"][mm] = t
            same = np.all(state.recv_xyz[state.hospital[mm]] == state.base_xyz[state.base[mm]], axis=1)
            end.append(leave_hosp[same])
            go = leave_hosp[~same]
            if go.size:
                mg = mis[go]
                b = state.base_xyz[state.base[mg]]
                _new_leg(state, world, go, mg, state.recv_xyz[state.hospital[mg]], b[:, :2], b[:, 2],
                         RETURN)  # fmt: skip
        fin = np.concatenate(end)
        if fin.size:
            mm = mis[fin]
            state.times["t_end_s"][mm] = t
            home_m = mis[home]
            state.avoid_s[home_m] += a.t_avoid[home] - f.column("missions.avoid_mark")[home]
            state.status[mm] = DONE
            state.ac_busy[state.aircraft[mm]] = False
            a.arrived[fin] = True
            events.add(t, "mission_end", f.eid[fin], pos=k.pos[fin])
            traffic.end_flights(world, fin)
        live = rows[ok]
        if state.approach is not None:
            climb = live[stages[live] == CLIMBOUT]  # the climb-out ends after the exit node
            gi = f.column("missions.base")[climb] + r.idx[climb]
            stages[climb[gi > f.column("missions.low_to")[climb]]] = TO_HOSPITAL
            streets.page_windows(state.approach.store, r.wp, r.idx, r.n, f.column("missions.ptr"),
                                 f.column("missions.cnt"), f.column("missions.base"))  # fmt: skip
        a.phase[live] = state.phase_base + stages[live]
    lrows = np.flatnonzero(f.column("missions.loop") >= 0)
    if lrows.size:  # keep the target off the last waypoint: no braking, the loop never ends
        wrap = lrows[r.idx[lrows] >= 3]
        if wrap.size:
            shift = r.idx[wrap].astype(np.int64) - 1
            j = (np.arange(ROUTE_K)[None, :] + shift[:, None]) % ROUTE_K
            r.wp[wrap] = r.wp[wrap[:, None], j]
            r.idx[wrap] = 1
        a.phase[lrows] = state.phase_base + LOOP
