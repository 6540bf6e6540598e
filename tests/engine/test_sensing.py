"""Sensing kernels against brute-force references: k-nearest candidates, track merging, track
conflicts; and the sensor rules in a run (walls block vision, transponders are heard)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from airspace import runner
from airspace.config import schema
from airspace.kernels import cpa, sensing
from airspace.kernels.api import conflicts_for_pairs


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 120), k=st.integers(1, 12),
       r=st.floats(50.0, 3000.0), cell=st.floats(20.0, 800.0))  # fmt: skip
def test_knn_within_equals_brute_force(seed, n, k, r, cell):
    rng = np.random.default_rng(seed)
    pos = rng.uniform([-1500, -1500, 0], [1500, 1500, 300], (n, 3))
    if seed % 3 == 0:
        pos[: n // 2] = np.round(pos[: n // 2] / 200) * 200  # exact ties and coincident points
    idx, d = np.empty((n, k), np.int64), np.empty((n, k))
    sensing.knn_within(pos, r, k, cell, idx, d)
    dd = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    np.fill_diagonal(dd, np.inf)
    dd[dd >= r] = np.inf
    dd = np.concatenate([dd, np.full((n, k), np.inf)], axis=1)  # k may exceed n - 1
    cols = np.broadcast_to(np.arange(n + k), dd.shape)
    order = np.lexsort((cols, dd), axis=1)[:, :k]
    ref_d = np.take_along_axis(dd, order, 1)
    ref = np.where(np.isfinite(ref_d), order, -1)
    np.testing.assert_array_equal(idx, ref)
    np.testing.assert_allclose(d[idx >= 0], ref_d[ref >= 0])


def test_track_conflicts_equal_the_public_pair_test():
    rng = np.random.default_rng(3)
    n, k = 40, 6
    pos = rng.uniform(-2000, 2000, (n, 3))
    vel = rng.normal(0, 30, (n, 3))
    other = np.where(rng.random((n, k)) < 0.7, rng.integers(0, 1000, (n, k)), -1)
    tk_pos = rng.uniform(-2000, 2000, (n, k, 3))
    tk_vel = rng.normal(0, 30, (n, k, 3))
    tk_t = rng.uniform(0, 3, (n, k))
    out = [np.empty((n, k), bool), *(np.empty((n, k)) for _ in range(3))]
    cpa.track_conflicts(pos, vel, other, tk_pos, tk_vel, tk_t, 3.0, 300.0, 60.0, 60.0, *out)
    r, s = np.nonzero(other >= 0)
    age = 3.0 - tk_t[r, s]
    ref = conflicts_for_pairs(pos[r], vel[r], tk_pos[r, s] + tk_vel[r, s] * age[:, None],
                              tk_vel[r, s], 300.0, 60.0, 60.0)  # fmt: skip
    np.testing.assert_array_equal(out[0][r, s], ref.conflict)
    np.testing.assert_array_equal(out[1][r, s], ref.t_in_s)
    np.testing.assert_array_equal(out[2][r, s], ref.t_cpa_s)
    np.testing.assert_array_equal(out[3][r, s], ref.d_cpa_h_m)
    assert not out[0][other < 0].any()


COLS = ("other", "pos", "vel", "t", "src", "coop", "prio", "intent", "t_src", "pos_src",
        "vel_src", "prio_src", "intent_src")  # fmt: skip


def _slots(n, k):
    """Empty track slots of ``n`` owners, ``k`` each, as the fleet table initialises them."""
    return {
        "other": np.full((n, k), -1, np.int64), "pos": np.zeros((n, k, 3)),
        "vel": np.zeros((n, k, 3)), "t": np.zeros((n, k)), "src": np.zeros((n, k), np.int8),
        "coop": np.zeros((n, k), bool), "prio": np.zeros((n, k), np.int8),
        "intent": np.zeros((n, k), np.int16), "t_src": np.full((n, k, 2), -np.inf),
        "pos_src": np.zeros((n, k, 2, 3)), "vel_src": np.zeros((n, k, 2, 3)),
        "prio_src": np.zeros((n, k, 2), np.int8), "intent_src": np.zeros((n, k, 2), np.int16),
    }  # fmt: skip


def _merge_rows(t, tk, ptr, eid, pos, vel, src, prio, intent, own, timeout, alive):
    """Call the kernel on prepared arrays (in place on ``tk``); returns the fresh flags."""
    m = eid.size
    fresh = np.zeros(m, bool)
    sensing.merge_tracks(t, ptr, np.arange(m), eid, np.full(m, t), pos, vel, src,
                         np.ones(m, bool), prio, intent, 3, own, timeout, alive,
                         *(tk[c] for c in COLS), fresh)  # fmt: skip
    return fresh


def _merge(t, obs_eid, obs_pos, k=3, old=None, timeout=5.0, src=1, intent=0):
    """Merge one owner's observations; returns the slots and the fresh flags."""
    tk = old or _slots(1, k)
    m = len(obs_eid)
    fresh = _merge_rows(t, tk, np.array([0, m]), np.asarray(obs_eid, np.int64),
                        np.asarray(obs_pos, float).reshape(m, 3), np.zeros((m, 3)),
                        np.full(m, src, np.int8), np.zeros(m, np.int8),
                        np.full(m, intent, np.int16), np.zeros((1, 3)),
                        np.broadcast_to(np.asarray(timeout, float), (1, 2)).copy(),
                        np.ones((1, k), bool))  # fmt: skip
    return tk, fresh


def test_merge_refreshes_keeps_nearest_and_expires():
    tk, fresh = _merge(0.0, [7, 3], [[100, 0, 0], [50, 0, 0]])
    assert tk["other"][0].tolist() == [3, 7, -1]  # ordered by entity index
    assert fresh.tolist() == [True, True]
    tk, fresh = _merge(1.0, [7, 9, 5], [[20, 0, 0], [500, 0, 0], [10, 0, 0]], old=tk)
    assert fresh.tolist() == [False, True, True]
    # four candidates for three slots: the farthest (9 at 500 m) is dropped
    assert tk["other"][0].tolist() == [3, 5, 7]
    np.testing.assert_allclose(tk["pos"][0, 2], [20, 0, 0])  # 7 refreshed
    assert tk["t"][0].tolist() == [0.0, 1.0, 1.0]
    tk, _ = _merge(5.5, [], np.zeros((0, 3)), old=tk)  # 3 was last seen at t = 0: expired
    assert tk["other"][0].tolist() == [5, 7, -1]


def test_a_visual_sighting_keeps_what_the_transponder_said():
    # 2 Hz sensing, a transponder heard at 1 Hz, seen visually at every step: the track stays
    # cooperative with its intent between messages, and its state is the freshest sighting.
    tk, _ = _merge(0.0, [4], [[100, 0, 0]], src=3, intent=0x5401)
    for i in range(1, 9):
        t = 0.5 * i
        coop = i % 2 == 0
        tk, _ = _merge(t, [4], [[100 + t, 0, 0]], old=tk, src=3 if coop else 1,
                       intent=0x5401 if coop else 0)  # fmt: skip
        assert tk["src"][0, 0] == 3
        assert tk["intent"][0, 0] == 0x5401
        assert tk["t"][0, 0] == t
        np.testing.assert_allclose(tk["pos"][0, 0], [100 + t, 0, 0])
    # The transponder falls silent at t = 4: the cooperative source (timeout 2 s) lasts until
    # t = 6 while the visual one keeps the track; then the track is visual only, without intent.
    timeout = [10.0, 2.0]
    for t in (4.5, 5.0, 5.5, 6.0):
        tk, _ = _merge(t, [4], [[100 + t, 0, 0]], old=tk, timeout=timeout)
        assert (tk["src"][0, 0], tk["intent"][0, 0]) == (3, 0x5401)
    tk, _ = _merge(6.5, [4], [[106.5, 0, 0]], old=tk, timeout=timeout)
    assert (tk["src"][0, 0], tk["intent"][0, 0]) == (1, 0)
    assert tk["t_src"][0, 0].tolist() == [6.5, -np.inf]
    # Now seen only by the transponder: the visual source goes after its own timeout (10 s).
    tk, _ = _merge(7.0, [4], [[107.0, 0, 0]], old=tk, timeout=timeout, src=2, intent=0x5402)
    assert (tk["src"][0, 0], tk["intent"][0, 0], tk["t"][0, 0]) == (3, 0x5402, 7.0)
    tk, _ = _merge(16.5, [4], [[116.5, 0, 0]], old=tk, timeout=timeout, src=2, intent=0x5402)
    assert (tk["src"][0, 0], tk["t_src"][0, 0, 0]) == (3, 6.5)
    tk, _ = _merge(16.6, [], np.zeros((0, 3)), old=tk, timeout=timeout)
    assert tk["src"][0, 0] == 2  # visual lost after 10.1 s
    tk, _ = _merge(18.5, [], np.zeros((0, 3)), old=tk, timeout=timeout)
    assert tk["other"][0, 0] == 4  # 2 s after the last message: not yet
    np.testing.assert_allclose(tk["pos"][0, 0], [116.5, 0, 0])  # the freshest alive source's
    tk, _ = _merge(18.6, [], np.zeros((0, 3)), old=tk, timeout=timeout)
    assert tk["other"][0, 0] == -1  # no source left


def _freshest(srcs):
    """The source of ``srcs`` (source index -> observation) seen last; cooperative on a tie."""
    return srcs[max(srcs, key=lambda b: (srcs[b]["t"], b))]


def _merge_reference(steps, n, k, timeout, own):
    """Track merging straight from its definition, with dicts, for :func:`test_merge_oracle`.

    ``steps`` is a list of ``(t, dead, obs)`` with ``obs`` a list of
    ``(owner, eid, pos, vel, src, prio, intent)``. Returns the final slots as :func:`_slots`.
    """
    tracks = [{} for _ in range(n)]  # eid -> per-source dict
    for t, dead, obs in steps:
        for r in range(n):
            cand = {}
            for e, tr in tracks[r].items():  # slot order = entity-index order
                if e in dead:
                    continue
                srcs = {b: v for b, v in tr["s"].items() if t - v["t"] <= timeout[r, b]}
                if srcs:
                    cand[e] = {"s": srcs, "coop": tr["coop"]}
            for owner, e, pos, vel, src, prio, intent in obs:
                if owner != r:
                    continue
                tr = cand.setdefault(e, {"s": {}})
                tr["coop"] = True
                for b in (0, 1):
                    if src >> b & 1:
                        tr["s"][b] = {"t": t, "pos": pos, "vel": vel, "prio": prio,
                                      "intent": intent if b == 1 else 0}  # fmt: skip
            if len(cand) > k:  # the k nearest, dead-reckoned from their freshest source
                d = {}
                for e, tr in cand.items():
                    best = _freshest(tr["s"])
                    d[e] = np.sum((best["pos"] + best["vel"] * (t - best["t"]) - own[r]) ** 2)
                cand = dict(sorted(cand.items(), key=lambda it: d[it[0]])[:k])
            tracks[r] = dict(sorted(cand.items(), key=lambda it: it[0] & 0xFFFFFFFF))
    out = _slots(n, k)
    for r in range(n):
        for s, (e, tr) in enumerate(tracks[r].items()):
            best = _freshest(tr["s"])
            out["other"][r, s] = e
            out["pos"][r, s], out["vel"][r, s], out["t"][r, s] = best["pos"], best["vel"], best["t"]
            out["prio"][r, s] = best["prio"]
            out["src"][r, s] = sum(1 << b for b in tr["s"])
            out["coop"][r, s] = tr["coop"]
            out["intent"][r, s] = tr["s"][1]["intent"] if 1 in tr["s"] else 0
            for b, v in tr["s"].items():
                out["t_src"][r, s, b] = v["t"]
                out["pos_src"][r, s, b], out["vel_src"][r, s, b] = v["pos"], v["vel"]
                out["prio_src"][r, s, b], out["intent_src"][r, s, b] = v["prio"], v["intent"]
    return out


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 5), k=st.integers(1, 6),
       steps=st.integers(1, 12))  # fmt: skip
def test_merge_oracle(seed, n, k, steps):
    """Several sensing steps of random observations: the kernel equals the dict reference."""
    rng = np.random.default_rng(seed)
    own = rng.uniform(-500, 500, (n, 3))
    timeout = rng.choice([0.4, 1.0, 2.5, 5.0], (n, 2))
    eids = rng.choice(50, 12, replace=False) + (rng.integers(0, 3, 12) << 32)  # generations
    tk = _slots(n, k)
    script = []
    for i in range(steps):
        t = 0.5 * i
        dead = set(eids[rng.random(eids.size) < 0.05].tolist())
        obs = []
        for r in range(n):
            for e in rng.choice(eids, rng.integers(0, 7), replace=False):
                if e in dead:
                    continue
                obs.append((r, int(e), rng.uniform(-2000, 2000, 3), rng.normal(0, 30, 3),
                            int(rng.integers(1, 4)), int(rng.integers(0, 3)),
                            int(rng.integers(0, 0x7FFF))))  # fmt: skip
        script.append((t, dead, obs))
        ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount([o[0] for o in obs], minlength=n), out=ptr[1:])
        m = len(obs)
        col = [np.array([o[c] for o in obs]) for c in range(1, 7)]
        alive = ~np.isin(tk["other"], list(dead)) if dead else np.ones((n, k), bool)
        _merge_rows(t, tk, ptr, col[0].astype(np.int64).reshape(m),
                    col[1].astype(float).reshape(m, 3), col[2].astype(float).reshape(m, 3),
                    col[3].astype(np.int8).reshape(m), col[4].astype(np.int8).reshape(m),
                    col[5].astype(np.int16).reshape(m), own, timeout, alive)  # fmt: skip
    ref = _merge_reference(script, n, k, timeout, own)
    for c in COLS:
        valid = ref["other"] >= 0
        if c == "other":
            np.testing.assert_array_equal(tk[c], ref[c])
        elif c.endswith("_src"):
            live = valid[..., None] & (ref["t_src"] > -np.inf)
            np.testing.assert_array_equal(tk[c][live], ref[c][live], err_msg=c)
            if c == "t_src":
                np.testing.assert_array_equal(tk[c][valid], ref[c][valid])
        else:
            np.testing.assert_array_equal(tk[c][valid], ref[c][valid], err_msg=c)


WALL = """\
city: {kind: boxes, boxes: [{center_m: [0, 500], size_m: [2, 1000], height_m: 200}]}
run: {duration_s: 4, dt_s: 0.1, seed: 1}
rates: {sense_every_s: 0.5}
aircraft_types:
  vis: {sensors: {cooperative: {transponder: false, receiver: false}}}
  adsb: {sensors: {visual: {enabled: false}, cooperative: {dropout_p: 0.0}}}
fleets:
  - {name: west, count: 1, aircraft: AC, replace_on_arrival: false,
     routes: {kind: explicit, start_m: [-300, 400, 100], start_speed_mps: 1,
              waypoints: [[5000, 400, 100, 1]]}}
  - {name: east, count: 1, aircraft: AC, replace_on_arrival: false,
     routes: {kind: explicit, start_m: [300, 400, 100], start_speed_mps: 1, start_heading_deg: 180,
              waypoints: [[-5000, 400, 100, 1]]}}
  - {name: south, count: 1, aircraft: AC, replace_on_arrival: false,
     routes: {kind: explicit, start_m: [300, -300, 100], start_speed_mps: 1, start_heading_deg: 90,
              waypoints: [[300, 5000, 100, 1]]}}
"""


@pytest.mark.parametrize("actype", ["vis", "adsb"])
def test_walls_block_vision_but_not_transponders(tmp_path, actype):
    p = tmp_path / "wall.yaml"
    p.write_text(WALL.replace("AC", actype))
    runner.run(schema.load(p), tmp_path / "o")
    ev = pq.read_table(tmp_path / "o" / "events.parquet").to_pylist()
    seen = {(e["agent_a"], e["agent_b"]) for e in ev if e["kind"] == "detection"}
    west, east, south = 0, 1, 2
    if actype == "vis":
        # every line to west crosses the wall; east and south see each other in the clear
        for a, b in ((west, east), (east, west), (west, south), (south, west)):
            assert (a, b) not in seen
        assert {(east, south), (south, east)} <= seen
    else:  # the transponder link ignores the wall
        assert {(west, east), (east, west), (south, east), (east, south)} <= seen


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 5), k=st.integers(1, 6),
       steps=st.integers(1, 8))  # fmt: skip
def test_one_observation_per_sensor_merges_like_one_with_both_sources(seed, n, k, steps):
    """The seam: a sighting seen by two sensors, as two adjacent observations (one per source),
    gives the same tracks and the same first-detection flags as one observation with both
    source bits (the fused sensing step it replaces)."""
    rng = np.random.default_rng(seed)
    own = rng.uniform(-500, 500, (n, 3))
    timeout = rng.choice([0.4, 1.0, 2.5], (n, 2))
    eids = rng.choice(40, 10, replace=False).astype(np.int64)
    fused, split = _slots(n, k), _slots(n, k)
    for i in range(steps):
        t = 0.5 * i
        owner, e, src = [], [], []
        for r in range(n):
            for x in rng.choice(eids, rng.integers(0, 7), replace=False):
                owner.append(r), e.append(x), src.append(int(rng.integers(1, 4)))
        owner, e, src = np.array(owner, np.int64), np.array(e, np.int64), np.array(src, np.int8)
        pos, vel = rng.uniform(-2000, 2000, (e.size, 3)), rng.normal(0, 30, (e.size, 3))
        prio = rng.integers(0, 3, e.size).astype(np.int8)
        intent = rng.integers(0, 0x7FFF, e.size).astype(np.int16)
        alive = np.ones((n, k), bool)
        ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(owner, minlength=n), out=ptr[1:])
        f1 = _merge_rows(t, fused, ptr, e, pos, vel, src, prio, intent, own, timeout, alive)
        # split: each observation with both bits becomes a visual and a cooperative one
        rep = np.where(src == 3, 2, 1)
        j = np.repeat(np.arange(e.size), rep)
        first = np.ones(j.size, bool)
        first[1:] = j[1:] != j[:-1]
        s2 = np.where(src[j] == 3, np.where(first, 1, 2), src[j]).astype(np.int8)
        ptr2 = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(owner[j], minlength=n), out=ptr2[1:])
        f2 = _merge_rows(t, split, ptr2, e[j], pos[j], vel[j], s2, prio[j], intent[j], own,
                         timeout, alive)  # fmt: skip
        np.testing.assert_array_equal(f2[first], f1)
        assert not f2[~first].any()
        for c in COLS:
            np.testing.assert_array_equal(split[c], fused[c], err_msg=c)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 30), k=st.integers(1, 8))
def test_gathered_tracks_equal_the_slots_read_by_fancy_indexing(seed, n, k):
    """The batch's tracks (one compiled pass over the slots) are the slots' columns read with
    numpy's fancy indexing, row-major over the batch rows, positions dead-reckoned."""
    rng = np.random.default_rng(seed)
    t = 12.5
    other = np.where(rng.random((n, k)) < 0.6, rng.integers(0, 1 << 40, (n, k)), -1)
    cols = {"pos": rng.normal(0, 500, (n, k, 3)), "vel": rng.normal(0, 20, (n, k, 3)),
            "t_obs": t - rng.uniform(0, 3, (n, k)), "source": rng.integers(0, 16, (n, k)).astype(np.int8),
            "coop": rng.random((n, k)) < 0.5, "prio": rng.integers(0, 3, (n, k)).astype(np.int8),
            "intent": rng.integers(0, 999, (n, k)).astype(np.int16),
            "conflict": rng.random((n, k)) < 0.3, "t_in": rng.uniform(0, 60, (n, k)),
            "t_cpa": rng.uniform(0, 60, (n, k)), "d_cpa_h": rng.uniform(0, 300, (n, k))}  # fmt: skip
    rows = rng.permutation(n)[: rng.integers(0, n + 1)].astype(np.int64)
    ptr, owner, eid, pos, vel, age, *rest = sensing.gather_tracks(t, rows, other, *cols.values())
    valid = other[rows] >= 0
    rr, ss = np.nonzero(valid)
    full = rows[rr]
    np.testing.assert_array_equal(ptr, np.r_[0, np.cumsum(valid.sum(axis=1))])
    np.testing.assert_array_equal(owner, rr)
    np.testing.assert_array_equal(eid, other[full, ss])
    ref_age = t - cols["t_obs"][full, ss]
    np.testing.assert_array_equal(age, ref_age)
    np.testing.assert_array_equal(vel, cols["vel"][full, ss])
    np.testing.assert_array_equal(pos, cols["pos"][full, ss] + cols["vel"][full, ss] * ref_age[:, None])
    for got, name in zip(rest, ("source", "coop", "prio", "intent", "conflict", "t_in", "t_cpa",
                                "d_cpa_h"), strict=True):  # fmt: skip
        np.testing.assert_array_equal(got, cols[name][full, ss], err_msg=name)
        assert got.dtype == cols[name].dtype
