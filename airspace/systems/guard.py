"""The building guard: no guidance command may steer an aircraft into a building.

Guidance plugins know about traffic, not about walls; below the rooftops a law that turns to
gain distance from an intruder can turn into a facade. This system runs in DECIDE after the
plugins (``run_guidance``) and before the envelope (ACT), on every agent of every fleet whose
``building_guard`` is on (the default; ``fleets.N.building_guard: false`` switches it off):

1. **The vertical input first.** Descents are checked where a plugin set its own vertical
   input, and for course keeping's where the aircraft is off its route (more than
   ``radius + GUARD_MARGIN_M + _OFF_ROUTE_M`` from its present leg), away from the terminal
   descent of a free route (a law that pushed an aircraft up and sideways over a building
   hands it back to course keeping, whose descent to its altitude layer would cross that
   roof; on the route, the legs are planned clear of the roofs): the altitude under the held input
   over the horizon (below; the integrator's vertical speed limits, in closed form) along the
   horizontal path of the plugin's command, with five vertical segments per path point (at the
   point and ``radius + GUARD_MARGIN_M`` to the four sides) from the present altitude down to
   that altitude less the same clearance. When one meets a surface, the first clear input of:
   the input with its downward part removed (no downward acceleration), half and full upward
   acceleration replaces it (full upward acceleration when none is clear).
2. Rows that could reach a building horizontally are picked with the 2.5-D height grid: the
   agent is lower than the highest roof within the distance it can fly in the horizon (at
   street level, below ``City.wall_distance.top_m``, every row goes on: the wall-distance field
   of step 4 sorts out their segments for less). Before that rule, a cheaper one per row drops
   the rows whose rays cannot reach a roof at all: every roof within the farthest their
   paths get (:func:`_path_extent`: the speed grows by at most the input's norm) plus the
   rays' reach is below their lowest ray (their paths are clear, so dropping them changes
   nothing); step 1 does the same with its vertical segments.
3. For those rows the plugin's command is flown ahead first (as in 4 below); where its path is
   not clear, the plugin's command and a fixed set of alternatives (course keeping; full
   and no braking combined with the plugin's, half, no and full left/right lateral input) are
   clipped to the envelope and flown ahead for the horizon ``H = clip(V / a_max + 1 s,
   GUARD_HORIZON_MIN_S, GUARD_HORIZON_MAX_S)`` (the time to stop from the present speed, plus a
   second) with the same point-mass model as the dynamics, climbing or descending as the
   vertical input of step 1 makes it where step 1 looked at it (elsewhere, on the route, at
   the present altitude: course keeping's climbs, descents and landings follow the route).
   Before the alternatives, one more chance for course keeping: where the plugin's command is
   course keeping's own (``none``, or a law that is not manoeuvring) and the aircraft is on
   its route (within ``radius + GUARD_MARGIN_M + _OFF_ROUTE_M`` of its present leg), its
   blocked path is flown again with the law re-evaluated along the route
   (:func:`_route_paths`: the engine's course keeping, envelope, integration and waypoint
   switching, in still air, over the whole route of a street flight, not only its window),
   and the command stands where that flight is clear. Held, course keeping's turn toward the
   next leg would circle on past it into the corner's facade: in Helsinki's street traffic
   that flagged about 50 of 2,000 drones at every step, each then ranking 23 alternatives,
   and overrode course keeping where it flies clear (a test runs Helsinki's street traffic
   with the guard and without it: the same tables). Off its route (a law pushed it aside),
   course keeping steers straight at its waypoint, across the blocks, and is checked as held.
4. Each predicted path is cut into ``GUARD_SEGMENTS`` segments and ten rays per segment (the
   centre line and two lines ``radius + GUARD_MARGIN_M`` to either side, each extended by that
   much ahead, from the segment's start altitude to its end altitude, and two whiskers of that
   length across the path at its end; the same five again that clearance lower, for roof
   edges just below the path) go to the city's Embree scene in batched any-hit calls (the
   two parallels first, the other rays only for the segments they leave clear).
   Segments whose midpoint is farther from every wall than the rays reach (the city's
   wall-distance lower bound, at the segment's lower end, decided in one compiled pass), or
   whose strip of rays is so in every piece about a clearance long, are clear without
   tracing, and rays wholly below the lowest point of every building are not
   traced either.
5. The plugin's command is kept when its path is clear. Otherwise an alternative replaces it
   (:func:`_rank`): a blocked alternative whose path keeps at least 0.1 m from every wall by
   the wall-distance bound over its points (the one that keeps farthest, then the latest
   first contact, the fewest segments in contact, the closest), else the clear alternative
   closest to the plugin's command (Euclidean distance of the horizontal inputs), else the
   blocked one whose first contact is latest, then the fewest segments in contact (so an
   aircraft already within its clearance of a wall, where every path is in contact from the
   first segment, takes the one that leaves the wall), then the closest. Keeping off the
   walls comes first on purpose: at hover speed next to a facade, the clear alternative
   closest to the command lets the aircraft creep sideways into the margin step by step (in
   the low-level Doctor-heli study, ranking the clear alternatives first lost the helicopter
   in 6 of the 30 runs with drone traffic; this order, in none). Rays are traced only for the
   alternatives that can decide the ranking (the outcome of tracing all).

The terminal descent of a free route and the approaches of missions are left alone: they
land, on roofs too, on purpose. Rows that do not descend, or are far from every roof the descent
could reach, are skipped (the 2.5-D height grid, as in step 1). Its cost is zero for traffic above the rooftops
(step 1), and a few hundred rays per guarded agent and step below them. How often it
intervened is counted in the run counters (``RunStats["guard_overrides"]`` horizontal,
``RunStats["guard_vertical_overrides"]`` vertical, agent-steps).
"""

from __future__ import annotations

import numpy as np

from airspace.city.city import END_TOL_M, City
from airspace.city.grid import BLOCK
from airspace.components import Agent, Control, Envelope, Kinematics, Route
from airspace.config.schema import CourseKeeping
from airspace.ecs.schedule import Phase, system
from airspace.interop.timed import TimedTraffic, ghosts
from airspace.kernels import guard as _kernel
from airspace.systems import streets
from airspace.systems.resources import Fleets, RunStats
from airspace.systems.streets import StreetTraffic
from airspace.systems.traffic import PHASES

#: Shortest and longest look-ahead of the guard [s].
GUARD_HORIZON_MIN_S = 3.0
GUARD_HORIZON_MAX_S = 12.0
#: Clearance kept from walls beyond the rotor radius [m].
GUARD_MARGIN_M = 1.0
#: Segments per predicted path (rays: five per segment and candidate).
GUARD_SEGMENTS = 8
#: Integration sub-steps per segment of the prediction.
_SUBSTEPS = 2
#: Integration steps per segment of the flight along the route (the law is re-evaluated at
#: each).
_ROUTE_SUBSTEPS = 4
#: Hover speed below which the prediction integrates the velocity vector (as the dynamics).
_V_HOVER = 0.5
#: Descent over the horizon [m] below which the vertical check (step 5) does not look.
_DESCENT_MIN_M = 0.1
#: Distance from the route's leg beyond the clearance [m] at which course keeping's descents
#: are checked (on the route they are planned clear of the roofs).
_OFF_ROUTE_M = 3.0
#: Flight phase id of the terminal descent of a free route.
_PHASE_DESCENT = PHASES.index("descent")
#: Added to the reach of a segment's rays before the wall-distance bound clears it [m] (the
#: ray tracer works in float32).
_FIELD_TOL_M = 0.01


def _candidates(cmd: np.ndarray, ck: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """(m, C, 2) horizontal body-axis inputs: the plugin's first, then the alternatives."""
    m = cmd.shape[0]
    a = amax[:, None]
    axs = [cmd[:, 0:1], np.zeros((m, 1)), -a]
    ays = [cmd[:, 1:2], 0.5 * cmd[:, 1:2], np.zeros((m, 1)), a, -a, 0.5 * a, -0.5 * a]
    grid = [np.stack(np.broadcast_arrays(ax, ay), -1) for ax in axs for ay in ays]
    return np.concatenate([cmd[:, None, :2], ck[:, None, :2], *grid], axis=1)


def _clip(acc: np.ndarray, amax: np.ndarray, box: np.ndarray) -> np.ndarray:
    """The envelope's horizontal acceleration limit (norm or box), (m, C, 2)."""
    a = amax[:, None]
    boxed = np.clip(acc, -a[..., None], a[..., None])
    n = np.linalg.norm(acc, axis=-1)
    normed = acc * np.minimum(1.0, a / np.maximum(n, 1e-12))[..., None]
    return np.where(box[:, None, None], boxed, normed)


def predict_paths(
    pos_xy: np.ndarray,
    vel_xy: np.ndarray,
    heading: np.ndarray,
    acc: np.ndarray,
    horizon_s: np.ndarray,
    v_min: np.ndarray,
    v_max: np.ndarray,
    turn_rate_max: np.ndarray,
    segments: int = GUARD_SEGMENTS,
) -> np.ndarray:
    """Horizontal positions along the path under held body inputs, (m, C, segments + 1, 2).

    The compiled kernel :func:`airspace.kernels.guard.predict_paths`; the numpy
    :func:`predict_paths_reference` is its oracle.
    """
    return _kernel.predict_paths(pos_xy, vel_xy, heading, acc, horizon_s, v_min, v_max,
                                 turn_rate_max, segments, _SUBSTEPS, _V_HOVER)  # fmt: skip


def predict_paths_reference(pos_xy, vel_xy, heading, acc, horizon_s, v_min, v_max, turn_rate_max,
                            segments=GUARD_SEGMENTS) -> np.ndarray:  # fmt: skip
    """:func:`predict_paths` in numpy, the oracle of the compiled kernel.

    Arguments as :func:`predict_paths`. ``acc`` (m, C, 2) is (along-track, lateral-left)
    [m/s^2], clipped to the turn-rate and speed limits as the envelope does; integrated with
    ``_SUBSTEPS`` explicit midpoint steps per segment over ``horizon_s`` (m,). Point 0 is the
    present position.
    """
    m, c = acc.shape[:2]
    dt = (horizon_s / (segments * _SUBSTEPS))[:, None]  # (m, 1)
    p = np.broadcast_to(pos_xy[:, None, :], (m, c, 2)).copy()
    v = np.broadcast_to(vel_xy[:, None, :], (m, c, 2)).copy()
    hd = np.broadcast_to(heading[:, None], (m, c)).copy()
    out = np.empty((m, c, segments + 1, 2))
    out[:, :, 0] = p
    vmin, vmax, wmax = v_min[:, None], v_max[:, None], turn_rate_max[:, None]
    for s in range(segments * _SUBSTEPS):  # time steps, not agents
        spd = np.hypot(v[..., 0], v[..., 1])
        moving = spd > _V_HOVER
        hd = np.where(moving, np.arctan2(v[..., 1], v[..., 0]), hd)
        ax = acc[..., 0]
        # moving: speed and heading (turn rate a_y / V, limited), position on the mid heading
        ay = np.clip(acc[..., 1], -wmax * spd, wmax * spd)
        w = ay / np.maximum(spd, _V_HOVER)
        spd1 = np.clip(spd + ax * dt, np.maximum(vmin, 0.0), vmax)
        hm, h1 = hd + 0.5 * w * dt, hd + w * dt
        step_m = (0.5 * (spd + spd1) * dt)[..., None] * np.stack([np.cos(hm), np.sin(hm)], -1)
        v_m = spd1[..., None] * np.stack([np.cos(h1), np.sin(h1)], -1)
        # hovering: the body-axis command as a vector in the heading's frame
        cos, sin = np.cos(hd), np.sin(hd)
        ayh = acc[..., 1]
        a_w = np.stack([ax * cos - ayh * sin, ax * sin + ayh * cos], -1)
        v_h = v + a_w * dt[..., None]
        sh = np.hypot(v_h[..., 0], v_h[..., 1])
        v_h = v_h * (np.minimum(sh, vmax) / np.maximum(sh, 1e-12))[..., None]
        step_h = 0.5 * (v + v_h) * dt[..., None]
        mv = moving[..., None]
        p = p + np.where(mv, step_m, step_h)
        v = np.where(mv, v_m, v_h)
        if (s + 1) % _SUBSTEPS == 0:
            out[:, :, (s + 1) // _SUBSTEPS] = p
    return out


def first_contact(city, path_xy: np.ndarray, z: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """Index of the first path segment that comes within ``clearance`` of a wall, (m, C).

    See :func:`contacts`, of which this is the first result.
    """
    return contacts(city, path_xy, z, clearance)[0]


def contacts(city, path_xy: np.ndarray, z: np.ndarray, clearance: np.ndarray,
             settle: bool = False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """First contact (as :func:`first_contact`) and number of segments in contact, (m, C) each.

    ``settle``: only whether each path is clear is asked for; where the parallels meet a wall,
    the path's other rays are not traced, and its first contact and count may be later and
    fewer than tracing all would give (the results of clear paths are the same).

    ``segments`` where the whole path is clear. Ten rays per segment: the centre line and two
    parallels ``clearance`` (m,) to either side, each extended by ``clearance`` ahead, and two
    whiskers of that length across the path at the segment's end, at the path's altitude and
    the same five ``clearance`` lower (a roof edge just below the path); two batched any-hit
    calls: the two parallels at the path's altitude, then the other eight rays of the
    segments those leave clear. ``z`` is the altitude, one per row (m,) (level rays) or one
    per path point (m, C, S + 1) (each ray from its segment's start altitude to its end
    altitude, the whiskers at the end altitude). The rays are built by the compiled
    :func:`airspace.kernels.guard.guard_rays_kernel` (:func:`first_contact_reference` builds
    the same ones in numpy and traces all of them).

    Segments far from every wall skip the rays: every point of a segment's five rays lies
    within ``sqrt((L / 2 + clearance)^2 + clearance^2)`` of the segment's midpoint
    (horizontally; ``L`` its length), so where the city's wall-distance bound at the midpoint
    (:attr:`airspace.city.city.City.wall_distance`) is larger than that, no ray can meet a
    building and the segment is clear without tracing. Where it is not, the strip the rays
    cover (``L + clearance`` along the path, ``clearance`` to either side) is cut into pieces
    about ``clearance`` long, and the segment is clear when the bound at every piece's centre
    is larger than the piece's own reach (a street flight a few metres from a facade is
    cleared so). The outcome is the same as tracing every ray.
    """
    m, c, k1, _ = path_xy.shape
    segs = k1 - 1
    zp = _point_heights(z, m, c, k1)
    f = np.ascontiguousarray
    path_xy, clearance = f(path_xy, np.float64), f(clearance, np.float64)
    # each segment's rays run between its end altitudes, and a clearance lower: the lowest
    # reads the field (more walls stand at lower altitudes, so the bound holds for all rays)
    wd = city.wall_distance
    need = np.empty((m, c, segs), np.bool_)
    missing = np.empty((m * c * segs, 3), np.int64)
    n = _kernel.guard_need_kernel(path_xy, zp, clearance, _FIELD_TOL_M, *wd.levels(),
                                  *wd.kernel_args(), need, missing)  # fmt: skip
    wd.build_missing(missing, n)
    first = np.empty(m * c, np.int64)
    touching = np.empty(m * c, np.int64)
    hs = np.zeros(m * c * segs, np.bool_)  # the segments in contact
    k = 10 * int(np.count_nonzero(need))
    o, u, t, seg = np.empty((k, 3)), np.empty((k, 3)), np.empty(k), np.empty(k, np.int64)
    # the rays as the city's ray test prepares them (the same arithmetic), less those that
    # cannot meet anything: wholly under every building (a clearance below a path near the
    # ground), too short, or above every roof; the two parallels first, the other eight only
    # for the segments they leave clear (a segment is in contact when any of its rays is)
    for part in (0, 1):
        nr = _kernel.guard_rays_kernel(path_xy, zp, clearance, need, city.lowest_z_m - 1e-3,
                                       city.top_z_m, END_TOL_M, part, o, u, t, seg)  # fmt: skip
        hit = city.occluded_prepared(o[:nr], u[:nr], t[:nr]) if nr else np.zeros(0, np.bool_)
        _kernel.reduce_contacts(hit, seg[:nr], hs, m * c, segs, first, touching)
        if part == 0:  # (settle: a path in contact is blocked, nothing more to trace on it)
            touched = hs.reshape(need.shape)
            need &= ~(touched.any(-1, keepdims=True) if settle else touched)
    return first.reshape(m, c), touching.reshape(m, c)


def _point_heights(z: np.ndarray, m: int, c: int, k1: int) -> np.ndarray:
    """Altitude at each path point, (m, C, S + 1) float64, from one per row (m,) or per point."""
    z = np.asarray(z, dtype=np.float64)
    if z.ndim == 1:
        z = z[:, None, None]
    return np.ascontiguousarray(np.broadcast_to(z, (m, c, k1)))


def first_contact_reference(city, path_xy: np.ndarray, z: np.ndarray,
                            clearance: np.ndarray) -> np.ndarray:  # fmt: skip
    """:func:`first_contact` with the rays built in numpy (the oracle of its kernel).

    Arguments and result as :func:`first_contact`; every ray is traced.
    """
    m, c, k1, _ = path_xy.shape
    segs = k1 - 1
    a = path_xy[:, :, :-1]
    b = path_xy[:, :, 1:]
    d = b - a
    length = np.hypot(d[..., 0], d[..., 1])
    u = d / np.maximum(length, 1e-9)[..., None]
    still = length < 1e-6
    n = np.stack([-u[..., 1], u[..., 0]], -1)
    cl = clearance[:, None, None, None]
    b_ext = b + u * cl
    # centre line, two parallels, and two whiskers across the path at the segment's end (a
    # parallel that runs inside a building crosses no surface; the whisker to it does)
    starts = np.stack([a, a + n * cl, a - n * cl, b, b], 3)  # (m, C, S, 5, 2)
    ends = np.stack([b_ext, b_ext + n * cl, b_ext - n * cl, b + n * cl, b - n * cl], 3)
    zp = _point_heights(z, m, c, k1)
    za, zb = zp[:, :, :-1, None, None], zp[:, :, 1:, None, None]
    z_start = np.concatenate([np.broadcast_to(za, (m, c, segs, 3, 1)),
                              np.broadcast_to(zb, (m, c, segs, 2, 1))], 3)  # fmt: skip
    z_end = np.broadcast_to(zb, (m, c, segs, 5, 1))
    below = clearance[:, None, None, None, None]  # the same rays, ``clearance`` lower
    a3 = np.stack([np.concatenate([starts, z_start], -1),
                   np.concatenate([starts, z_start - below], -1)], 3).reshape(-1, 3)  # fmt: skip
    b3 = np.stack([np.concatenate([ends, z_end], -1),
                   np.concatenate([ends, z_end - below], -1)], 3).reshape(-1, 3)  # fmt: skip
    hit = np.asarray(city.occluded(a3, b3)).reshape(m, c, segs, 10).any(-1)
    hit &= ~(still & (zp[:, :, 1:] == zp[:, :, :-1]))  # no motion meets nothing new
    first = np.where(hit.any(-1), hit.argmax(-1), segs)
    return first


def _contacts(city, k, e, rows, cands, horizon, clearance, zk):
    """:func:`contacts` of candidate inputs ``cands`` (m, C, 2) of agents ``rows`` whose
    altitudes along the path are ``zk`` (m, 1, S + 1), and the paths."""
    paths = predict_paths(
        k.pos[rows, :2], k.vel[rows, :2], k.heading[rows], cands, horizon,
        e.v_min[rows], e.v_max[rows], e.turn_rate_max[rows],
    )  # fmt: skip
    return (*contacts(city, paths, np.broadcast_to(zk, paths.shape[:3]), clearance), paths)


@system(
    Phase.DECIDE,
    after=("run_guidance",),
    reads={"kinematics.*", "envelope.*", "control.acc_ck", "agent.fleet", "agent.phase",
           "route.managed", "route.wp", "route.idx", "route.n", "street.*", City, Fleets,
           TimedTraffic, CourseKeeping, StreetTraffic},
    writes={"control.acc_cmd", RunStats},
)  # fmt: skip
def building_guard(world) -> None:
    """Replace commands that lead into a building within the horizon (module docstring)."""
    f = world.fleet
    city = world.resources[City]
    if f.n == 0 or city is None or not city.building_count:
        return
    k, e, c, a = f.view(Kinematics), f.view(Envelope), f.view(Control), f.view(Agent)
    specs = world.resources[Fleets].specs
    on_fleet = np.array([getattr(fl, "building_guard", True) for fl in specs])
    guarded = on_fleet[a.fleet.astype(np.int64)] & ~ghosts(world, a.fleet)
    stats = world.resources[RunStats]
    r = f.view(Route)
    sloped = _vertical(city, k, e, c, r, a, guarded, stats)
    _horizontal(world, city, k, e, c, r, guarded, sloped, stats)


def _look_ahead(k, e, rows) -> tuple[np.ndarray, np.ndarray, float]:
    """Horizon ``H = clip(V / a_max + 1 s)`` [s] and clearance (radius + margin) [m] of agents
    ``rows``, and the farthest any of them reaches in its horizon [m]."""
    v = np.hypot(k.vel[rows, 0], k.vel[rows, 1])
    horizon = np.clip(v / np.maximum(e.accel_max[rows], 1e-6) + 1.0, GUARD_HORIZON_MIN_S,
                      GUARD_HORIZON_MAX_S)  # fmt: skip
    clearance = e.radius[rows] + GUARD_MARGIN_M
    return horizon, clearance, float((v * horizon + clearance).max()) + 1.0


def _path_extent(k, e, rows, horizon, acc) -> np.ndarray:
    """(m,) farthest [m] the predicted paths of agents ``rows`` get from where they are in
    ``horizon`` (m,) [s] with inputs of norm at most ``acc`` (m,) [m/s^2]: the speed (raised
    to ``v_min`` at once where it is below) grows by at most ``acc`` per second and stays
    within ``max(V, v_max)``."""
    v = np.hypot(k.vel[rows, 0], k.vel[rows, 1])
    v0 = np.maximum(v, e.v_min[rows])
    return np.minimum(v0 * horizon + 0.5 * acc * horizon**2, np.maximum(v, e.v_max[rows]) * horizon)


def _may_meet_roofs(city, xy, lowest, own_reach, z_rule, reach) -> np.ndarray:
    """(m,) which rows at ``xy`` (m, 2) go on to the rays, in two tests on the 2.5-D grid.

    First, where the row's own reach ``own_reach`` (m,) [m] (the farthest its rays get) is
    shorter than the one reach ``reach`` [m] of all rows, rows with every roof within it below
    their lowest ray ``lowest`` (m,) [m] are dropped: their rays cannot meet a roof, so
    dropping them changes nothing (elsewhere this test would cost more than it saves). Then
    the rule: a row goes on where ``z_rule`` (m,) [m] is below the highest roof within
    ``reach``.
    """
    maybe = np.ones(len(xy), np.bool_)
    short = own_reach < reach
    if short.any():
        maybe[short] = lowest[short] < city.height_grid.max_along(xy[short], xy[short],
                                                                 own_reach[short])  # fmt: skip
    out = np.zeros(len(xy), np.bool_)
    out[maybe] = z_rule[maybe] < city.height_grid.max_along(xy[maybe], xy[maybe], reach)
    return out


def _vertical_input(c, e, rows) -> np.ndarray:
    """The vertical input of agents ``rows`` as the envelope limits it [m/s^2]."""
    return np.clip(c.acc_cmd[rows, 2], -e.vz_accel_max[rows], e.vz_accel_max[rows])


def _route_paths(world, rows: np.ndarray, horizon: np.ndarray) -> np.ndarray:
    """(m, S + 1, 2) the horizontal paths of agents ``rows`` flying their routes under course
    keeping for ``horizon`` (m,) [s] (:func:`airspace.kernels.guard.predict_route_paths_kernel`:
    the engine's law, envelope, integration and waypoint switching, in still air)."""
    f = world.fleet
    k, e, r = f.view(Kinematics), f.view(Envelope), f.view(Route)
    ck = world.resources[CourseKeeping]
    street = world.resources.get(StreetTraffic)
    m = rows.size
    if street is not None and "street.cnt" in f.spec:
        store = street.wp
        ptr, cnt, base = (np.ascontiguousarray(f.column(n)[rows], dtype=np.int64)
                          for n in streets.FIRST_STATE)  # fmt: skip
    else:
        store = np.zeros((1, 4))
        ptr = cnt = base = np.zeros(m, np.int64)
    gains = np.array([ck.k_v_per_s, ck.k_psi_per_s, ck.k_z_per_s, ck.k_vz_per_s,
                      ck.decel_fraction, ck.arrive_radius_m, ck.switch_radius_m, ck.dz_switch_m,
                      ck.arrive_dz_m])  # fmt: skip
    out = np.empty((m, GUARD_SEGMENTS + 1, 2))
    g = np.ascontiguousarray
    _kernel.predict_route_paths_kernel(
        g(k.pos[rows]), g(k.vel[rows]), g(k.heading[rows]), g(r.wp[rows]), g(r.idx[rows]),
        g(r.n[rows]), store, ptr, cnt, base, g(e.accel_max[rows]), g(e.accel_box[rows]),
        g(e.v_min[rows]), g(e.v_max[rows]), g(e.vz_accel_max[rows]), g(e.turn_rate_max[rows]),
        g(e.climb_max[rows]), g(e.descent_max[rows]), gains, g(horizon, dtype=np.float64),
        GUARD_SEGMENTS, _ROUTE_SUBSTEPS, out,
    )  # fmt: skip
    return out


def _horizontal(world, city, k, e, c, r, guarded, sloped, stats) -> None:
    """Steps 2-5 of the module docstring: the horizontal command; the rays of rows ``sloped``
    (n,) climb and descend with the vertical input, the others' are level."""
    rows, horizon, clearance, zk = _horizontal_rows(city, k, e, c, guarded, sloped)
    if rows.size == 0:
        return
    amax = e.accel_max[rows]
    # the plugin's command alone first: the alternatives are flown only for the rows where it
    # is not clear (every path is independent of the others, so the outcome is the same as
    # flying all candidates for all rows)
    cmd = c.acc_cmd[rows]
    own = _clip(cmd[:, None, :2], amax, e.accel_box[rows])
    first, _, _ = _contacts(city, k, e, rows, own, horizon, clearance, zk)
    blocked = first[:, 0] < GUARD_SEGMENTS
    if not blocked.any():
        return
    rows, cmd, amax, horizon, clearance, zk = (
        x[blocked] for x in (rows, cmd, amax, horizon, clearance, zk)
    )
    # course keeping flown along the route (its input re-evaluated on the way, waypoints
    # switched): where the plugin's command is course keeping's own and that flight is clear,
    # the command stands (held, a turn toward the next leg would circle on into a wall)
    own_ck = np.flatnonzero((cmd[:, :2] == c.acc_ck[rows, :2]).all(axis=1))
    if own_ck.size:  # ... on the route: off it, course keeping cuts back across the blocks
        own_ck = own_ck[~_off_route(k, r, rows[own_ck], clearance[own_ck] + _OFF_ROUTE_M)]
    if own_ck.size:
        along = _route_paths(world, rows[own_ck], horizon[own_ck])
        along_first, _ = contacts(city, along[:, None], zk[own_ck], clearance[own_ck])
        stays = np.ones(rows.size, np.bool_)
        stays[own_ck[along_first[:, 0] >= GUARD_SEGMENTS]] = False
        if not stays.any():
            return
        rows, cmd, amax, horizon, clearance, zk = (
            x[stays] for x in (rows, cmd, amax, horizon, clearance, zk)
        )
    cands = _clip(_candidates(cmd, c.acc_ck[rows], amax), amax, e.accel_box[rows])
    dev = np.linalg.norm(cands - cands[:, :1], axis=-1)  # (m, C) from the plugin's (clipped)
    paths = predict_paths(
        k.pos[rows, :2], k.vel[rows, :2], k.heading[rows], cands, horizon,
        e.v_min[rows], e.v_max[rows], e.turn_rate_max[rows],
    )  # fmt: skip
    pick = _rank(city, paths, dev, zk, clearance)
    c.acc_cmd[rows, :2] = cands[np.arange(rows.size), pick]
    stats["guard_overrides"] = stats.get("guard_overrides", 0) + int(rows.size)


def _horizontal_rows(city, k, e, c, guarded, sloped):
    """Step 2: the rows whose horizontal command is flown ahead, with their horizon [s],
    clearance [m] and altitude along the path (m, 1, S + 1) [m]. Compiled
    (:func:`airspace.kernels.guard.horizontal_rows_kernel`); :func:`_horizontal_rows_reference`
    is the numpy oracle."""
    hg = city.height_grid
    return _kernel.horizontal_rows_kernel(
        guarded, sloped, k.pos, k.vel, c.acc_cmd, e.accel_max, e.accel_box, e.v_min, e.v_max,
        e.radius, e.vz_accel_max, e.climb_max, e.descent_max, _roof_max(city), city.ground_z_m,
        city.wall_distance.top_m, hg.heights, hg.block_max, BLOCK, hg.x0, hg.y0, hg.cell_m,
        hg.floor_z, GUARD_HORIZON_MIN_S, GUARD_HORIZON_MAX_S, GUARD_MARGIN_M, GUARD_SEGMENTS,
    )  # fmt: skip


def _roof_max(city) -> float:
    """The highest roof of the city [m]."""
    return float(city.heights_m.max())


def _horizontal_rows_reference(city, k, e, c, guarded, sloped):
    """:func:`_horizontal_rows` in numpy."""
    z = k.pos[:, 2]
    rows = np.flatnonzero(guarded & (z < _roof_max(city)))
    if rows.size == 0:
        return rows, np.zeros(0), np.zeros(0), np.zeros((0, 1, GUARD_SEGMENTS + 1))
    horizon, clearance, reach = _look_ahead(k, e, rows)
    amax = e.accel_max[rows]
    # the altitude along the path under the (checked) vertical input where step 1 checked it:
    # rays climb and descend; level where course keeping flies its route (and lands)
    zk = np.broadcast_to(z[rows, None, None], (rows.size, 1, GUARD_SEGMENTS + 1)).copy()
    sl = np.flatnonzero(sloped[rows])
    if sl.size:
        rs = rows[sl]
        zk[sl] = predict_heights(z[rs], k.vel[rs, 2], _vertical_input(c, e, rs)[:, None],
                                 horizon[sl], e.climb_max[rs], e.descent_max[rs])  # fmt: skip
    # street level: the wall-distance field sorts the segments (no corridor query); above it
    # the rows far from every roof higher than themselves are dropped
    near = z[rows] - city.ground_z_m <= city.wall_distance.top_m
    high = np.flatnonzero(~near)
    if high.size:
        hr = rows[high]
        a = amax[high] * np.where(e.accel_box[hr], np.sqrt(2.0), 1.0)  # the clipped inputs' norm
        ray_reach = _path_extent(k, e, hr, horizon[high], a) + np.sqrt(2.0) * clearance[high] + 1.0
        lowest_ray = zk[high, 0].min(-1) - clearance[high]
        near[high] = _may_meet_roofs(city, k.pos[hr, :2], lowest_ray, ray_reach, z[hr], reach)
    return rows[near], horizon[near], clearance[near], zk[near]


def _far(city, paths: np.ndarray, low: np.ndarray) -> np.ndarray:
    """(m, C) the least wall-distance bound over each path's points after the present one, at
    the altitudes ``low`` (m,), 0 at and below the ground (the ranking's own rule)."""
    z = np.where(low - city.ground_z_m > 0.0, low, np.nan)  # NaN: 0, and no tile built
    return city.wall_distance.lower_bound(paths[:, :, 1:, :], z, build=True).min(-1)


def _rank(city, paths, dev, zk, clearance) -> np.ndarray:
    """The candidate that replaces a blocked command, per row (step 5 of the module docstring).

    ``paths`` (m, C, S + 1, 2) of the candidates, ``dev`` (m, C) their deviation from the
    plugin's command (column 0, blocked), ``zk`` (m, 1, S + 1) the altitudes along the paths,
    ``clearance`` (m,). The ranking is the least of the score

    - ``-1e8 floor(10 far) + 1e6 (1 + S - first) + 1e3 touching + dev`` for a blocked path
      (``far``: :func:`_far` at a clearance below the lowest altitude; ``first`` its first
      contact, ``touching`` its segments in contact),
    - ``dev`` for a clear one,

    ties to the first. So a blocked path whose points all keep at least 0.1 m from the walls
    by the bound wins over every clear one (the one that keeps farthest), a clear one (the
    closest to the command) over the other blocked ones, and among those the latest first
    contact, then the fewest segments in contact. Rays are traced only where they can decide:
    first the paths with ``far >= 0.1`` (where one of them is blocked, it wins), then, for the
    other rows, those that could be a closer clear path than the closest clear one known
    (where one is known, a blocked path cannot win: those are only asked whether they are
    clear, see ``settle`` of :func:`contacts`).
    """
    m, nc = dev.shape
    segs = paths.shape[2] - 1
    low = zk.min(axis=(1, 2)) - clearance
    q = np.floor(10.0 * _far(city, paths, low))
    first = np.full((m, nc), segs)
    touching = np.zeros((m, nc), np.int64)
    traced = np.zeros((m, nc), np.bool_)

    def trace(mask: np.ndarray, settle: bool = False) -> None:
        r, col = np.nonzero(mask)
        if r.size:
            f, t = contacts(city, paths[r, col][:, None], zk[r], clearance[r], settle)
            first[r, col], touching[r, col] = f[:, 0], t[:, 0]
            traced[r, col] = True

    def score() -> np.ndarray:
        blocked = first < segs
        s = np.where(blocked, -1e8 * q + 1e6 * (1 + segs - first) + 1e3 * touching + dev, dev)
        return np.where(traced, s, np.inf)

    off_walls = q >= 1.0
    trace(off_walls)
    won = (off_walls & (first < segs)).any(1)  # a blocked path off the walls: it wins
    # the other rows: clear paths by deviation (the ones off the walls are all clear there);
    # paths not traced yet can win only with a smaller deviation (or an equal one before it)
    s0 = score()
    best = np.where(won, -np.inf, s0.min(1))
    at = np.argmin(s0, axis=1)
    col = np.arange(nc)[None, :]
    can = ~traced & ((dev < best[:, None]) | ((dev == best[:, None]) & (col < at[:, None])))
    # where a clear path is known (a finite best), a blocked one cannot win (its score is
    # above 1e6): whether it is clear is all that matters
    lose = can & np.isfinite(best)[:, None]
    trace(can & ~lose)
    trace(lose, settle=True)
    return np.argmin(score(), axis=1)


def predict_heights(z: np.ndarray, vz: np.ndarray, az: np.ndarray, horizon_s: np.ndarray,
                    climb_max: np.ndarray, descent_max: np.ndarray,
                    segments: int = GUARD_SEGMENTS) -> np.ndarray:  # fmt: skip
    """Altitudes (m, C, segments + 1) under held vertical inputs ``az`` (m, C) [m/s^2].

    The vertical speed is ``clip(vz + az t, -descent_max, climb_max)`` as in the integrator
    (exact: the speed is piecewise linear in time, integrated in closed form per piece).
    """
    t = horizon_s[:, None, None] * np.arange(segments + 1)[None, None, :] / segments
    vz0, a = vz[:, None, None], az[..., None]
    lo, hi = -descent_max[:, None, None], climb_max[:, None, None]
    v0 = np.clip(vz0, lo, hi)
    # time at which the speed reaches its limit (inf when it never does)
    # (a tiny input puts the limit beyond any float: the branches np.where drops overflow)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_lim = np.where(a > 0, (hi - v0) / a, np.where(a < 0, (lo - v0) / a, np.inf))
        t_lim = np.maximum(t_lim, 0.0)
        v_lim = np.where(a > 0, hi, lo)
        t1 = np.minimum(t, t_lim)
        dz = v0 * t1 + 0.5 * a * t1**2 + np.where(t > t_lim, v_lim * (t - t_lim), 0.0)
    return z[:, None, None] + dz


def _vertical(city, k, e, c, r, ag, guarded, stats) -> np.ndarray:
    """Step 1 of the module docstring: a descent onto a roof. Returns the (n,) rows it
    looked at (the plugin's own vertical input, or off the route)."""
    # the plugin's own vertical input, and course keeping's away from the end of a free route
    # (the terminal descent lands on purpose, on a roof where the route ends there; missions
    # fly their own approaches)
    # course keeping's descent is trusted on its route (planned clear of the roofs); off it
    # (pushed aside by a law) it is checked: one compiled pass over the agents
    looked = np.empty(guarded.shape, np.bool_)
    if not _kernel.vertical_rows_kernel(guarded, c.acc_cmd, c.acc_ck, r.managed, ag.phase,
                                        _PHASE_DESCENT, r.wp, r.idx, k.pos, e.radius,
                                        GUARD_MARGIN_M, _OFF_ROUTE_M, looked):  # fmt: skip
        return looked
    rows, horizon, clearance = _descent_rows(city, k, e, c, looked)
    if rows.size == 0:
        return looked
    z0 = k.pos[rows, 2]
    # the horizontal path of the (guarded) horizontal command; the command's own descent first,
    # the alternatives only where it meets a roof: the command's without its downward
    # acceleration, half and full upward acceleration
    path = predict_paths(
        k.pos[rows, :2], k.vel[rows, :2], k.heading[rows], c.acc_cmd[rows, None, :2], horizon,
        e.v_min[rows], e.v_max[rows], e.turn_rate_max[rows],
    )[:, 0]  # fmt: skip
    args = (k.vel[rows, 2], horizon, e.climb_max[rows], e.descent_max[rows])
    cmd = _vertical_input(c, e, rows)
    blocked = ~_descent_clear(city, path, z0, clearance, cmd[:, None], *args)[:, 0]
    if not blocked.any():
        return looked
    b = np.flatnonzero(blocked)
    azmax = e.vz_accel_max[rows[b]]
    az = np.stack([np.maximum(cmd[b], 0.0), 0.5 * azmax, azmax], axis=1)
    ok = _descent_clear(city, path[b], z0[b], clearance[b], az, *(x[b] for x in args))
    # the first clear alternative in that order (the least upward change); none: full climb
    pick = np.where(ok.any(1), ok.argmax(1), az.shape[1] - 1)
    c.acc_cmd[rows[b], 2] = az[np.arange(b.size), pick]
    stats["guard_vertical_overrides"] = stats.get("guard_vertical_overrides", 0) + int(b.size)
    return looked


def _descent_rows(city, k, e, c, looked):
    """Of the rows ``looked`` at, those whose descent could meet a roof, with their horizon
    [s] and clearance [m]. Compiled (:func:`airspace.kernels.guard.descent_rows_kernel`);
    :func:`_descent_rows_reference` is the numpy oracle."""
    hg = city.height_grid
    return _kernel.descent_rows_kernel(
        looked, k.pos, k.vel, c.acc_cmd, e.accel_max, e.v_min, e.v_max, e.radius,
        e.vz_accel_max, e.climb_max, e.descent_max, _DESCENT_MIN_M, hg.heights, hg.block_max,
        BLOCK, hg.x0, hg.y0, hg.cell_m, hg.floor_z, GUARD_HORIZON_MIN_S, GUARD_HORIZON_MAX_S,
        GUARD_MARGIN_M, GUARD_SEGMENTS,
    )  # fmt: skip


def _descent_rows_reference(city, k, e, c, looked):
    """:func:`_descent_rows` in numpy."""
    rows = np.flatnonzero(looked)
    if rows.size == 0:
        return rows, np.zeros(0), np.zeros(0)
    horizon, clearance, reach = _look_ahead(k, e, rows)
    z0 = k.pos[rows, 2]
    zk = predict_heights(z0, k.vel[rows, 2], _vertical_input(c, e, rows)[:, None], horizon,
                         e.climb_max[rows], e.descent_max[rows])[:, 0]  # fmt: skip
    low = zk.min(-1)  # the lowest the aircraft gets
    xy = k.pos[rows, :2]
    sel = low < z0 - _DESCENT_MIN_M
    if sel.any():
        s_ = np.flatnonzero(sel)
        acc = np.hypot(c.acc_cmd[rows[s_], 0], c.acc_cmd[rows[s_], 1])  # as flown: unclipped
        seg_reach = _path_extent(k, e, rows[s_], horizon[s_], acc) + clearance[s_] + 1.0
        bottom = low[s_] - clearance[s_]
        sel[s_] = _may_meet_roofs(city, xy[s_], bottom, seg_reach, bottom, reach)
    return rows[sel], horizon[sel], clearance[sel]


def _off_route(k, r, rows, tol) -> np.ndarray:
    """(m,) whether agents ``rows`` are more than ``tol`` (m,) [m] from their present leg.

    The leg runs from the previous waypoint to the one flown to; on the first leg (no previous
    waypoint in the route's window) an agent counts as on its route. Compiled
    (:func:`airspace.kernels.guard.off_route_kernel`); :func:`_off_route_reference` is the
    numpy oracle.
    """
    out = np.empty(rows.size, np.bool_)
    _kernel.off_route_kernel(r.wp, r.idx, k.pos, np.ascontiguousarray(rows, np.int64),
                             np.ascontiguousarray(tol, np.float64), out)  # fmt: skip
    return out


def _off_route_reference(k, r, rows, tol) -> np.ndarray:
    """:func:`_off_route` in numpy."""
    idx = r.idx[rows].astype(np.int64)
    first = idx < 1
    b = r.wp[rows, idx, :2]
    a = r.wp[rows, np.maximum(idx - 1, 0), :2]
    p = k.pos[rows, :2]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                              1e-12), 0.0, 1.0)  # fmt: skip
    d = np.hypot(*(p - a - t[:, None] * ab).T)
    return ~first & (d > tol)


def _descent_clear(city, path, z0, clearance, az, vz, horizon, climb_max, descent_max):
    """(m, C): whether the descent under each vertical input ``az`` (m, C) meets no surface.

    Five vertical segments per path point (``path`` (m, S + 1, 2)), at the point and
    ``clearance`` east, north, west and south of it, from the present altitude ``z0`` down to
    the point's predicted altitude less ``clearance``; points whose wall-distance bound at that
    lowest altitude exceeds the clearance are clear without tracing.
    """
    zk = predict_heights(z0, vz, az, horizon, climb_max, descent_max)  # (m, C, S + 1)
    m, nc, k1 = zk.shape
    bottom = zk - clearance[:, None, None]
    down = bottom < z0[:, None, None]
    if down.any():  # the five segments lie within the clearance of the point: the field skips
        pts = np.broadcast_to(path[:, None, :, :], (m, nc, k1, 2))[down]
        bound = city.wall_distance.lower_bound(pts[:, None, :], bottom[down])[:, 0]
        far = bound > np.broadcast_to(clearance[:, None, None], down.shape)[down] + _FIELD_TOL_M
        down[down] = ~far
    off = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    a3 = np.empty((m, nc, k1, 5, 3))
    a3[..., :2] = path[:, None, :, None, :] + clearance[:, None, None, None, None] * off
    a3[..., 2] = z0[:, None, None, None]
    b3 = a3.copy()
    b3[..., 2] = bottom[..., None]
    hit = np.zeros((m, nc, k1), np.bool_)
    if down.any():
        hit[down] = np.asarray(city.occluded(a3[down].reshape(-1, 3),
                                             b3[down].reshape(-1, 3))).reshape(-1, 5).any(-1)  # fmt: skip
    return ~hit.any(-1)
