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


def _merge(t, obs_eid, obs_pos, k=3, old=None, timeout=5.0):
    """Merge one owner's observations; returns the slots and the fresh flags."""
    n = 1
    tk = old or {
        "other": np.full((n, k), -1, np.int64), "pos": np.zeros((n, k, 3)),
        "vel": np.zeros((n, k, 3)), "t": np.zeros((n, k)), "src": np.zeros((n, k), np.int8),
        "coop": np.zeros((n, k), bool), "prio": np.zeros((n, k), np.int8),
        "intent": np.zeros((n, k), np.int16),
    }  # fmt: skip
    m = len(obs_eid)
    ptr = np.array([0, m])
    fresh = np.zeros(m, bool)
    alive = np.ones((n, k), bool)
    sensing.merge_tracks(t, ptr, np.asarray(obs_eid, np.int64), np.asarray(obs_pos, float),
                         np.zeros((m, 3)), np.ones(m, np.int8), np.ones(m, bool),
                         np.zeros(m, np.int8), np.zeros(m, np.int16), np.zeros((n, 3)),
                         np.full(n, timeout), alive, tk["other"], tk["pos"], tk["vel"], tk["t"],
                         tk["src"], tk["coop"], tk["prio"], tk["intent"], fresh)  # fmt: skip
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
