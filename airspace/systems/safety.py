"""Safety monitors on the truth: losses of separation, NMACs, encounters, minimum separation.

These never look at tracks: they measure what really happened. A loss of separation (LOS) is a
pair inside the scenario's separation cylinder (``separation.horizontal_m`` radius,
``separation.vertical_m`` half-height); an NMAC is a pair inside the NMAC cylinder (500 ft /
100 ft by default). An *encounter* is one episode of a pair that is predicted to lose
separation within the look-ahead (straight-line truth prediction) or has lost it; it ends when
neither holds any more.
"""

from __future__ import annotations

import numpy as np

from airspace.components import Agent, Kinematics
from airspace.config.schema import Rates, Separation
from airspace.ecs.schedule import Phase, system
from airspace.kernels import sensing
from airspace.kernels.api import detect_conflicts, in_cylinder, nearest_within, pairs_within
from airspace.systems.resources import EncounterStore, EventLog, Monitor, pair_key

MIN_SEP_RANGE_M = 1000.0  # agent.min_sep counts other agents within this 3-D range


def _isin_sorted(x: np.ndarray, sorted_ref: np.ndarray) -> np.ndarray:
    """``np.isin(x, sorted_ref)`` for a sorted reference, by binary search."""
    if sorted_ref.size == 0:
        return np.zeros(x.size, bool)
    at = np.minimum(np.searchsorted(sorted_ref, x), sorted_ref.size - 1)
    return sorted_ref[at] == x


@system(
    Phase.DETECT,
    reads={"kinematics.pos", Separation},
    writes={"agent.min_sep", EventLog, EncounterStore, Monitor},
)
def monitor_separation(world) -> None:
    """LOS and NMAC start/end events and each agent's minimum separation."""
    f = world.fleet
    t = world.clock.t_s
    sep = world.resources[Separation]
    mon = world.resources[Monitor]
    events = world.resources[EventLog]
    pos = f.view(Kinematics).pos
    if f.n < 2:
        i = j = np.zeros(0, np.int64)
    else:
        # only pairs that can be a LOS or an NMAC (the NMAC cylinder is tested on the same
        # horizontal pairs): vertically within the taller of the two cylinders
        dz = max(sep.vertical_m, sep.nmac_vertical_m)
        i, j = pairs_within(pos, sep.horizontal_m, horizontal=True, vertical_m=dz)
        # nearest neighbour of every agent (3-D) for its minimum separation: O(n)
        _, nn_d = nearest_within(pos, MIN_SEP_RANGE_M, 1)
        min_sep = f.view(Agent).min_sep
        np.minimum(min_sep, nn_d[:, 0], out=min_sep)
    dh, dv = np.empty(i.size), np.empty(i.size)
    sensing.pair_separation(pos, i, j, dh, dv)
    los = in_cylinder(dh, dv, sep.horizontal_m, sep.vertical_m)
    nmac = in_cylinder(dh, dv, sep.nmac_horizontal_m, sep.nmac_vertical_m)
    ea, eb = f.eid[i], f.eid[j]
    lo, hi = np.minimum(ea, eb), np.maximum(ea, eb)
    for kind, mask, attr in (("los", los, "los_keys"), ("nmac", nmac, "nmac_keys")):
        key = pair_key(lo[mask], hi[mask])
        order = np.argsort(key)
        key = key[order]
        old = getattr(mon, attr)
        started = ~_isin_sorted(key, old)
        sel = np.flatnonzero(mask)[order][started]
        name = "los_start" if kind == "los" else "nmac"
        events.add(t, name, lo[sel], hi[sel], d_h=dh[sel], d_v=dv[sel], pos=pos[i[sel]])
        if kind == "los":
            ended = ~_isin_sorted(old, key)
            if ended.any():  # mon.los_a/b are aligned with the sorted old keys
                events.add(t, "los_end", mon.los_a[ended], mon.los_b[ended])
            mon.los_a, mon.los_b = lo[mask][order], hi[mask][order]
        setattr(mon, attr, key)
    world.resources[EncounterStore].touch(t, ea[los], eb[los], dh[los], dv[los], los[los],
                                          nmac[los])  # fmt: skip


@system(Phase.DETECT, after=("monitor_separation",), reads={"kinematics.*", Separation, Rates},
        writes={EncounterStore})  # fmt: skip
def predict_encounters(world) -> None:
    """Open or extend encounters of pairs predicted (truth) to lose separation; close the rest."""
    f = world.fleet
    t = world.clock.t_s
    sep = world.resources[Separation]
    enc = world.resources[EncounterStore]
    if f.n >= 2:
        k = f.view(Kinematics)
        # sized from the previous call's count (a buffer that overflows costs a second sweep);
        # at first four pairs per aircraft (dense traffic predicts about 2.5 in a minute)
        c = detect_conflicts(k.pos, k.vel, sep.horizontal_m, sep.vertical_m, sep.lookahead_s,
                             capacity=enc.capacity_hint or 4 * f.n + 64)  # fmt: skip
        enc.capacity_hint = int(1.25 * c.i.size) + 2 * f.n + 64
        rel = k.pos[c.j] - k.pos[c.i]
        dh, dv = np.hypot(rel[:, 0], rel[:, 1]), np.abs(rel[:, 2])
        inside = in_cylinder(dh, dv, sep.horizontal_m, sep.vertical_m)
        nmac = in_cylinder(dh, dv, sep.nmac_horizontal_m, sep.nmac_vertical_m)
        enc.touch(t, f.eid[c.i], f.eid[c.j], dh, dv, inside, nmac)
    gap = 1.5 * world.resources[Rates].encounter_every_s
    enc.close(enc.t_last < t - gap + 1e-9)


#: Two loss-of-separation episodes of the same pair closer in time than this are one encounter.
ENCOUNTER_GAP_S = 30.0


def episode_encounters(
    start_pair: np.ndarray,
    start_t: np.ndarray,
    end_pair: np.ndarray,
    end_t: np.ndarray,
    gap_s: float = ENCOUNTER_GAP_S,
) -> np.ndarray:
    """Encounter id of every loss-of-separation episode (``los_start`` event).

    An episode is one ``los_start`` of a pair and its ``los_end`` (the k-th end of a pair closes
    its k-th start; a pair still inside at the end of the run has no last end). Episodes of one
    pair whose gap (next start minus previous end) is shorter than ``gap_s`` merge into one
    encounter: a pair that leaves the cylinder for a moment and re-enters is the same encounter
    counted once. Returns ``(k,)`` int64 ids in the order of the inputs, ``0..n_encounters-1``.

    ``start_pair`` and ``end_pair`` are integer pair ids (the same id for the same pair).
    """
    s_pair, s_t = np.asarray(start_pair, np.int64), np.asarray(start_t, float)
    e_pair, e_t = np.asarray(end_pair, np.int64), np.asarray(end_t, float)
    k = s_pair.size
    if k == 0:
        return np.zeros(0, np.int64)
    so = np.lexsort((s_t, s_pair))
    eo = np.lexsort((e_t, e_pair))
    sps, sts = s_pair[so], s_t[so]
    eps, ets = e_pair[eo], e_t[eo]
    first = np.concatenate([[True], sps[1:] != sps[:-1]])
    grp_start = np.maximum.accumulate(np.where(first, np.arange(k), 0))
    rank = np.arange(k) - grp_start  # episode number within the pair
    # the previous episode's end: the (rank - 1)-th end of the same pair
    e_first = np.searchsorted(eps, sps, side="left")
    prev = e_first + rank - 1
    has_prev = (rank > 0) & (prev < eps.size)
    prev_c = np.clip(prev, 0, max(eps.size - 1, 0))
    same = has_prev & (eps[prev_c] == sps) if eps.size else np.zeros(k, bool)
    gap = np.where(same, sts - (ets[prev_c] if eps.size else 0.0), np.inf)
    new = first | (gap >= gap_s)
    ids_sorted = np.cumsum(new) - 1
    out = np.empty(k, np.int64)
    out[so] = ids_sorted
    return out


def count_encounters(ev: dict[str, np.ndarray], gap_s: float = ENCOUNTER_GAP_S) -> dict[str, int]:
    """LoS and NMAC encounters and raw re-entry counts from an events table (numpy columns).

    ``ev`` holds ``kind`` (strings), ``t_s``, ``agent_a``, ``agent_b``. An NMAC encounter is a
    loss-of-separation encounter (see :func:`episode_encounters`) with at least one ``nmac``
    event (the NMAC cylinder lies inside the loss-of-separation cylinder).
    """
    kind = np.asarray(ev["kind"]).astype(str)
    t = np.asarray(ev["t_s"], float)
    a, b = np.asarray(ev["agent_a"], np.int64), np.asarray(ev["agent_b"], np.int64)
    s_m, e_m, n_m = kind == "los_start", kind == "los_end", kind == "nmac"
    pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    sel = s_m | e_m | n_m
    pid = np.full(t.size, -1, np.int64)
    if sel.any():
        _, inv = np.unique(pairs[sel], axis=0, return_inverse=True)
        pid[sel] = inv.ravel()
    enc = episode_encounters(pid[s_m], t[s_m], pid[e_m], t[e_m], gap_s)
    n_enc = int(enc.max()) + 1 if enc.size else 0
    nmac_enc = 0
    if n_m.any() and enc.size:
        # the episode of the same pair that started last at or before the NMAC
        span = float(max(t.max(), 0.0)) + 1.0
        key_s = pid[s_m] * span + t[s_m]
        order = np.argsort(key_s, kind="stable")
        at = np.searchsorted(key_s[order], pid[n_m] * span + t[n_m], side="right") - 1
        ok = at >= 0
        ok[ok] &= pid[s_m][order][at[ok]] == pid[n_m][ok]
        nmac_enc = int(np.unique(enc[order][at[ok]]).size) + int((~ok).sum())
    return {
        "los_encounters": n_enc,
        "nmac_encounters": nmac_enc,
        "los_events": int(s_m.sum()),
        "nmac_events": int(n_m.sum()),
    }
