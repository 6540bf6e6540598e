"""Helpers for guidance-plugin authors: synthetic batches, a conformance suite, a tiny simulator.

Everything here is public and stable within ``api_version`` 1:

* :func:`make_batch` builds a realistic synthetic :class:`~airspace.guidance.protocol.GuidanceBatch`
  (helicopters at 50-600 m, 10-70 m/s, random tracks in CSR sorted by owner then eid, some of them
  on collision courses) and its pre-filled :class:`~airspace.guidance.protocol.GuidanceOutput`.
* :func:`check_guidance` is the conformance suite every plugin's tests call (what Gymnasium's
  ``check_env`` is to environments). It validates the class-side contract, then runs batches of
  several sizes and checks output shapes, dtypes, finiteness, mode range, no mutation of inputs, no
  references kept to batch arrays, determinism under a seed (outputs and state) and row-permutation
  equivariance. Every problem found is reported at once in one
  :class:`~airspace.errors.PluginError`. On request (``timing_m``) it also times ``decide``; the
  time goes into the report, and a :class:`GuidanceTimingWarning` is raised only when it exceeds
  a budget the caller gives (``budget_us_per_agent``), never a failure.
* :func:`permute_batch` shuffles batch rows and remaps the CSR tracks consistently.
* :func:`batch_from_states`, :func:`course_keeping` and :func:`simulate` form a tiny closed-loop
  point-mass simulator (perfect cooperative surveillance, every aircraft tracks every other) for
  encounter tests of a plugin. It is a test bench, not the engine: no sensors, no city, a crude
  envelope.

Frames and units follow :mod:`airspace.guidance.protocol`: SI, city frame (x east, y north, z up),
headings counter-clockwise from +x, commands in body axes (along-track, lateral-left, up).
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from pydantic import BaseModel

from airspace.ecs.column import Col
from airspace.errors import PluginError
from airspace.guidance import registry
from airspace.guidance.protocol import (
    SOURCE_COOPERATIVE,
    SOURCE_VISUAL,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    Tracks,
)

__all__ = [
    "BoxCity",
    "CheckReport",
    "GuidanceTimingWarning",
    "Trajectory",
    "batch_from_states",
    "check_guidance",
    "course_keeping",
    "make_batch",
    "permute_batch",
    "predict_conflicts",
    "simulate",
]

_TRACK_FIELDS = tuple(f.name for f in fields(Tracks))
#: The track fields :func:`_tracks` always builds; any other field (e.g. the conflict predictions
#: the engine's DETECT phase fills) is optional and passed through when given.
_TRACK_CORE = ("ptr", "owner", "eid", "pos", "vel", "age_s", "source", "cooperative", "priority",
               "intent")  # fmt: skip


_INDEX = np.int64(0xFFFFFFFF)  # entity index bits of an eid (tracks are sorted by index)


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


class GuidanceTimingWarning(UserWarning):
    """``decide`` took longer per agent than the budget given to :func:`check_guidance`.

    A warning, not a failure: timings on a shared machine vary too much for a pass/fail test
    (speed is measured by the benchmarks in ``tools/``)."""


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
    k_v: float = 0.5,
    k_psi: float = 0.5,
    omega_z: float = 0.25,
) -> np.ndarray:
    """A simple course-keeping law in body axes, a stand-in for the engine's.

    Parameters
    ----------
    pos, vel : (m, 3) float64
        Position [m] and velocity [m/s].
    heading_rad : (m,) float64
        Body x axis, CCW from +x [rad].
    target : (m, 3) float64
        Waypoint [m]; its z is the altitude to hold.
    v_ref_mps : (m,) float64
        Reference horizontal speed [m/s].
    k_v, k_psi : float
        Speed gain [1/s] and course gain [1/s].
    omega_z : float
        Natural frequency of the critically damped altitude-hold loop [rad/s].

    Returns
    -------
    (m, 3) float64
        ``(a_x, a_y, a_z)``: along-track ``k_v (v_ref - V)``, lateral
        ``V k_psi wrap(psi_ref - psi)``,
        vertical ``omega_z^2 (z_t - z) - 2 omega_z v_z`` [m/s^2].
    """
    pos = np.asarray(pos, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    to = np.asarray(target, dtype=np.float64) - pos
    psi_ref = np.arctan2(to[:, 1], to[:, 0])
    dpsi = (psi_ref - heading_rad + np.pi) % (2.0 * np.pi) - np.pi
    acc = np.empty((pos.shape[0], 3))
    acc[:, 0] = k_v * (v_ref_mps - speed)
    acc[:, 1] = speed * k_psi * dpsi
    acc[:, 2] = omega_z**2 * to[:, 2] - 2.0 * omega_z * vel[:, 2]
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
    r_h_m: float = 150.0,
    h_half_m: float = 30.0,
    lookahead_s: float = 60.0,
) -> dict[str, np.ndarray]:
    """Straight-line conflict prediction per track, as the engine's DETECT phase fills it.

    Parameters
    ----------
    own_pos, own_vel : (c, 3) float64
        The owner's state, one row per track entry [m], [m/s].
    pos, vel : (c, 3) float64
        The track's state [m], [m/s].
    r_h_m, h_half_m : float
        Separation cylinder radius and half-height [m].
    lookahead_s : float
        Look-ahead [s].

    Returns
    -------
    dict
        ``conflict`` (c,) bool, ``t_in_s`` (c,) predicted start of the loss of separation (inf if
        none; 0 if lost now), ``t_cpa_s`` (c,) horizontal closest-approach time >= 0 and
        ``d_cpa_h_m`` (c,) horizontal distance then.
    """
    from airspace.kernels.api import conflicts_for_pairs

    c = conflicts_for_pairs(own_pos, own_vel, pos, vel, r_h_m, h_half_m, lookahead_s)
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
# Conformance suite
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CheckReport:
    """What :func:`check_guidance` measured on a plugin that passed."""

    name: str
    sizes: tuple[int, ...]
    us_per_agent: float | None  # decide time per agent at the timing size [us]; None if skipped
    timing_m: int | None


def _params(cls: Any, params: Any) -> BaseModel:
    if params is None:
        return cls.Params()
    if isinstance(params, BaseModel):
        if not isinstance(params, cls.Params):
            raise TypeError(f"params is a {type(params).__name__}, not a {cls.Params.__name__}")
        return params
    return cls.Params.model_validate(dict(params))


def _snapshot(batch: GuidanceBatch) -> dict[str, np.ndarray]:
    snap = {f"batch.{k}": np.array(v, copy=True) for k, v in _batch_arrays(batch).items()}
    snap.update(
        {f"tracks.{k}": np.array(v, copy=True) for k, v in _track_arrays(batch.tracks).items()}
    )
    return snap


def _changed(batch: GuidanceBatch, snap: Mapping[str, np.ndarray]) -> list[str]:
    changed = []
    for key, ref in snap.items():
        obj, attr = key.split(".")
        now = getattr(batch if obj == "batch" else batch.tracks, attr)
        if now.shape != ref.shape or not np.array_equal(now, ref, equal_nan=now.dtype.kind == "f"):
            changed.append(key)
    return changed


def _held_arrays(obj: Any, batch: GuidanceBatch, out: GuidanceOutput) -> list[str]:
    """Attributes of the plugin instance that alias batch, track, state or output arrays."""
    theirs = [(f"batch.{k}", v) for k, v in _batch_arrays(batch).items()]
    theirs += [(f"tracks.{k}", v) for k, v in _track_arrays(batch.tracks).items()]
    theirs += [(f"batch.state[{k!r}]", v) for k, v in batch.state.items()]
    theirs += [(f"out.{f.name}", getattr(out, f.name)) for f in fields(GuidanceOutput)]
    theirs = [(n, a) for n, a in theirs if a.size]
    found = []
    attrs = getattr(obj, "__dict__", {})
    for attr, value in attrs.items():
        if isinstance(value, Mapping):
            items = list(value.values())
        elif isinstance(value, list | tuple):
            items = list(value)
        else:
            items = [value]
        for v in items:
            if isinstance(v, GuidanceBatch | GuidanceOutput | Tracks):
                found.append(f"self.{attr} keeps a {type(v).__name__}")
            elif isinstance(v, np.ndarray) and v.size:
                hits = [n for n, a in theirs if np.shares_memory(v, a)]
                if hits:
                    found.append(f"self.{attr} shares memory with {', '.join(hits)}")
    return found


def _output_problems(cls: Any, out: GuidanceOutput, batch: GuidanceBatch, m: int) -> list[str]:
    p: list[str] = []
    checks = (("acc_cmd", np.float64, (m, 3)), ("mode", np.int8, (m,)), ("intent", np.int16, (m,)))
    for attr, dtype, shape in checks:
        a = getattr(out, attr)
        if not isinstance(a, np.ndarray) or a.dtype != dtype or a.shape != shape:
            got = f"{a.dtype}{a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
            p.append(f"out.{attr} must stay a {np.dtype(dtype)}{shape} array, is {got}")
    if out.acc_cmd.shape == (m, 3) and not np.isfinite(out.acc_cmd).all():
        bad = np.flatnonzero(~np.isfinite(out.acc_cmd).all(axis=1))
        p.append(f"out.acc_cmd is not finite in {bad.size} rows (first eids {batch.eid[bad[:5]]})")
    if out.mode.shape == (m,) and m and not ((out.mode >= 0) & (out.mode < len(cls.modes))).all():
        bad = np.unique(out.mode[(out.mode < 0) | (out.mode >= len(cls.modes))])
        p.append(f"out.mode has values {bad[:5]} outside 0..{len(cls.modes) - 1} (len(modes))")
    for key, spec in cls.state_columns.items():
        a = batch.state.get(key)
        shape = (m, *spec.shape)
        if not isinstance(a, np.ndarray) or a.dtype != spec.dtype or a.shape != shape:
            p.append(
                f"batch.state[{key!r}] must be written in place (a {spec.dtype}{shape} array); "
                "it was replaced or reshaped"
            )
    return p


def _compare(
    a: tuple[GuidanceOutput, Mapping[str, np.ndarray]],
    b: tuple[GuidanceOutput, Mapping[str, np.ndarray]],
    perm: np.ndarray | None = None,
) -> list[str]:
    """Names of outputs and state columns where b differs from a (a[perm] if perm is given)."""
    diffs = []
    pairs = [(f"out.{f.name}", getattr(a[0], f.name), getattr(b[0], f.name)) for f in fields(a[0])]
    pairs += [(f"batch.state[{k!r}]", a[1][k], b[1].get(k)) for k in a[1]]
    for label, x, y in pairs:
        if perm is not None:
            x = x[perm]
        if y is None or x.shape != y.shape:
            diffs.append(label)
        elif x.dtype.kind == "f":
            if not np.allclose(x, y, rtol=1e-9, atol=1e-9, equal_nan=True):
                diffs.append(label)
        elif not np.array_equal(x, y):
            diffs.append(label)
    return diffs


def _ctx(name: str, seed: int, dt_s: float, city: Any = None) -> PluginContext:
    return PluginContext(
        rng=np.random.default_rng(seed),
        city=city,
        log=logging.getLogger(f"airspace.testing.{name}"),
        dt_s=dt_s,
    )


def check_guidance(
    cls: Any,
    params: BaseModel | Mapping[str, Any] | None = None,
    *,
    sizes: Sequence[int] = (0, 1, 1000),
    seed: int = 0,
    steps: int = 3,
    timing_m: int | None = None,
    budget_us_per_agent: float | None = None,
    city: Any = None,
) -> CheckReport:
    """Run the guidance-plugin conformance suite on ``cls``.

    Checks, all reported together in one :class:`~airspace.errors.PluginError`:

    1. the class-side contract (name, ``api_version``, one-line summary, frozen and
       extra-forbidding ``Params``, ``state_columns`` of ``Col``, ``modes`` starting with
       ``"course"``, ``decide(self, batch, out)``, a ``(params, ctx)`` constructor); if this fails
       nothing is run;
    2. for each size in ``sizes``, ``steps`` consecutive decisions on a :func:`make_batch`
       batch (state carried over, time advancing by ``dt_s``), checking that ``decide`` does not
       raise, returns None, keeps output shapes and dtypes, writes finite commands and modes in
       ``range(len(modes))``, writes state in place, leaves every input array unchanged (they
       are read-only, and copies are compared too) and keeps no reference to batch or output
       arrays on the instance;
    3. determinism: a second instance with the same ``ctx.rng`` seed, given equal inputs, gives
       equal outputs and state at every step;
    4. row-permutation equivariance: a third instance given the rows shuffled (tracks remapped
       consistently) gives the same outputs and state, shuffled the same way.

    Finally, if ``timing_m`` is given, it times ``decide`` at ``m = timing_m`` (best of three
    calls) and returns the microseconds per agent in the report; if ``budget_us_per_agent`` is
    given too and the time exceeds it, it warns with a :class:`GuidanceTimingWarning` (never a
    failure). A plugin with ``uses_tracks = False`` gets batches with empty tracks, as the
    engine gives it.

    Parameters
    ----------
    cls : type
        The plugin class (what the ``airspace.guidance`` entry point resolves to).
    params : BaseModel or mapping, optional
        Plugin parameters; default ``cls.Params()``.
    sizes : sequence of int
        Batch sizes to run.
    seed : int
        Seed for the synthetic batches and the plugin's ``ctx.rng``.
    steps : int
        Consecutive decisions per size (exercises per-agent state).
    timing_m : int or None
        Batch size at which to time ``decide``; None (the default) skips timing.
    budget_us_per_agent : float or None
        The plugin's time budget per agent and decision [us]; warn when ``decide`` is slower.
        None: no warning (the time is still in the report). For scale: with ``worlds/city.yaml``
        at 2,000 aircraft a whole engine step (every system, 10 Hz dynamics) costs about 5 us
        per aircraft on the 2-core development machine (9.4x real time), so a plugin that
        decides every step at 5 us per agent roughly doubles the run time.
    city : object, optional
        ``ctx.city`` for the plugin instances (e.g. a :class:`BoxCity`); default None, as
        in a run without a city.

    Returns
    -------
    CheckReport

    Raises
    ------
    airspace.errors.PluginError
        Listing every problem found.
    """
    name = getattr(cls, "name", None) or getattr(cls, "__name__", repr(cls))
    if not isinstance(name, str):
        name = repr(name)

    def fail(problems: list[str]) -> PluginError:
        return PluginError(name, "fails the conformance suite:\n  - " + "\n  - ".join(problems))

    problems = registry.class_problems(cls)
    if problems:
        raise fail(problems)
    try:
        p = _params(cls, params)
    except Exception as exc:  # pydantic or the plugin's own validators: report, do not crash
        raise fail([f"cannot build Params: {exc}"]) from exc

    for m in sizes:
        found = _check_size(cls, p, m, seed, steps, name, city)
        problems += [f"m={m}: {msg}" for msg in dict.fromkeys(found)]  # dedupe, keep order
    if problems:
        raise fail(problems)

    us = None
    if timing_m:
        us = _time_per_agent(cls, p, timing_m, seed, name, city)
        if us is not None and budget_us_per_agent is not None and us > budget_us_per_agent:
            warnings.warn(
                f"plugin {name!r}: decide takes {us:.2f} us per agent at m={timing_m} "
                f"({us * timing_m / 1e3:.1f} ms per call), over the budget of "
                f"{budget_us_per_agent:g} us per agent",
                GuidanceTimingWarning,
                stacklevel=2,
            )
    return CheckReport(name, tuple(sizes), us, timing_m)


def _make(cls: Any, p: BaseModel, seed: int, dt_s: float, name: str, city: Any = None) -> Any:
    return cls(p, _ctx(name, seed, dt_s, city))


def _check_size(
    cls: Any, p: BaseModel, m: int, seed: int, steps: int, name: str, city: Any = None
) -> list[str]:
    problems: list[str] = []
    rng = np.random.default_rng([seed, m])
    per_agent = 8.0 if getattr(cls, "uses_tracks", True) else 0.0
    base, _ = make_batch(m, rng=rng, tracks_per_agent=per_agent, state_columns=cls.state_columns)
    perm = rng.permutation(m)
    runs: dict[str, list[tuple[GuidanceOutput, dict[str, np.ndarray]]]] = {}
    for label, rows in (("A", None), ("B", None), ("P", perm)):
        try:
            inst = _make(cls, p, seed, base.dt_s, name, city)
        except Exception as exc:  # the plugin's constructor can raise anything
            return [f"constructing the plugin raised {exc!r}"]
        b0 = _copy_batch(base) if rows is None else permute_batch(base, rows)
        state = dict(b0.state)
        results = []
        for k in range(steps):
            batch = _with_time(b0, base.t_s + k * base.dt_s, state)
            out = _fresh_output(batch)
            snap = _snapshot(batch)
            state_ids = {key: id(v) for key, v in state.items()}
            try:
                ret = inst.decide(batch, out)
            except ValueError as exc:
                hint = (
                    ": it writes into a read-only batch array; write only into out.* and "
                    "batch.state[...] in place"
                    if "read-only" in str(exc)
                    else ""
                )
                return [*problems, f"decide raised {exc!r} at step {k}{hint}"]
            except Exception as exc:  # a plugin can raise anything: report it as a problem
                return [*problems, f"decide raised {exc!r} at step {k}"]
            if label == "A":
                if ret is not None:
                    problems.append(f"decide must return None, returned {type(ret).__name__}")
                if changed := _changed(batch, snap):
                    problems.append(
                        f"decide modified its inputs {', '.join(changed)}; batch is "
                        "read-only: write only into out.* and batch.state[...]"
                    )
                problems += _output_problems(cls, out, batch, m)
                if any(id(batch.state.get(key)) != i for key, i in state_ids.items()):
                    problems.append("decide rebound batch.state entries; write them in place")
                if held := _held_arrays(inst, batch, out):
                    problems.append(
                        "the instance keeps references to batch/output arrays after decide "
                        f"(the engine reuses them): {'; '.join(held)}"
                    )
            state = dict(batch.state)  # carried to the next step, as the engine does
            results.append((out, {key: np.array(v, copy=True) for key, v in state.items()}))
        runs[label] = results
    for k in range(steps):
        if diff := _compare(runs["A"][k], runs["B"][k]):
            problems.append(
                f"not deterministic: two instances with equal ctx.rng seeds and equal inputs "
                f"differ in {', '.join(diff)} at step {k} (take randomness only from ctx.rng; "
                "no global state, clocks or I/O)"
            )
            break
    for k in range(steps):
        if diff := _compare(runs["A"][k], runs["P"][k], perm):
            problems.append(
                f"not row-permutation equivariant: shuffling the batch rows changed "
                f"{', '.join(diff)} at step {k} beyond the shuffle (outputs must not depend on "
                "row order; use eid for tie-breaks)"
            )
            break
    return problems


def _time_per_agent(
    cls: Any, p: BaseModel, m: int, seed: int, name: str, city: Any = None
) -> float | None:
    per_agent = 8.0 if getattr(cls, "uses_tracks", True) else 0.0
    rng = np.random.default_rng([seed, m, 1])
    batch, _ = make_batch(m, rng=rng, tracks_per_agent=per_agent, state_columns=cls.state_columns)
    inst = _make(cls, p, seed, batch.dt_s, name, city)
    best = np.inf
    for _ in range(3):
        out = _fresh_output(batch)
        t0 = time.perf_counter()
        inst.decide(batch, out)
        best = min(best, time.perf_counter() - t0)
    return best / m * 1e6 if m else None


# --------------------------------------------------------------------------------------------
# A tiny closed-loop simulator for encounter tests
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
    env = {
        "accel_max": 3.0,
        "v_min": 0.0,
        "v_max": 75.0,
        "climb_max": 13.0,
        "descent_max": 13.0,
        "turn_rate_max": 0.35,
    }
    env.update(envelope or {})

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
        acc_ck=course_keeping(pos, vel, heading_rad, target, v_ref),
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


@dataclass(frozen=True, slots=True)
class Trajectory:
    """What :func:`simulate` recorded, one row per decision step k (before integrating it)."""

    t_s: np.ndarray  # (k,) [s]
    pos: np.ndarray  # (k, n, 3) [m]
    vel: np.ndarray  # (k, n, 3) [m/s]
    acc_cmd: np.ndarray  # (k, n, 3) body-axis command the plugin wrote [m/s^2]
    mode: np.ndarray  # (k, n) int8
    intent: np.ndarray  # (k, n) int16
    state: dict[str, np.ndarray]  # (k, n, ...) plugin state after each decision


def simulate(
    cls: Any,
    params: BaseModel | Mapping[str, Any] | None = None,
    *,
    pos: np.ndarray,
    vel: np.ndarray,
    duration_s: float,
    dt_s: float = 0.5,
    seed: int = 0,
    az_max_mps2: float = 0.5 * 9.80665,
    steered: np.ndarray | None = None,
    unsteered_acc: Any = None,
    city: Any = None,
    **batch_kwargs: Any,
) -> Trajectory:
    """Fly ``n`` point-mass aircraft, all steered by one instance of ``cls``, in closed loop.

    Every step: build :func:`batch_from_states` (perfect tracks, intents from the previous
    step), call ``decide``, clip the body-axis command (``|a_x|, |a_y| <= accel_max``,
    ``|a_z| <= az_max_mps2``), integrate with semi-implicit Euler, then clip the horizontal speed to
    ``[v_min, v_max]`` and the vertical speed to ``[-descent_max, climb_max]``. The heading
    follows the velocity (kept through hover).

    Parameters
    ----------
    cls : type
        Plugin class.
    params : BaseModel or mapping, optional
    pos, vel : (n, 3) float64
        Initial states [m], [m/s].
    duration_s, dt_s : float
        Simulated time and step [s].
    seed : int
        ``ctx.rng`` seed.
    az_max_mps2 : float
        Vertical acceleration limit of the crude envelope [m/s^2].
    steered : (n,) bool, optional
        Rows the plugin steers (default all). The plugin sees only those rows (tracking all n
        aircraft); the others are unequipped: they broadcast no intent and fly
        ``unsteered_acc``.
    unsteered_acc : callable, optional
        ``f(t_s, pos, vel) -> (n, 3)`` body-axis command for the unsteered rows (only those rows
        are used); default zero: constant velocity.
    city : object, optional
        ``ctx.city`` for the plugin, e.g. a :class:`BoxCity`. It does not collide: check the
        trajectory against it yourself.
    **batch_kwargs
        Passed to :func:`batch_from_states` every step (eid, target, priority, floor_m, ...);
        ``target`` defaults to 100 km straight ahead at the initial altitude, fixed.

    Returns
    -------
    Trajectory
    """
    p = _params(cls, params)
    pos = np.array(pos, dtype=np.float64).reshape(-1, 3)
    vel = np.array(vel, dtype=np.float64).reshape(-1, 3)
    n = pos.shape[0]
    inst = cls(p, _ctx(getattr(cls, "name", "plugin"), seed, dt_s, city))
    state = _state_arrays(cls.state_columns, n)
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    intent = np.zeros(n, np.int16)
    rec: dict[str, list] = {k: [] for k in ("t", "pos", "vel", "acc", "mode", "intent")}
    rec_state: dict[str, list] = {k: [] for k in state}
    env = batch_kwargs.pop("envelope", None)
    if batch_kwargs.get("target") is None:  # hold the initial course and altitude
        ahead = np.column_stack([np.cos(heading), np.sin(heading), np.zeros(n)])
        batch_kwargs["target"] = pos + 1e5 * ahead
    n_steps = round(duration_s / dt_s)
    for k in range(n_steps):
        t = k * dt_s
        batch, out = batch_from_states(
            pos, vel, t_s=t, dt_s=dt_s, heading_rad=heading, intent=intent, state=state,
            envelope=env, **batch_kwargs,
        )  # fmt: skip
        if steered is None:
            inst.decide(batch, out)
            state = dict(batch.state)
            intent = out.intent.copy()
            a = out.acc_cmd.copy()
            mode = out.mode.copy()
        else:
            rows = np.flatnonzero(steered)
            sub = permute_batch(batch, rows, read_only=False)
            sub = _with_time(sub, t, {k: v[rows] for k, v in state.items()})
            sub_out = _fresh_output(sub)
            inst.decide(sub, sub_out)
            for key, v in sub.state.items():
                state[key][rows] = v
            if unsteered_acc is None:
                a = np.zeros((n, 3))
            else:
                a = np.array(unsteered_acc(t, pos, vel), dtype=np.float64).reshape(n, 3)
            a[rows] = sub_out.acc_cmd
            intent = np.zeros(n, np.int16)
            intent[rows] = sub_out.intent
            mode = np.zeros(n, np.int8)
            mode[rows] = sub_out.mode
        for key in rec_state:
            rec_state[key].append(state[key].copy())
        amax = batch.accel_max
        a[:, 0] = np.clip(a[:, 0], -amax, amax)
        a[:, 1] = np.clip(a[:, 1], -amax, amax)
        a[:, 2] = np.clip(a[:, 2], -az_max_mps2, az_max_mps2)
        for key, val in (("t", t), ("pos", pos.copy()), ("vel", vel.copy()), ("acc", a),
                         ("mode", mode), ("intent", intent)):  # fmt: skip
            rec[key].append(val)
        c, s = np.cos(heading), np.sin(heading)
        acc_world = np.column_stack([a[:, 0] * c - a[:, 1] * s, a[:, 0] * s + a[:, 1] * c, a[:, 2]])
        vel = vel + acc_world * dt_s
        speed = np.hypot(vel[:, 0], vel[:, 1])
        lim = np.clip(speed, batch.v_min, batch.v_max)
        scale = np.divide(lim, speed, out=np.ones(n), where=speed > 1e-9)
        vel[:, :2] *= scale[:, None]
        vel[:, 2] = np.clip(vel[:, 2], -batch.descent_max, batch.climb_max)
        pos = pos + vel * dt_s
        moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.1
        heading = np.where(moving, np.arctan2(vel[:, 1], vel[:, 0]), heading)
    return Trajectory(
        t_s=np.asarray(rec["t"]),
        pos=np.asarray(rec["pos"]).reshape(n_steps, n, 3),
        vel=np.asarray(rec["vel"]).reshape(n_steps, n, 3),
        acc_cmd=np.asarray(rec["acc"]).reshape(n_steps, n, 3),
        mode=np.asarray(rec["mode"]).reshape(n_steps, n),
        intent=np.asarray(rec["intent"]).reshape(n_steps, n),
        state={k: np.asarray(v) for k, v in rec_state.items()},
    )
