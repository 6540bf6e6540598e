"""The conformance suite itself: a good plugin passes, each kind of broken plugin is caught."""

from __future__ import annotations

import dataclasses
import warnings
from typing import ClassVar

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

from airspace.ecs.column import Col, col
from airspace.errors import PluginError
from airspace.guidance.protocol import SOURCE_COOPERATIVE, PluginContext
from airspace.testing import (
    CheckReport,
    GuidanceTimingWarning,
    check_guidance,
    make_batch,
    permute_batch,
    simulate,
)


class Good:
    """Climb away from the nearest cooperative track within ``radius_m``; counts decisions."""

    name = "good-test"
    api_version = 1
    summary = "climb away from close cooperative tracks (test plugin)"
    modes = ("course", "climb")
    state_columns: ClassVar[dict[str, Col]] = {
        "n_climb": col(np.int32, default=0, unit="1"),
        "last_t_s": col(np.float64, default=np.nan, unit="s"),
    }

    class Params(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        radius_m: float = 500.0
        climb_mps2: float = 2.0

    def __init__(self, params: Params, ctx: PluginContext) -> None:
        self.p = params
        self.jitter = ctx.rng.normal(0.0, 1e-3)  # randomness from ctx.rng only

    def decide(self, batch, out) -> None:
        tr = batch.tracks
        m = batch.eid.shape[0]
        d = np.linalg.norm(tr.pos - batch.pos[tr.owner], axis=1)
        close = ((tr.source & SOURCE_COOPERATIVE) != 0) & (d < self.p.radius_m)
        any_close = np.zeros(m, bool)
        np.logical_or.at(any_close, tr.owner, close)
        out.acc_cmd[any_close, 2] = self.p.climb_mps2 + self.jitter
        out.mode[any_close] = 1
        batch.state["n_climb"][any_close] += 1
        batch.state["last_t_s"][:] = batch.t_s


def _variant(name: str, **attrs):
    return type(name, (Good,), {"name": name, **attrs})


def _check(cls, **kw):
    kw.setdefault("sizes", (0, 1, 200))
    kw.setdefault("timing_m", None)
    return check_guidance(cls, **kw)


def test_good_plugin_passes_and_reports_timing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no budget given: the time is reported, nothing warns
        report = check_guidance(Good, sizes=(0, 1, 1000), timing_m=2000)
    assert isinstance(report, CheckReport)
    assert report.us_per_agent is not None
    assert report.us_per_agent > 0
    assert check_guidance(Good, sizes=(0, 1)).us_per_agent is None  # timing is off by default


def test_timing_warns_only_over_the_budget():
    with pytest.warns(GuidanceTimingWarning, match=r"m=2000 .*over the budget of 1e-06 us"):
        check_guidance(Good, sizes=(0, 1), timing_m=2000, budget_us_per_agent=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = check_guidance(Good, sizes=(0, 1), timing_m=2000, budget_us_per_agent=1e9)
    assert 0 < report.us_per_agent < 1e9


def test_params_as_mapping_and_bad_params():
    _check(Good, params={"radius_m": 100.0})
    with pytest.raises(PluginError, match="cannot build Params"):
        _check(Good, params={"radius": 100.0})


def test_mutating_input_is_caught():
    def decide(self, batch, out):
        batch.pos[:, 2] += 1.0

    with pytest.raises(PluginError, match=r"read-only batch array"):
        _check(_variant("mutates", decide=decide))


def test_sneaky_mutation_through_writeable_flag_is_caught():
    def decide(self, batch, out):
        batch.vel.flags.writeable = True
        batch.vel[:, 2] = 0.0
        Good.decide(self, batch, out)

    with pytest.raises(PluginError, match=r"modified its inputs batch\.vel"):
        _check(_variant("sneaky", decide=decide))


def test_row_order_dependence_is_caught():
    def decide(self, batch, out):
        out.acc_cmd[:, 2] = 0.01 * np.arange(batch.eid.shape[0])

    with pytest.raises(PluginError, match=r"not row-permutation equivariant.*out\.acc_cmd"):
        _check(_variant("row-order", decide=decide))


def test_per_row_random_draws_are_not_equivariant():
    def init(self, params, ctx):
        self.rng = ctx.rng

    def decide(self, batch, out):
        out.acc_cmd[:, 2] += self.rng.normal(0.0, 0.1, batch.eid.shape[0])

    with pytest.raises(PluginError, match="not row-permutation equivariant") as err:
        _check(_variant("per-row-rng", __init__=init, decide=decide))
    assert "not deterministic" not in str(err.value)  # ctx.rng is seeded: deterministic


def test_nondeterminism_is_caught():
    def decide(self, batch, out):
        out.acc_cmd[:, 2] += np.random.default_rng().normal()

    with pytest.raises(PluginError, match=r"not deterministic.*out\.acc_cmd"):
        _check(_variant("nondeterministic", decide=decide))


def test_nondeterministic_state_is_caught():
    counter = iter(range(10**6))

    def decide(self, batch, out):
        batch.state["n_climb"][:] = next(counter)  # global state shared by instances

    with pytest.raises(PluginError, match=r"not deterministic.*batch\.state\['n_climb'\]"):
        _check(_variant("global-state", decide=decide))


def test_missing_attributes_are_all_reported():
    cls = type("Bare", (), {"name": "bare", "decide": lambda self, batch, out: None})
    with pytest.raises(PluginError) as err:
        _check(cls)
    msg = str(err.value)
    for attr in ("api_version", "summary", "Params", "state_columns", "modes"):
        assert f"missing class attribute {attr!r}" in msg
    assert "'bare'" in msg


def test_wrong_decide_signature_is_caught():
    def decide(self, batch):
        pass

    with pytest.raises(
        PluginError, match=r"decide must be decide\(self, batch, out\), not decide\(self, batch\)"
    ):
        _check(_variant("bad-sig", decide=decide))


def test_bad_class_contract_details():
    class LooseParams(BaseModel):
        x_m: float = 1.0

    cls = _variant(
        "loose",
        api_version=2,
        summary="two\nlines",
        Params=LooseParams,
        modes=("avoid", "avoid"),
        state_columns={"x": np.float64},
    )
    with pytest.raises(PluginError) as err:
        _check(cls)
    msg = str(err.value)
    needles = (
        "api_version=2",
        "one non-empty line",
        "frozen=True",
        'modes[0] must be "course"',
        "duplicate",
        "state_columns['x'] must be an airspace.guidance.Col",
    )
    for needle in needles:
        assert needle in msg, needle


def test_bad_outputs_are_caught():
    def decide(self, batch, out):
        out.acc_cmd[:, 0] = np.nan
        out.mode[:] = 7

    with pytest.raises(PluginError) as err:
        _check(_variant("bad-out", decide=decide))
    assert "not finite" in str(err.value)
    assert "outside 0..1" in str(err.value)


def test_rebinding_output_is_caught():
    def decide(self, batch, out):
        out.acc_cmd = np.zeros_like(out.acc_cmd)

    with pytest.raises(PluginError, match="FrozenInstanceError"):
        _check(_variant("rebinds", decide=decide))


def test_kept_references_and_rebound_state_are_caught():
    def decide(self, batch, out):
        self.last_pos = batch.pos
        self.cache = {"cmd": out.acc_cmd}
        batch.state["n_climb"] = np.zeros(batch.eid.shape[0], np.int32)

    with pytest.raises(PluginError) as err:
        _check(_variant("keeps", decide=decide), sizes=(5,))
    msg = str(err.value)
    assert "self.last_pos shares memory with batch.pos" in msg
    assert "self.cache shares memory with out.acc_cmd" in msg
    assert "rebound batch.state" in msg


def test_constructor_errors_are_reported():
    def init(self, params, ctx):
        raise RuntimeError("boom")

    with pytest.raises(PluginError, match="constructing the plugin raised RuntimeError"):
        _check(_variant("ctor", __init__=init))


def test_make_batch_shapes_and_csr():
    rng = np.random.default_rng(3)
    batch, out = make_batch(500, rng=rng, state_columns=Good.state_columns)
    tr = batch.tracks
    assert batch.pos.shape == (500, 3)
    assert out.acc_cmd.shape == (500, 3)
    assert np.array_equal(out.acc_cmd, batch.acc_ck)
    assert tr.ptr[0] == 0
    assert tr.ptr[-1] == tr.eid.size == tr.owner.size
    assert np.array_equal(np.repeat(np.arange(500), tr.count), tr.owner)
    index = tr.eid & 0xFFFFFFFF
    key = tr.owner * 2**32 + index
    assert (np.diff(key) > 0).all()  # sorted by owner, then entity index, no duplicates
    assert not (index == batch.eid[tr.owner] & 0xFFFFFFFF).any()  # nobody tracks itself
    assert (batch.eid >> 32).max() > 0  # generational ids
    assert ((batch.pos[:, 2] >= 50) & (batch.pos[:, 2] <= 600)).all()
    speed = np.hypot(batch.vel[:, 0], batch.vel[:, 1])
    assert ((speed >= 10) & (speed <= 70)).all()
    assert not batch.pos.flags.writeable
    assert not tr.pos.flags.writeable
    assert batch.state["n_climb"].flags.writeable
    assert tr.conflict is not None
    assert tr.conflict.any()


def test_permute_batch_moves_tracks_with_rows():
    batch, _ = make_batch(50, rng=np.random.default_rng(4))
    perm = np.random.default_rng(5).permutation(50)
    pb = permute_batch(batch, perm)
    for r in (0, 17, 49):
        a = slice(pb.tracks.ptr[r], pb.tracks.ptr[r + 1])
        b = slice(batch.tracks.ptr[perm[r]], batch.tracks.ptr[perm[r] + 1])
        assert np.array_equal(pb.tracks.eid[a], batch.tracks.eid[b])
        assert np.array_equal(pb.tracks.pos[a], batch.tracks.pos[b])
        assert (pb.tracks.owner[a] == r).all()


def test_simulate_runs_the_good_plugin():
    pos = np.array([[0.0, 0.0, 200.0], [2000.0, 0.0, 200.0]])
    vel = np.array([[40.0, 0.0, 0.0], [-40.0, 0.0, 0.0]])
    traj = simulate(Good, pos=pos, vel=vel, duration_s=30.0, dt_s=0.5)
    assert traj.pos.shape == (60, 2, 3)
    assert (traj.mode == 1).any()
    assert traj.pos[-1, :, 2].min() > 200.0  # both climbed away
    assert dataclasses.is_dataclass(traj)


def test_simulate_with_unsteered_rows():
    pos = np.array([[0.0, 0.0, 200.0], [2000.0, 0.0, 200.0]])
    vel = np.array([[40.0, 0.0, 0.0], [-40.0, 0.0, 0.0]])

    def push(t, pos, vel):  # 90 m down in 30 s (the engine's ground is real)
        return np.tile([0.0, 0.0, -0.2], (2, 1))

    traj = simulate(Good, pos=pos, vel=vel, duration_s=30.0, dt_s=0.5,
                    steered=np.array([True, False]), unsteered_acc=push)  # fmt: skip
    assert (traj.mode[:, 1] == 0).all()
    assert (traj.intent[:, 1] == 0).all()
    assert (traj.mode[:, 0] == 1).any()
    assert traj.pos[-1, 1, 2] < 200.0 < traj.pos[-1, 0, 2]  # scripted descent vs. plugin climb
    assert traj.state["n_climb"][-1, 1] == 0  # unsteered rows keep default state
