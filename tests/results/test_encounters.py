"""Encounters: a pair's re-entries within the gap are one encounter; NMACs per encounter."""

from __future__ import annotations

import numpy as np

from airspace.systems.safety import count_encounters, episode_encounters


def _ev(rows):
    t, kind, a, b = zip(*rows, strict=True)
    return {"t_s": np.array(t, float), "kind": np.array(kind), "agent_a": np.array(a),
            "agent_b": np.array(b)}  # fmt: skip


def test_reentries_merge_and_raw_counts_are_kept():
    rows = [
        # pair (1, 2): in at 10, out at 20, back in at 25 (gap 5 s < 30 s), out at 40, NMAC at 30
        (10.0, "los_start", 1, 2), (20.0, "los_end", 1, 2), (25.0, "los_start", 1, 2),
        (30.0, "nmac", 1, 2), (40.0, "los_end", 1, 2),
        # pair (1, 2) again 100 s later: a new encounter, with two NMAC entries
        (140.0, "los_start", 2, 1), (141.0, "nmac", 2, 1), (145.0, "nmac", 1, 2),
        # pair (3, 4): one episode never closed (the run ended), no NMAC
        (50.0, "los_start", 3, 4),
        (0.0, "departure", 5, -1),
    ]  # fmt: skip
    c = count_encounters(_ev(rows))
    assert c == {"los_encounters": 3, "nmac_encounters": 2, "los_events": 4, "nmac_events": 3}
    assert count_encounters(_ev(rows), gap_s=1.0)["los_encounters"] == 4


def test_episode_ids_follow_input_order():
    ids = episode_encounters(np.array([7, 7, 3]), np.array([50.0, 0.0, 5.0]),
                             np.array([7, 3]), np.array([10.0, 6.0]), gap_s=30.0)  # fmt: skip
    # pair 7: episodes at 0 (ended 10) and 50 (gap 40 >= 30) are two encounters; pair 3 one
    assert len(set(ids.tolist())) == 3
    ids = episode_encounters(np.array([7, 7, 3]), np.array([50.0, 0.0, 5.0]),
                             np.array([7, 3]), np.array([10.0, 6.0]), gap_s=60.0)  # fmt: skip
    assert ids[0] == ids[1] != ids[2]


def test_no_events():
    c = count_encounters(_ev([(0.0, "departure", 1, -1)]))
    assert c == {"los_encounters": 0, "nmac_encounters": 0, "los_events": 0, "nmac_events": 0}
