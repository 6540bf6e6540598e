"""The conformance harness and the engine agree: a hand-built batch is what a run hands a plugin.

A plugin flown by :func:`airspace.testing.simulate` (the real engine) records the batch of one
decision; :func:`airspace.testing.batch_from_states` rebuilds it from the same states. The
pre-filled course keeping, the envelope, the tracks and the engine's conflict predictions on
them must be the same, so what the conformance suite and hand-built tests feed a plugin is what
it meets in a run.
"""

from __future__ import annotations

import copy
from typing import ClassVar

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

from airspace.guidance import (
    SOURCE_COOPERATIVE,
    SOURCE_VISUAL,
    Col,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    SeparationContext,
)
from airspace.testing import BENCH_ENVELOPE, batch_from_states, permute_batch, simulate

SEEN: list[GuidanceBatch] = []
T_RECORD_S = 2.0


class Recorder:
    """Course keeping only; keeps a deep copy of the batch it is handed at ``T_RECORD_S``."""

    name = "recorder"
    api_version = 1
    summary = "records one batch (test)"
    modes = ("course",)
    state_columns: ClassVar[dict[str, Col]] = {}

    class Params(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")

    def __init__(self, params: Params, ctx: PluginContext) -> None:
        self.separation = ctx.separation

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        if abs(batch.t_s - T_RECORD_S) < 1e-9:
            SEEN.append((copy.deepcopy(batch), self.separation))


def _fly():
    SEEN.clear()
    # three aircraft converging at different heights; the third has no working transponder
    pos = np.array([[0.0, 0.0, 300.0], [2500.0, 40.0, 320.0], [1200.0, -1150.0, 290.0]])
    vel = np.array([[40.0, 0.0, 0.0], [-35.0, 0.0, 0.0], [0.0, 30.0, 0.0]])
    simulate(Recorder, pos=pos, vel=vel, duration_s=3.0, dt_s=0.5,
             cooperative=np.array([True, True, False]))  # fmt: skip
    # two fleets (with and without transponder): one plugin instance, one batch each
    assert len(SEEN) == 2
    return SEEN[0][0], SEEN[1][0], SEEN[0][1]


@pytest.fixture(scope="module")
def engine_batch():
    return _fly()


def test_plugins_get_the_one_separation_default(engine_batch):
    assert engine_batch[2] == SeparationContext()


@pytest.mark.parametrize("which", [0, 1])
def test_hand_built_batch_equals_the_engines(engine_batch, which):
    parts = engine_batch[:2]
    assert [b.eid.size for b in parts] == [2, 1]

    def cat(f):
        return np.concatenate([getattr(b, f) for b in parts])

    full, _ = batch_from_states(
        cat("pos"), cat("vel"), t_s=T_RECORD_S, dt_s=parts[0].dt_s, eid=cat("eid"),
        heading_rad=cat("heading_rad"), target=cat("target"), v_ref_mps=cat("v_ref_mps"),
        cooperative=cat("cooperative"), priority=cat("priority"), floor_m=cat("floor_m"),
        envelope=BENCH_ENVELOPE,
    )  # fmt: skip
    got = parts[which]
    rows = np.flatnonzero(np.isin(full.eid, got.eid))
    want = permute_batch(full, rows, read_only=False)  # the same rows, all their tracks
    assert got.tracks.count.tolist() == [2] * got.eid.size
    np.testing.assert_allclose(got.acc_ck, want.acc_ck, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.psi_ref_rad, want.psi_ref_rad, rtol=0, atol=1e-12)
    for f in ("accel_max", "v_min", "v_max", "climb_max", "descent_max", "turn_rate_max"):
        np.testing.assert_allclose(getattr(got, f), getattr(want, f), rtol=1e-12, err_msg=f)
    assert got.cooperative.tolist() == [which == 0] * got.eid.size
    g, w = got.tracks, want.tracks
    for f in ("ptr", "owner", "eid", "cooperative", "priority", "intent"):
        assert np.array_equal(getattr(g, f), getattr(w, f)), f
    # every aircraft is seen visually; the one without a transponder only visually
    coop_eid = parts[0].eid
    want_src = np.where(np.isin(g.eid, coop_eid), SOURCE_VISUAL | SOURCE_COOPERATIVE,
                        SOURCE_VISUAL)  # fmt: skip
    assert g.source.tolist() == want_src.tolist()
    # sensing runs every step before the decision: tracks are the truth now, age 0
    assert g.age_s.tolist() == w.age_s.tolist()
    np.testing.assert_allclose(g.pos, w.pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g.vel, w.vel, rtol=0, atol=1e-9)
    # the DETECT phase's predictions are the harness's (same kernel, same separation)
    assert g.conflict is not None
    assert g.conflict.tolist() == w.conflict.tolist()
    assert g.conflict.any()  # the scene has conflicts (else the check below says little)
    fin = np.isfinite(w.t_in_s)
    assert np.array_equal(fin, np.isfinite(g.t_in_s))
    np.testing.assert_allclose(g.t_in_s[fin], w.t_in_s[fin], atol=1e-6)
    np.testing.assert_allclose(g.t_cpa_s, w.t_cpa_s, atol=1e-6)
    np.testing.assert_allclose(g.d_cpa_h_m, w.d_cpa_h_m, atol=1e-6)
