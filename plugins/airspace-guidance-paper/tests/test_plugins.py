"""The plugin classes against the contract, with synthetic batches and hand-built Tracks."""

from __future__ import annotations

import logging
from importlib.metadata import entry_points

import numpy as np
import pytest
from airspace_guidance_paper.avoidance import cpa, risk_constraints
from airspace_guidance_paper.iafb import iafb_command
from airspace_guidance_paper.information import wall_corner_info
from airspace_guidance_paper.plugins import AvoidanceGuidance, IafbGuidance, NoGuidance
from airspace_guidance_paper.wallworld import WallGeometry
from pydantic import ValidationError

from airspace.guidance import (
    SOURCE_VISUAL,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    SeparationContext,
    Tracks,
)

CLASSES = {"iafb": IafbGuidance, "avoidance": AvoidanceGuidance, "none": NoGuidance}


def _ro(a):
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


def make_batch(pos, vel, tracks_owner=(), tracks_pos=None, tracks_vel=None, ages=None,
               state_cols=None, acc_ck=None):
    """A GuidanceBatch of m agents (heading = velocity direction) and its pre-filled output."""
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    m = pos.shape[0]
    owner = np.asarray(tracks_owner, np.int64)
    order = np.argsort(owner, kind="stable")
    owner = owner[order]
    c = owner.size
    tp = np.zeros((0, 3)) if tracks_pos is None else np.asarray(tracks_pos, float)[order]
    tv = np.zeros((0, 3)) if tracks_vel is None else np.asarray(tracks_vel, float)[order]
    age = np.zeros(c) if ages is None else np.asarray(ages, float)[order]
    tracks = Tracks(
        ptr=np.searchsorted(owner, np.arange(m + 1)).astype(np.int64),
        owner=_ro(owner), eid=_ro(np.arange(c) + 100), pos=_ro(tp), vel=_ro(tv),
        age_s=_ro(age), source=_ro(np.full(c, SOURCE_VISUAL, np.int8)),
        cooperative=_ro(np.zeros(c, bool)), priority=_ro(np.zeros(c, np.int8)),
        intent=_ro(np.zeros(c, np.int16)),
    )
    speed = np.hypot(vel[:, 0], vel[:, 1])
    psi = np.arctan2(vel[:, 1], vel[:, 0])
    ck = np.column_stack([0.2 * (10 - speed), speed * 0.2 * -psi, np.zeros(m)])
    ck = ck if acc_ck is None else np.asarray(acc_ck, float)
    one = np.ones(m)
    batch = GuidanceBatch(
        t_s=0.0, dt_s=0.02, eid=_ro(np.arange(m)), pos=_ro(pos), vel=_ro(vel),
        heading_rad=_ro(psi), target=_ro(pos + np.array([1000.0, 0, 0])), psi_ref_rad=_ro(0 * one),
        v_ref_mps=_ro(10 * one), acc_ck=_ro(ck), accel_max=_ro(one), v_min=_ro(one),
        v_max=_ro(30 * one), climb_max=_ro(5 * one), descent_max=_ro(5 * one),
        turn_rate_max=_ro(one), floor_m=_ro(0 * one), priority=_ro(np.zeros(m, np.int8)),
        cooperative=_ro(np.zeros(m, bool)), tracks=tracks, state=state_cols or {},
    )
    out = GuidanceOutput(acc_cmd=ck.copy(), mode=np.zeros(m, np.int8), intent=np.zeros(m, np.int16))
    return batch, out


def fresh_state(cls, m):
    return {k: np.full(m, c.default, dtype=c.dtype) for k, c in cls.state_columns.items()}


def make(cls, city=None, ctx_separation=None, **params):
    """A plugin instance; the paper laws get ``defaults: paper`` unless told otherwise."""
    extra = {} if ctx_separation is None else {"separation": ctx_separation}
    ctx = PluginContext(np.random.default_rng(0), city, logging.getLogger("test"), 0.02, **extra)
    if cls is not NoGuidance:
        params.setdefault("defaults", "paper")
    return cls(cls.Params(**params), ctx)


def random_scene(rng, m, per=3):
    pos = np.column_stack([rng.uniform(-300, 300, (m, 2)), np.full(m, 50.0)])
    ang = rng.uniform(-np.pi, np.pi, m)
    vel = np.column_stack([8 * np.cos(ang), 8 * np.sin(ang), np.zeros(m)])
    owner = rng.integers(0, m, per * m) if m else np.zeros(0, np.int64)
    tpos = pos[owner] + np.column_stack([rng.uniform(-120, 120, (owner.size, 2)),
                                         np.zeros(owner.size)])
    tvel = np.column_stack([rng.uniform(-10, 10, (owner.size, 2)), np.zeros(owner.size)])
    return pos, vel, owner, tpos, tvel


def test_entry_points_resolve_to_the_classes():
    eps = {ep.name: ep for ep in entry_points(group="airspace.guidance")}
    for name, cls in CLASSES.items():
        assert eps[name].load() is cls
        assert cls.name == name
        assert cls.api_version == 1
        assert cls.summary
        assert cls.modes[0] == "course"
        assert list(cls.decide.__code__.co_varnames[:3]) == ["self", "batch", "out"]


def test_params_defaults_are_the_specification_and_strict():
    p = IafbGuidance.Params()
    assert (p.i_r, p.k_e_per_s, p.focus_time_s, p.theta_p_deg) == (0.9, 0.5, 12, 45)
    assert p.risk_form == "exponential"
    assert p.info_model == "rays"
    assert p.defaults == "scenario"
    paper = make(IafbGuidance).eff  # defaults: paper -> the paper's values
    assert (paper.r0_m, paper.vertical_window_m, paper.tcpa_max_s) == (45.0, None, None)
    assert paper.avoid_command == "paper"
    with pytest.raises(ValidationError):
        IafbGuidance.Params(k_e=0.5)  # unknown key
    with pytest.raises(ValidationError):
        p.model_copy(update={}).__setattr__("i_r", 0.8)  # frozen
    with pytest.raises(ValidationError):
        NoGuidance.Params(anything=1)


@pytest.mark.parametrize("name", ["iafb", "avoidance", "none"])
@pytest.mark.parametrize("m", [0, 1, 60])
def test_conformance_shapes_determinism_permutation(name, m):
    cls = CLASSES[name]
    rng = np.random.default_rng(m)
    pos, vel, owner, tpos, tvel = random_scene(rng, m)
    city = WallGeometry(rng.uniform(-300, 300, (6, 2)), rng.uniform(-300, 300, (6, 2)), [90.0] * 6)
    params = {"n_rays": 32} if name == "iafb" else {}

    def run(perm):
        inv = np.argsort(perm)
        b, o = make_batch(pos[perm], vel[perm], inv[owner] if m else owner, tpos, tvel,
                          state_cols=fresh_state(cls, m))
        before = {k: np.array(v) for k, v in b.state.items()}
        make(cls, city, **params).decide(b, o)
        assert o.acc_cmd.shape == (m, 3)
        assert np.isfinite(o.acc_cmd).all()
        assert ((o.mode >= 0) & (o.mode < len(cls.modes))).all()
        for k, v in b.state.items():
            assert v.shape == before[k].shape
            assert v.dtype == before[k].dtype
        return o.acc_cmd[inv], o.mode[inv], {k: v[inv] for k, v in b.state.items()}

    a1, m1, s1 = run(np.arange(m))
    a2, _m2, _s2 = run(np.arange(m))
    np.testing.assert_array_equal(a1, a2)
    perm = rng.permutation(m)
    a3, m3, s3 = run(perm)
    np.testing.assert_allclose(a3, a1, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(m3, m1)
    for k in s1:
        np.testing.assert_allclose(s3[k], s1[k], rtol=1e-10, atol=1e-12)


def test_none_keeps_the_prefilled_course_keeping():
    b, o = make_batch([[0, 0, 50.0]], [[5.0, 1.0, 0]], [0], [[30, 0, 50.0]], [[-10.0, 0, 0]])
    before = o.acc_cmd.copy()
    make(NoGuidance).decide(b, o)
    np.testing.assert_array_equal(o.acc_cmd, before)


def test_avoidance_plugin_gives_the_closed_form_and_keeps_course_otherwise():
    # row 0: intruder on a near-collision course ahead; row 1: a harmless one far abeam
    b, o = make_batch(
        [[0, 0, 50.0], [0, 500, 50.0]], [[10.0, 0, 0], [10.0, 0, 0]], [0, 1],
        [[100.0, 20.0, 50.0], [0.0, 900.0, 50.0]], [[-10.0, 0, 0], [0.0, 10.0, 0]],
        state_cols=fresh_state(AvoidanceGuidance, 2),
    )
    ck = o.acc_cmd.copy()
    make(AvoidanceGuidance).decide(b, o)
    g = cpa(np.array([[100.0, 20.0]]), np.array([[-20.0, 0.0]]))
    want = -(45.0 - g.rcpa) / g.tcpa**2 * g.unit_c[0]
    np.testing.assert_allclose(o.acc_cmd[0, :2], want, rtol=1e-9)
    np.testing.assert_array_equal(o.acc_cmd[1], ck[1])
    assert [AvoidanceGuidance.modes[i] for i in o.mode] == ["avoid", "course"]
    assert b.state["risk"][0] == pytest.approx(2 ** (-g.rcpa[0] / 45.0))


def test_stale_and_far_above_tracks_are_not_recognised():
    b, o = make_batch([[0, 0, 50.0]] * 2, [[10.0, 0, 0]] * 2, [0, 1],
                      [[100.0, 20.0, 50.0], [100.0, 20.0, 250.0]], [[-10.0, 0, 0]] * 2,
                      ages=[5.0, 0.0], state_cols=fresh_state(AvoidanceGuidance, 2))
    make(AvoidanceGuidance, vertical_window_m=100.0).decide(b, o)
    assert (o.mode == 0).all()


def test_rearm_latch_after_passing_the_cpa():
    cls = AvoidanceGuidance
    state = fresh_state(cls, 1)
    plugin = make(cls)
    # just past the CPA (TCPA < 0) while avoiding: stop, and latch
    state["last_mode"][:] = cls.modes.index("avoid")
    b, o = make_batch([[0, 0, 50.0]], [[10.0, 0, 0]], [0], [[-1.0, 20.0, 50.0]], [[-10, 0, 0]],
                      state_cols=state)
    plugin.decide(b, o)
    assert o.mode[0] == 0
    assert state["ca_hold"][0]
    # TCPA = 0.5 s > 0 but < 1 s: still latched
    b, o = make_batch([[0, 0, 50.0]], [[10.0, 0, 0]], [0], [[10.0, 20.0, 50.0]], [[-10, 0, 0]],
                      state_cols=state)
    plugin.decide(b, o)
    assert o.mode[0] == 0
    assert state["ca_hold"][0]
    # TCPA = 2 s: re-engages and releases the latch
    b, o = make_batch([[0, 0, 50.0]], [[10.0, 0, 0]], [0], [[40.0, 20.0, 50.0]], [[-10, 0, 0]],
                      state_cols=state)
    plugin.decide(b, o)
    assert cls.modes[o.mode[0]] == "avoid"
    assert not state["ca_hold"][0]


def test_iafb_plugin_wall_corner_equals_the_law_functions():
    pos = np.array([[-80.0, 0.0, 50.0], [-60.0, -25.0, 50.0], [-200.0, -10.0, 50.0]])
    vel = np.array([[10.0, 0, 0], [8.0, 1.0, 0], [10.0, 0, 0]])
    b, o = make_batch(pos, vel, state_cols=fresh_state(IafbGuidance, 3))
    make(IafbGuidance, info_model="wall_corner").decide(b, o)
    psi = np.arctan2(vel[:, 1], vel[:, 0])
    info = wall_corner_info(pos[:, :2], psi, np.hypot(vel[:, 0], vel[:, 1]), np.zeros(2),
                            np.array([0.0, 1.0]), 12.0, np.pi / 4)
    want, on = iafb_command(info, b.acc_ck[:, :2], 0.9, 0.5)
    np.testing.assert_allclose(o.acc_cmd[:, :2], want)
    assert on.tolist() == [True, True, False]  # the far one sees no wall yet
    assert [IafbGuidance.modes[i] for i in o.mode] == ["iafb", "iafb", "course"]
    np.testing.assert_allclose(b.state["il"], info.il)


def test_iafb_law_reaches_the_desired_rate():
    pos = np.array([[-80.0, 0.0, 50.0], [-50.0, -20.0, 50.0]])
    vel = np.array([[10.0, 0, 0], [6.0, 0.5, 0]])
    psi = np.arctan2(vel[:, 1], vel[:, 0])
    info = wall_corner_info(pos[:, :2], psi, np.hypot(vel[:, 0], vel[:, 1]), np.zeros(2),
                            np.array([0.0, 1.0]), 12.0, np.pi / 4)
    acc, on = iafb_command(info, np.zeros((2, 2)), 0.9, 0.5)
    assert on.all()
    rate = info.f0 + info.fx * acc[:, 0] + info.fy * acc[:, 1]
    np.testing.assert_allclose(rate, 0.5 * (0.9 - info.il))


def test_iafb_rays_without_city_is_course_keeping():
    b, o = make_batch([[0, 0, 50.0]], [[10.0, 0, 0]], state_cols=fresh_state(IafbGuidance, 1))
    ck = o.acc_cmd.copy()
    make(IafbGuidance, city=None).decide(b, o)
    np.testing.assert_array_equal(o.acc_cmd, ck)
    assert o.mode[0] == 0
    assert b.state["il"][0] == 1.0


def test_iafb_rays_in_the_engine_path_matches_wall_corner_at_psi_zero():
    pos = np.array([[-80.0, 0.0, 50.0], [-50.0, -10.0, 50.0]])
    vel = np.array([[10.0, 0, 0], [6.0, 0, 0]])
    outs = []
    for model in ("rays", "wall_corner"):
        b, o = make_batch(pos, vel, state_cols=fresh_state(IafbGuidance, 2))
        make(IafbGuidance, city=WallGeometry.paper_wall(), info_model=model).decide(b, o)
        outs.append(b.state["il"].copy())
    np.testing.assert_allclose(outs[0], outs[1], atol=2e-3)


@pytest.mark.parametrize(
    ("name", "params"),
    [("iafb", None), ("iafb", {"info_model": "wall_corner"}), ("avoidance", None), ("none", None)],
)
def test_engine_conformance_suite(name, params):
    testing = pytest.importorskip("airspace.testing")
    report = testing.check_guidance(CLASSES[name], params, sizes=(0, 1, 300), timing_m=None)
    assert report is not None


def test_scenario_defaults_come_from_the_context_and_explicit_params_win():
    sep = SeparationContext(horizontal_m=250.0, vertical_m=40.0, lookahead_s=35.0)
    for cls in (IafbGuidance, AvoidanceGuidance):
        e = make(cls, ctx_separation=sep, defaults="scenario").eff
        assert (e.r0_m, e.vertical_window_m, e.tcpa_max_s) == (250.0, 40.0, 35.0)
        assert e.avoid_command == "progress"
        e = make(cls, ctx_separation=sep, defaults="scenario", r0_m=80.0, tcpa_max_s=9.0,
                 avoid_command="paper").eff
        assert (e.r0_m, e.vertical_window_m, e.tcpa_max_s) == (80.0, 40.0, 9.0)
        assert e.avoid_command == "paper"
        e = make(cls, defaults="paper", vertical_window_m=20.0).eff
        assert (e.r0_m, e.vertical_window_m, e.tcpa_max_s) == (45.0, 20.0, None)
    # a hand-built context without a separation sees the schema's defaults
    e = make(AvoidanceGuidance, defaults="scenario").eff
    assert (e.r0_m, e.vertical_window_m, e.tcpa_max_s) == (300.0, 60.0, 60.0)


def test_progress_command_is_the_closest_input_to_course_keeping_meeting_the_risk_rate():
    # one intruder ahead, slightly left, head-on: Eq. 22 (reference 0) against the progress
    # variant (reference: course keeping); both meet c . a <= d, the latter at least change
    ck = np.array([[0.3, -0.2, 0.0]])
    args = ([[0, 0, 50.0]], [[10.0, 0, 0]], [0], [[150.0, 10.0, 50.0]], [[-10.0, 0, 0]])
    b, o = make_batch(*args, state_cols=fresh_state(AvoidanceGuidance, 1), acc_ck=ck)
    make(AvoidanceGuidance, avoid_command="paper").decide(b, o)
    paper = o.acc_cmd[0, :2].copy()
    b, o = make_batch(*args, state_cols=fresh_state(AvoidanceGuidance, 1), acc_ck=ck)
    make(AvoidanceGuidance, avoid_command="progress", progress_speed_ratio=0.0).decide(b, o)
    prog = o.acc_cmd[0, :2].copy()
    assert AvoidanceGuidance.modes[o.mode[0]] == "avoid"
    rc = risk_constraints(np.array([[150.0, 10.0]]), np.array([[-20.0, 0.0]]), 45.0)
    c, d = rc.c[0], rc.d[0]
    assert c @ paper == pytest.approx(d, rel=1e-9)  # Eq. 22 meets it with equality
    assert c @ prog == pytest.approx(d, rel=1e-9)  # course keeping alone does not meet it
    assert c @ ck[0, :2] > d
    # the change from course keeping is along c (the minimum-norm change), of the least size
    delta = prog - ck[0, :2]
    assert abs(delta[0] * c[1] - delta[1] * c[0]) < 1e-12 * np.linalg.norm(c) * np.linalg.norm(delta)
    assert np.linalg.norm(delta) == pytest.approx((c @ ck[0, :2] - d) / np.linalg.norm(c))
    # with a course-keeping command of zero the two variants are the same (Eq. 22)
    b, o = make_batch(*args, state_cols=fresh_state(AvoidanceGuidance, 1), acc_ck=np.zeros((1, 3)))
    make(AvoidanceGuidance, avoid_command="progress", progress_speed_ratio=0.0).decide(b, o)
    np.testing.assert_allclose(o.acc_cmd[0, :2], paper, rtol=1e-12)


def test_progress_command_keeps_course_keeping_when_it_already_lowers_the_risk_enough():
    # course keeping already turns hard away from the CPA point: nothing to add
    args = ([[0, 0, 50.0]], [[10.0, 0, 0]], [0], [[150.0, 10.0, 50.0]], [[-10.0, 0, 0]])
    rc = risk_constraints(np.array([[150.0, 10.0]]), np.array([[-20.0, 0.0]]), 45.0)
    ck = np.zeros((1, 3))
    ck[0, :2] = 3.0 * rc.d[0] / (rc.c[0] @ rc.c[0]) * rc.c[0]  # three times the needed rate
    b, o = make_batch(*args, state_cols=fresh_state(AvoidanceGuidance, 1), acc_ck=ck)
    make(AvoidanceGuidance, avoid_command="progress", progress_speed_ratio=0.0).decide(b, o)
    np.testing.assert_allclose(o.acc_cmd[0, :2], ck[0, :2], rtol=1e-12)
    assert AvoidanceGuidance.modes[o.mode[0]] == "avoid"


def test_progress_floor_stops_deceleration_below_the_ratio_of_the_reference_speed():
    # an intruder ahead, to the right, slower: Eq. 22 decelerates (pass behind); at 4 m/s with
    # a 10 m/s reference and ratio 0.5 the floor (5 m/s) asks for +0.5 m/s^2 instead
    args = ([[0, 0, 50.0]], [[4.0, 0, 0]], [0], [[60.0, -10.0, 50.0]], [[-1.0, 3.0, 0]])
    b, o = make_batch(*args, state_cols=fresh_state(AvoidanceGuidance, 1), acc_ck=np.zeros((1, 3)))
    make(AvoidanceGuidance, avoid_command="paper").decide(b, o)
    assert o.acc_cmd[0, 0] < 0.0 and o.mode[0] == 1
    b, o = make_batch(*args, state_cols=fresh_state(AvoidanceGuidance, 1), acc_ck=np.zeros((1, 3)))
    make(AvoidanceGuidance, avoid_command="progress", progress_speed_ratio=0.5).decide(b, o)
    assert o.acc_cmd[0, 0] == pytest.approx(0.5 * (5.0 - 4.0))
