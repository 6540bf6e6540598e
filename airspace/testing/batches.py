"""Synthetic guidance batches for plugin tests: realistic random ones, and from given states.

* :func:`make_batch` builds a realistic synthetic :class:`~airspace.guidance.GuidanceBatch`
  (helicopters at 50-600 m, 10-70 m/s, random tracks in CSR sorted by owner then eid, some of them
  on collision courses) and its pre-filled :class:`~airspace.guidance.GuidanceOutput`.
* :func:`batch_from_states` builds the batch the engine would hand a plugin for given states
  with perfect surveillance (every aircraft tracks every other, age 0).
* :func:`permute_batch` shuffles batch rows and remaps the CSR tracks consistently.
* :func:`course_keeping` is the engine's course-keeping command (its kernel, the scenario
  schema's default gains) for a single waypoint: what ``acc_ck`` holds in both.
* :class:`BoxCity` is a minimal stand-in for the city's height queries.

The pre-filled command and the conflict predictions are the engine's own (its kernels, the
schema's default gains and separation), so a hand-built batch is what a run would give for the
same states; ``tests/guidance/test_engine_agreement.py`` checks that.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from airspace.guidance import (
    SOURCE_COOPERATIVE,
    SOURCE_VISUAL,
    Col,
    GuidanceBatch,
    GuidanceOutput,
    SeparationContext,
    Tracks,
)

_TRACK_FIELDS = tuple(f.name for f in fields(Tracks))
#: The track fields :func:`_tracks` always builds; any other field (e.g. the conflict predictions
#: the engine's DETECT phase fills) is optional and passed through when given.
_TRACK_CORE = ("ptr", "owner", "eid", "pos", "vel", "age_s", "source", "cooperative", "priority",
               "intent")  # fmt: skip


_INDEX = np.int64(0xFFFFFFFF)  # entity index bits of an eid (tracks are sorted by index)

#: The flight envelope of hand-built batches and of :func:`airspace.testing.simulate`'s aircraft
#: (a light helicopter; box-limited horizontal acceleration): ``accel_max`` [m/s^2], ``v_min``,
#: ``v_max``, ``climb_max``, ``descent_max`` [m/s], ``turn_rate_max`` [rad/s], ``vz_accel_max``
#: [m/s^2].
BENCH_ENVELOPE: dict[str, float] = {
    "accel_max": 3.0,
    "v_min": 0.0,
    "v_max": 75.0,
    "climb_max": 13.0,
    "descent_max": 13.0,
    "turn_rate_max": 0.35,
    "vz_accel_max": 0.5 * 9.80665,
}


def _batch_arrays(batch: GuidanceBatch) -> dict[str, np.ndarray]:
    """Every per-agent input array of ``batch`` (not tracks, not state)."""
    out = {}
    for f in fields(GuidanceBatch):
        if f.name not in ("tracks", "state") and isinstance(
            v := getattr(batch, f.name), np.ndarray
        ):
            out[f.name] = v
    return out


def _replace_batch(batch: GuidanceBatch, **changes: Any) -> GuidanceBatch:
    kwargs = {f.name: getattr(batch, f.name) for f in fields(GuidanceBatch)}
    kwargs.update(changes)
    return GuidanceBatch(**kwargs)


# --------------------------------------------------------------------------------------------
# Synthetic batches
# --------------------------------------------------------------------------------------------


def course_keeping(
    pos: np.ndarray,
    vel: np.ndarray,
    heading_rad: np.ndarray,
    target: np.ndarray,
    v_ref_mps: np.ndarray,
    *,
    accel_max: np.ndarray | float = 3.0,
    climb_max: np.ndarray | float = 13.0,
    descent_max: np.ndarray | float = 13.0,
    gains: Any = None,
) -> np.ndarray:
    """The engine's course-keeping command in body axes, for one waypoint per aircraft.

    The same kernel the engine's CONTROL phase runs (:func:`airspace.kernels.dynamics.
    course_keeping`, Eq. 13 of the paper plus the altitude loop) with a one-waypoint route
    ``[target, v_ref_mps]``, so ``acc_ck`` of a hand-built batch is what a run would pre-fill.

    Parameters
    ----------
    pos, vel : (m, 3) float64
        Position [m] and velocity [m/s].
    heading_rad : (m,) float64
        Body x axis, CCW from +x [rad].
    target : (m, 3) float64
        Waypoint [m]; its z is the altitude to hold.
    v_ref_mps : (m,) float64
        The waypoint's speed [m/s] (lowered near the waypoint so the aircraft can stop there).
    accel_max, climb_max, descent_max : (m,) float64 or float
        Envelope the command respects [m/s^2], [m/s].
    gains : airspace.config.schema.CourseKeeping, optional
        Gains and thresholds; default the scenario schema's ``course_keeping`` defaults.

    Returns
    -------
    (m, 3) float64
        ``(a_x, a_y, a_z)``: along-track ``k_v (V_R - V)``, lateral ``V k_psi wrap(psi_R - psi)``,
        vertical ``k_vz (clip(k_z dz) - v_z)`` [m/s^2].
    """
    from airspace.config.schema import CourseKeeping
    from airspace.kernels import dynamics

    ck = gains if gains is not None else CourseKeeping()
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 3)
    vel = np.ascontiguousarray(vel, dtype=np.float64).reshape(-1, 3)
    m = pos.shape[0]
    wp = np.zeros((m, 2, 4))
    wp[:, 0, :3] = np.asarray(target, dtype=np.float64).reshape(m, 3)
    wp[:, 0, 3] = np.broadcast_to(np.asarray(v_ref_mps, dtype=np.float64), (m,))

    def per_row(x: Any) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (m,)))

    acc = np.empty((m, 3))
    psi_ref, v_ref = np.empty(m), np.empty(m)
    dynamics.course_keeping(
        pos, vel, per_row(heading_rad), wp, np.zeros(m, np.int16), np.ones(m, np.int16),
        per_row(accel_max), per_row(climb_max), per_row(descent_max), ck.k_v_per_s,
        ck.k_psi_per_s, ck.k_z_per_s, ck.k_vz_per_s, ck.decel_fraction, ck.arrive_radius_m,
        acc, psi_ref, v_ref, np.zeros((m, 3)),  # still air
    )  # fmt: skip
    return acc


def _read_only(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.flags.writeable = False


def _state_arrays(state_columns: Mapping[str, Col] | None, m: int) -> dict[str, np.ndarray]:
    state: dict[str, np.ndarray] = {}
    for key, spec in (state_columns or {}).items():
        state[key] = np.full((m, *spec.shape), spec.default, dtype=spec.dtype)
    return state


def _tracks(
    owner: np.ndarray,
    eid: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    age_s: np.ndarray,
    source: np.ndarray,
    cooperative: np.ndarray,
    priority: np.ndarray,
    intent: np.ndarray,
    m: int,
    read_only: bool,
    optional: Mapping[str, np.ndarray] | None = None,
) -> Tracks:
    """Assemble a :class:`Tracks` from entries already sorted by (owner, eid)."""
    extra = {
        k: np.ascontiguousarray(v)
        for k, v in (optional or {}).items()
        if k in _TRACK_FIELDS and k not in _TRACK_CORE
    }
    ptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=m), out=ptr[1:])
    t = Tracks(
        ptr=ptr,
        owner=np.ascontiguousarray(owner, dtype=np.int64),
        eid=np.ascontiguousarray(eid, dtype=np.int64),
        pos=np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 3),
        vel=np.ascontiguousarray(vel, dtype=np.float64).reshape(-1, 3),
        age_s=np.ascontiguousarray(age_s, dtype=np.float64),
        source=np.ascontiguousarray(source, dtype=np.int8),
        cooperative=np.ascontiguousarray(cooperative, dtype=np.bool_),
        priority=np.ascontiguousarray(priority, dtype=np.int8),
        intent=np.ascontiguousarray(intent, dtype=np.int16),
        **extra,
    )
    if read_only:
        _read_only(*_track_arrays(t).values())
    return t


def _track_arrays(t: Tracks) -> dict[str, np.ndarray]:
    """Every array of ``t``: the required ones and the optional ones that are set."""
    return {k: v for k in _TRACK_FIELDS if isinstance(v := getattr(t, k), np.ndarray)}


def predict_conflicts(
    own_pos: np.ndarray,
    own_vel: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    *,
    r_h_m: float | None = None,
    h_half_m: float | None = None,
    lookahead_s: float | None = None,
) -> dict[str, np.ndarray]:
    """Straight-line conflict prediction per track, as the engine's DETECT phase fills it.

    Parameters
    ----------
    own_pos, own_vel : (c, 3) float64
        The owner's state, one row per track entry [m], [m/s].
    pos, vel : (c, 3) float64
        The track's state [m], [m/s].
    r_h_m, h_half_m : float, optional
        Separation cylinder radius and half-height [m]; default the separation defaults
        (:class:`~airspace.guidance.SeparationContext`, what a scenario without a
        ``separation:`` section gives).
    lookahead_s : float, optional
        Look-ahead [s]; default as above.

    Returns
    -------
    dict
        ``conflict`` (c,) bool, ``t_in_s`` (c,) predicted start of the loss of separation (inf if
        none; 0 if lost now), ``t_cpa_s`` (c,) horizontal closest-approach time >= 0 and
        ``d_cpa_h_m`` (c,) horizontal distance then.
    """
    from airspace.kernels.api import conflicts_for_pairs

    sep = SeparationContext()
    c = conflicts_for_pairs(
        own_pos, own_vel, pos, vel,
        sep.horizontal_m if r_h_m is None else r_h_m,
        sep.vertical_m if h_half_m is None else h_half_m,
        sep.lookahead_s if lookahead_s is None else lookahead_s,
    )  # fmt: skip
    return {"conflict": c.conflict, "t_in_s": c.t_in_s, "t_cpa_s": c.t_cpa_s,
            "d_cpa_h_m": c.d_cpa_h_m}  # fmt: skip


def make_batch(
    m: int,
    *,
    rng: np.random.Generator,
    tracks_per_agent: float = 8.0,
    state_columns: Mapping[str, Col] | None = None,
    t_s: float = 100.0,
    dt_s: float = 0.5,
    near_fraction: float = 0.3,
    priority_fraction: float = 0.05,
    cooperative_fraction: float = 0.9,
    read_only: bool = True,
) -> tuple[GuidanceBatch, GuidanceOutput]:
    """Build a realistic synthetic batch of ``m`` helicopters and its pre-filled output.

    Parameters
    ----------
    m : int
        Number of agents (rows), 0 allowed.
    rng : numpy.random.Generator
        The only source of randomness: equal seeds give equal batches.
    tracks_per_agent : float
        Mean number of tracks per agent (Poisson; duplicates and self-tracks are dropped).
    state_columns : mapping of str to Col, optional
        The plugin's ``state_columns``; ``batch.state`` gets one writable array per column,
        shape ``(m, *col.shape)``, filled with ``col.default``.
    t_s, dt_s : float
        Simulation time and time to the next decision [s].
    near_fraction : float
        Fraction of tracks placed on a near-collision course (CPA within 5-40 s, miss < 200 m);
        the others are anywhere within 3 km and 250 m of height.
    priority_fraction : float
        Fraction of agents and of tracks with priority 1 (Doctor-heli).
    cooperative_fraction : float
        Fraction of agents with a working transponder.
    read_only : bool
        Set ``flags.writeable = False`` on every batch and track array (not on ``state``), as
        the engine does.

    Returns
    -------
    batch : GuidanceBatch
        Rows are agents; positions at 50-600 m, horizontal speeds 10-70 m/s, ``acc_ck`` from
        :func:`course_keeping`; tracks in CSR sorted by owner then eid, with mixed sources
        (visual, cooperative, both), ages 0-3 s, some priority flights and some non-zero intents.
        Entity ids are generational (index in the low 32 bits, generation above); tracks of one
        owner are sorted by the other's index (``eid & 0xFFFFFFFF``), as the engine sorts them.
    out : GuidanceOutput
        ``acc_cmd`` pre-filled with ``acc_ck``, ``mode`` and ``intent`` zero.
    """
    if m < 0:
        raise ValueError(f"m must be >= 0, got {m}")
    half = 500.0 * np.sqrt(max(m, 1))  # about one aircraft per km^2
    # Generational entity ids: index in the low 32 bits, generation (0-3) above.
    index = rng.choice(np.arange(1, 20 * m + 100, dtype=np.int64), size=m, replace=False)
    eid = (rng.integers(0, 4, m, dtype=np.int64) << 32) | index
    pos = np.column_stack([rng.uniform(-half, half, (m, 2)), rng.uniform(50.0, 600.0, m)])
    speed = rng.uniform(10.0, 70.0, m)
    heading = rng.uniform(-np.pi, np.pi, m)
    vz = np.clip(rng.normal(0.0, 1.5, m), -6.0, 6.0)
    vel = np.column_stack([speed * np.cos(heading), speed * np.sin(heading), vz])
    psi_ref = heading + rng.normal(0.0, 0.4, m)
    target = pos + np.column_stack(
        [2000.0 * np.cos(psi_ref), 2000.0 * np.sin(psi_ref), rng.normal(0.0, 30.0, m)]
    )
    target[:, 2] = np.clip(target[:, 2], 30.0, 650.0)
    v_ref = np.clip(speed + rng.normal(0.0, 3.0, m), 10.0, 70.0)
    acc_ck = course_keeping(pos, vel, heading, target, v_ref)
    floor = np.where(
        rng.random(m) < 0.3, 0.0, rng.uniform(0.0, 1.0, m) * np.minimum(pos[:, 2], 200.0)
    )
    priority = (rng.random(m) < priority_fraction).astype(np.int8)
    cooperative = rng.random(m) < cooperative_fraction

    # Tracks: Poisson count per owner, other eids from a pool that includes the batch's own eids.
    counts = rng.poisson(tracks_per_agent, m) if m else np.zeros(0, dtype=np.int64)
    owner = np.repeat(np.arange(m, dtype=np.int64), counts)
    other = rng.integers(1, 20 * m + 100, owner.size, dtype=np.int64)  # entity indices
    key = np.unique(owner * np.int64(1 << 32) + other)  # sorted by owner, then index; no dupes
    owner, other = key >> 32, key & _INDEX
    keep = other != index[owner]
    owner, other = owner[keep], other[keep]
    other = other | (rng.integers(0, 4, other.size, dtype=np.int64) << 32)
    c = owner.size
    t_speed = rng.uniform(10.0, 70.0, c)
    t_head = rng.uniform(-np.pi, np.pi, c)
    t_vel = np.column_stack(
        [t_speed * np.cos(t_head), t_speed * np.sin(t_head), np.clip(rng.normal(0, 1.5, c), -6, 6)]
    )
    near = rng.random(c) < near_fraction
    rel_far = np.column_stack([rng.uniform(-3000, 3000, (c, 2)), rng.uniform(-250, 250, c)])
    t_cpa = rng.uniform(5.0, 40.0, c)
    miss = np.column_stack([rng.uniform(-200, 200, (c, 2)), rng.uniform(-60, 60, c)])
    v_rel = t_vel - vel[owner]  # other minus own
    rel_near = -v_rel * t_cpa[:, None] + miss
    t_pos = pos[owner] + np.where(near[:, None], rel_near, rel_far)
    source = rng.choice(
        np.array([SOURCE_VISUAL, SOURCE_COOPERATIVE, SOURCE_VISUAL | SOURCE_COOPERATIVE], np.int8),
        size=c,
        p=[0.2, 0.4, 0.4],
    )
    t_coop = ((source & SOURCE_COOPERATIVE) != 0) | (rng.random(c) < 0.3)
    intent = np.where(rng.random(c) < 0.15, rng.integers(1, 2**15 - 1, c), 0).astype(np.int16)
    tracks = _tracks(
        owner,
        other,
        t_pos,
        t_vel,
        rng.exponential(0.7, c).clip(0.0, 3.0),
        source,
        t_coop,
        (rng.random(c) < priority_fraction).astype(np.int8),
        intent,
        m,
        read_only,
        predict_conflicts(pos[owner], vel[owner], t_pos, t_vel),
    )
    batch = GuidanceBatch(
        t_s=float(t_s),
        dt_s=float(dt_s),
        eid=eid,
        pos=pos,
        vel=vel,
        heading_rad=heading,
        target=target,
        psi_ref_rad=np.arctan2(target[:, 1] - pos[:, 1], target[:, 0] - pos[:, 0]),
        v_ref_mps=v_ref,
        acc_ck=acc_ck,
        accel_max=rng.uniform(2.0, 3.5, m),
        v_min=np.zeros(m),
        v_max=np.full(m, 75.0),
        climb_max=rng.uniform(5.0, 13.0, m),
        descent_max=rng.uniform(4.0, 10.0, m),
        turn_rate_max=rng.uniform(0.2, 0.35, m),
        floor_m=floor,
        priority=priority,
        cooperative=cooperative,
        tracks=tracks,
        state=_state_arrays(state_columns, m),
    )
    if read_only:
        _read_only(*_batch_arrays(batch).values())
    return batch, _fresh_output(batch)


def _fresh_output(batch: GuidanceBatch) -> GuidanceOutput:
    m = batch.eid.shape[0]
    return GuidanceOutput(
        acc_cmd=np.array(batch.acc_ck, dtype=np.float64, copy=True).reshape(m, 3),
        mode=np.zeros(m, dtype=np.int8),
        intent=np.zeros(m, dtype=np.int16),
    )


def permute_batch(
    batch: GuidanceBatch, perm: np.ndarray, *, read_only: bool = True
) -> GuidanceBatch:
    """Reorder batch rows: new row ``i`` is old row ``perm[i]``; tracks and state follow.

    Each row keeps its own track entries, in the same (eid) order; ``ptr`` and ``owner`` are
    rebuilt for the new row order. All arrays are copies.

    Parameters
    ----------
    batch : GuidanceBatch
    perm : (m,) int
        A permutation of ``range(m)``.
    read_only : bool
        Mark the new batch and track arrays read-only.
    """
    perm = np.asarray(perm, dtype=np.int64)
    tr = batch.tracks
    counts = np.diff(tr.ptr)[perm]
    m = perm.size
    new_ptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(counts, out=new_ptr[1:])
    owner = np.repeat(np.arange(m, dtype=np.int64), counts)
    entry = np.repeat(tr.ptr[:-1][perm], counts) + np.arange(new_ptr[-1]) - new_ptr[:-1][owner]
    tracks = _tracks(
        owner,
        tr.eid[entry],
        tr.pos[entry],
        tr.vel[entry],
        tr.age_s[entry],
        tr.source[entry],
        tr.cooperative[entry],
        tr.priority[entry],
        tr.intent[entry],
        m,
        read_only,
        {k: v[entry] for k, v in _track_arrays(tr).items() if k not in _TRACK_CORE},
    )
    arrays = {k: np.array(v[perm], copy=True) for k, v in _batch_arrays(batch).items()}
    if read_only:
        _read_only(*arrays.values())
    state = {k: np.array(v[perm], copy=True) for k, v in batch.state.items()}
    return _replace_batch(batch, tracks=tracks, state=state, **arrays)


def _copy_batch(batch: GuidanceBatch, *, read_only: bool = True) -> GuidanceBatch:
    return permute_batch(batch, np.arange(batch.eid.shape[0]), read_only=read_only)


def _with_time(batch: GuidanceBatch, t_s: float, state: dict[str, np.ndarray]) -> GuidanceBatch:
    """The same inputs at another time, with the given state arrays (not copied)."""
    return _replace_batch(batch, t_s=float(t_s), state=state)


# --------------------------------------------------------------------------------------------
# Batches from given states
# --------------------------------------------------------------------------------------------


def batch_from_states(
    pos: np.ndarray,
    vel: np.ndarray,
    *,
    t_s: float = 0.0,
    dt_s: float = 0.5,
    eid: np.ndarray | None = None,
    heading_rad: np.ndarray | None = None,
    target: np.ndarray | None = None,
    v_ref_mps: np.ndarray | None = None,
    priority: np.ndarray | None = None,
    cooperative: np.ndarray | None = None,
    floor_m: np.ndarray | None = None,
    intent: np.ndarray | None = None,
    source: int = SOURCE_VISUAL | SOURCE_COOPERATIVE,
    state: Mapping[str, np.ndarray] | None = None,
    state_columns: Mapping[str, Col] | None = None,
    envelope: Mapping[str, float] | None = None,
) -> tuple[GuidanceBatch, GuidanceOutput]:
    """A batch where every aircraft tracks every other perfectly (truth, age 0).

    Parameters
    ----------
    pos, vel : (n, 3) float64
        States [m], [m/s].
    eid : (n,) int64, optional
        Entity ids; default ``1..n``.
    heading_rad : (n,) float64, optional
        Default ``atan2(vy, vx)``.
    target : (n, 3) float64, optional
        Waypoints; default 100 km straight ahead at the current altitude.
    v_ref_mps : (n,) float64, optional
        Default: current horizontal speed.
    priority, cooperative, floor_m : (n,) arrays, optional
        Defaults 0, True, 0.
    intent : (n,) int16, optional
        What each aircraft broadcast at its last decision; others see it in ``tracks.intent``.
        Tracks carry it only when the tracked aircraft is cooperative.
    source : int
        ``tracks.source`` of every entry; a non-cooperative aircraft is seen visually only.
    state : mapping, optional
        State arrays to pass (not copied); default from ``state_columns``.
    envelope : mapping, optional
        ``accel_max``, ``v_min``, ``v_max``, ``climb_max``, ``descent_max``, ``turn_rate_max``.

    Returns
    -------
    batch, out : GuidanceBatch, GuidanceOutput
        ``acc_ck`` from :func:`course_keeping`; arrays are not read-only.
    """
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 3)
    n = pos.shape[0]
    eid = np.arange(1, n + 1, dtype=np.int64) if eid is None else np.asarray(eid, np.int64)
    if heading_rad is None:
        heading_rad = np.arctan2(vel[:, 1], vel[:, 0])
    speed = np.hypot(vel[:, 0], vel[:, 1])
    if target is None:
        ahead = np.column_stack([np.cos(heading_rad), np.sin(heading_rad), np.zeros(n)])
        target = pos + 1e5 * ahead
    v_ref = speed if v_ref_mps is None else np.asarray(v_ref_mps, np.float64)
    priority = np.zeros(n, np.int8) if priority is None else np.asarray(priority, np.int8)
    coop = np.ones(n, bool) if cooperative is None else np.asarray(cooperative, bool)
    floor = np.zeros(n) if floor_m is None else np.asarray(floor_m, np.float64)
    intent = np.zeros(n, np.int16) if intent is None else np.asarray(intent, np.int16)
    env = {**BENCH_ENVELOPE, **(envelope or {})}

    order = np.argsort(eid & _INDEX, kind="stable")
    owner = np.repeat(np.arange(n, dtype=np.int64), n)
    other = np.tile(order, n)
    keep = owner != other
    owner, other = owner[keep], other[keep]
    src = np.where(coop[other], source, source & ~SOURCE_COOPERATIVE & 0x7F).astype(np.int8)
    tracks = _tracks(
        owner,
        eid[other],
        pos[other],
        vel[other],
        np.zeros(owner.size),
        src,
        coop[other],
        priority[other],
        np.where(coop[other], intent[other], 0),
        n,
        False,
        predict_conflicts(pos[owner], vel[owner], pos[other], vel[other]),
    )
    batch = GuidanceBatch(
        t_s=float(t_s),
        dt_s=float(dt_s),
        eid=eid,
        pos=pos,
        vel=vel,
        heading_rad=np.asarray(heading_rad, np.float64),
        target=np.asarray(target, np.float64),
        psi_ref_rad=np.arctan2(target[:, 1] - pos[:, 1], target[:, 0] - pos[:, 0]),
        v_ref_mps=v_ref,
        acc_ck=course_keeping(
            pos,
            vel,
            heading_rad,
            target,
            v_ref,
            accel_max=env["accel_max"],
            climb_max=env["climb_max"],
            descent_max=env["descent_max"],
        ),
        accel_max=np.full(n, env["accel_max"]),
        v_min=np.full(n, env["v_min"]),
        v_max=np.full(n, env["v_max"]),
        climb_max=np.full(n, env["climb_max"]),
        descent_max=np.full(n, env["descent_max"]),
        turn_rate_max=np.full(n, env["turn_rate_max"]),
        floor_m=floor,
        priority=priority,
        cooperative=coop,
        tracks=tracks,
        state=dict(state) if state is not None else _state_arrays(state_columns, n),
    )
    return batch, _fresh_output(batch)


class BoxCity:
    """A minimal stand-in for ``airspace.city.City``: box buildings on flat ground at z = 0.

    Implements the two height queries guidance plugins use, ``roof_height`` and
    ``max_height_along``, by sampling (64 points per segment): good enough for tests, not for
    runs.

    Parameters
    ----------
    boxes : (b, 5) float64
        ``x0, y0, x1, y1, height`` of each axis-aligned building [m].
    """

    def __init__(self, boxes: np.ndarray) -> None:
        self.boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)

    def roof_height(self, xy: np.ndarray, radius_m: float = 0.0) -> np.ndarray:
        """Highest rooftop within ``radius_m`` of each point (k, 2) -> (k,) [m]; 0 where none."""
        q = np.asarray(xy, dtype=np.float64).reshape(-1, 1, 2)
        b = self.boxes[None]
        dx = np.maximum(np.maximum(b[..., 0] - q[..., 0], q[..., 0] - b[..., 2]), 0.0)
        dy = np.maximum(np.maximum(b[..., 1] - q[..., 1], q[..., 1] - b[..., 3]), 0.0)
        near = np.hypot(dx, dy) <= radius_m
        return np.where(near, b[..., 4], 0.0).max(axis=1, initial=0.0)

    def max_height_along(
        self, a_xy: np.ndarray, b_xy: np.ndarray, radius_m: float = 0.0
    ) -> np.ndarray:
        """Highest rooftop within ``radius_m`` of each segment (k, 2), (k, 2) -> (k,) [m]."""
        a = np.asarray(a_xy, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b_xy, dtype=np.float64).reshape(-1, 2)
        f = np.linspace(0.0, 1.0, 64)
        pts = a[:, None, :] + (b - a)[:, None, :] * f[None, :, None]  # (k, 64, 2)
        return self.roof_height(pts.reshape(-1, 2), radius_m).reshape(-1, 64).max(axis=1)
