"""Tests of the mvp plugin: resolution, symmetry, resume after CPA, priority, conformance."""

from __future__ import annotations

import numpy as np
import pytest
from airspace_guidance_mvp import Mvp, mvp_velocity_change

from airspace.guidance.protocol import SOURCE_COOPERATIVE, SeparationContext
from airspace.testing import BoxCity, batch_from_states, check_guidance, simulate

COURSE, RESOLVE, HOLD = (Mvp.modes.index(m) for m in ("course", "resolve", "hold"))
# the zone defaults to the scenario's separation; a hand-built context has the schema defaults
R_H, H_HALF = SeparationContext().horizontal_m, SeparationContext().vertical_m
VERTICAL_ONLY = {"horizontal": False, "vertical": True}


def _head_on(z0=300.0, z1=300.0, y1=0.0, speed=40.0, gap=4000.0):
    pos = np.array([[0.0, 0.0, z0], [gap, y1, z1]])
    vel = np.array([[speed, 0.0, 0.0], [-speed, 0.0, 0.0]])
    return pos, vel


def _separations(traj, i=0, j=1):
    dh = np.linalg.norm(traj.pos[:, i, :2] - traj.pos[:, j, :2], axis=1)
    dz = np.abs(traj.pos[:, i, 2] - traj.pos[:, j, 2])
    return dh, dz


def test_conformance_default():
    check_guidance(Mvp)


@pytest.mark.parametrize(
    "params",
    [{"vertical": True}, VERTICAL_ONLY, {"priority_rules": False, "sources": 2}],
)
def test_conformance_variants(params):
    check_guidance(Mvp, params, timing_m=None)


@pytest.mark.parametrize("params", [{}, {"vertical": True}])
def test_head_on_is_resolved_to_the_protected_radius(params):
    pos, vel = _head_on()
    traj = simulate(Mvp, params, pos=pos, vel=vel, duration_s=100.0, dt_s=0.5)
    dh, dz = _separations(traj)
    assert dh.min() >= R_H  # horizontal resolution alone reaches r_h
    assert not ((dh < R_H) & (dz < H_HALF)).any()
    assert (traj.mode[0] == RESOLVE).all()


def test_vertical_only_resolution_reaches_the_half_height():
    pos, vel = _head_on()
    traj = simulate(Mvp, VERTICAL_ONLY, pos=pos, vel=vel, duration_s=100.0, dt_s=0.5)
    dh, dz = _separations(traj)
    assert np.allclose(traj.pos[:, :, 1], 0.0)  # no lateral manoeuvre
    assert dz[dh.argmin()] >= H_HALF
    assert traj.pos[dh.argmin(), 0, 2] > traj.pos[dh.argmin(), 1, 2]  # lower eid climbs on a tie


def test_symmetric_pair_gets_symmetric_manoeuvres():
    pos, vel = _head_on(gap=3000.0)
    traj = simulate(Mvp, {"vertical": True}, pos=pos, vel=vel, duration_s=60.0, dt_s=0.5)
    centre = pos.mean(axis=0)
    a, b = traj.pos[:, 0] - centre, traj.pos[:, 1] - centre
    assert np.allclose(a[:, :2], -b[:, :2], atol=1e-6)  # point symmetric in the plane
    assert np.allclose(a[:, 2], -b[:, 2], atol=1e-6)  # and mirror symmetric vertically
    assert np.allclose(traj.acc_cmd[:, 0, :2], traj.acc_cmd[:, 1, :2])  # same body commands
    assert (traj.acc_cmd[traj.mode[:, 0] == RESOLVE, 0, 1] <= 1e-12).all()  # both turn right
    assert traj.pos[-1, 0, 1] < 0.0 < traj.pos[-1, 1, 1]


def test_resumes_route_only_after_cpa():
    pos, vel = _head_on(gap=3000.0, y1=40.0)
    traj = simulate(Mvp, {"vertical": False}, pos=pos, vel=vel, duration_s=150.0, dt_s=0.5)
    dh, _ = _separations(traj)
    k_cpa = int(dh.argmin())
    first = int(np.flatnonzero(traj.mode[:, 0] == RESOLVE)[0])
    assert (traj.mode[first : k_cpa - 2, 0] != COURSE).all()  # no resume before CPA
    # the pair stays "resolving" until its CPA clears clear_factor x the zone: here (the
    # resolution puts it at 1.05 x) that is until the CPA itself, one episode
    assert (traj.mode[first:k_cpa, 0] == RESOLVE).all()
    assert (traj.mode[k_cpa + 2 :, 0] == COURSE).all()  # resumed right after CPA
    # Back toward the route: the heading error to the waypoint shrinks after CPA.
    heading = np.arctan2(traj.vel[:, 0, 1], traj.vel[:, 0, 0])
    assert abs(heading[-1]) < 0.2 * abs(heading[k_cpa])
    # Without the hysteresis (clear at the zone itself, no minimum time) the resolution is
    # dropped for a hold as soon as the CPA reaches the zone edge (BlueSky's behaviour).
    plain = {"vertical": False, "clear_factor": 1.0, "min_resolve_s": 0.0}
    traj = simulate(Mvp, plain, pos=pos, vel=vel, duration_s=150.0, dt_s=0.5)
    assert (traj.mode[first:k_cpa, 0] == HOLD).any()  # resolved, then held


def test_priority_flight_keeps_course_and_the_other_gives_way():
    pos, vel = _head_on()
    traj = simulate(Mvp, pos=pos, vel=vel, duration_s=100.0, dt_s=0.5,
                    priority=np.array([1, 0]))  # fmt: skip
    assert (traj.mode[:, 0] == COURSE).all()  # the Doctor-heli ignores lower priority
    assert np.allclose(traj.pos[:, 0, 1:], [0.0, 300.0])
    assert (traj.mode[:, 1] == RESOLVE).any()
    dh, dz = _separations(traj)
    assert not ((dh < R_H) & (dz < H_HALF)).any()  # the other resolves alone
    # Without priority rules both manoeuvre again.
    traj = simulate(Mvp, {"priority_rules": False}, pos=pos, vel=vel, duration_s=20.0, dt_s=0.5,
                    priority=np.array([1, 0]))  # fmt: skip
    assert (traj.mode == RESOLVE).any(axis=0).all()


def test_no_downward_resolution_near_rooftops():
    pos, vel = _head_on(z0=100.0, z1=105.0)
    traj = simulate(Mvp, VERTICAL_ONLY, pos=pos, vel=vel, duration_s=60.0, dt_s=0.5,
                    floor_m=np.array([70.0, 0.0]))  # fmt: skip
    # Row 0 is below and would be pushed down, but it is only 30 m above the rooftops: it
    # climbs to keep min_clearance_m (50 m) instead, and the pair still separates vertically.
    assert traj.pos[:, 0, 2].min() >= 100.0 - 1e-6
    assert traj.pos[-1, 0, 2] > 110.0
    dh, dz = _separations(traj)
    assert dz[dh.argmin()] >= H_HALF


def test_resolution_climbs_over_buildings_on_the_new_path():
    # Head-on at 120 m; 150 m blocks stand 100 m either side of the track around the CPA, where
    # the horizontal resolution (both turn right, ~150 m) takes the aircraft. With the city the
    # resolvers climb over them; without it they fly into them.
    pos, vel = _head_on(z0=120.0, z1=120.0, gap=3000.0)
    blocks = [[1200.0, -700.0, 1800.0, -100.0, 150.0], [1200.0, 100.0, 1800.0, 700.0, 150.0]]
    tower = BoxCity(blocks)
    for city, clears in ((None, False), (tower, True)):
        traj = simulate(Mvp, {"vertical": False}, pos=pos, vel=vel, duration_s=60.0, dt_s=0.5,
                        city=city)  # fmt: skip
        roof = tower.roof_height(traj.pos[:, :, :2].reshape(-1, 2)).reshape(-1, 2)
        inside = traj.pos[:, :, 2] < roof
        assert inside.any() != clears


def test_sources_filter():
    pos, vel = _head_on()
    kw = {
        "pos": pos,
        "vel": vel,
        "duration_s": 10.0,
        "dt_s": 0.5,
        "cooperative": np.array([True, False]),
    }
    traj = simulate(Mvp, **kw)  # visual tracks are used by default
    assert (traj.mode[:, 0] == RESOLVE).any()
    traj = simulate(Mvp, {"sources": SOURCE_COOPERATIVE}, **kw)
    assert (traj.mode[:, 0] == COURSE).all()  # row 0 sees row 1 only visually: ignored


def test_velocity_change_moves_cpa_to_the_zone_edge():
    # Intruder 2 km ahead, closing at 80 m/s, predicted miss 50 m to the left.
    d = np.array([[2000.0, 50.0, 0.0]])
    vr = np.array([[-80.0, 0.0, 0.0]])
    t_cpa = np.array([25.0])
    dv = mvp_velocity_change(d, vr, t_cpa, np.array([20.0]), r_m=150.0, h_m=30.0,
                             tcpa_min_s=1.0, dcpa_min_m=10.0,
                             own_climbs_on_tie=np.array([True]))  # fmt: skip
    # New relative velocity -> new miss distance about the (corrected) radius.
    vr_new = vr - dv
    t_new = -(d[0, :2] @ vr_new[0, :2]) / (vr_new[0, :2] @ vr_new[0, :2])
    miss = np.linalg.norm(d[0, :2] + vr_new[0, :2] * t_new)
    assert 150.0 - 1e-6 <= miss <= 160.0
    assert dv[0, 1] < 0.0  # away from the intruder's side
    assert dv[0, 2] > 0.0  # co-altitude tie: the own aircraft (climbs_on_tie) is pushed up


def test_hand_built_batch_with_no_conflicts_keeps_course():
    pos = np.array([[0.0, 0.0, 300.0], [0.0, 5000.0, 300.0]])
    vel = np.array([[40.0, 0.0, 0.0], [40.0, 0.0, 0.0]])
    batch, out = batch_from_states(pos, vel, state_columns=Mvp.state_columns)
    ck = out.acc_cmd.copy()
    Mvp(Mvp.Params(), None).decide(batch, out)
    assert np.array_equal(out.acc_cmd, ck)
    assert (out.mode == COURSE).all()
    assert (batch.state["reso_eids"] == -1).all()


def test_entry_point_resolves_to_the_class():
    from importlib.metadata import entry_points

    from airspace.guidance.registry import load

    if not [ep for ep in entry_points(group="airspace.guidance") if ep.name == "mvp"]:
        pytest.skip("airspace-guidance-mvp is not installed (pip install -e plugins/...)")
    assert load("mvp") is Mvp


@pytest.mark.parametrize("params", [{}, {"vertical": True}])
def test_eight_aircraft_superconflict_has_no_loss_of_separation(params):
    n = 8
    ang = np.arange(n) * 2.0 * np.pi / n
    pos = np.column_stack([-2500.0 * np.cos(ang), -2500.0 * np.sin(ang), np.full(n, 300.0)])
    vel = np.column_stack([40.0 * np.cos(ang), 40.0 * np.sin(ang), np.zeros(n)])
    traj = simulate(Mvp, params, pos=pos, vel=vel, duration_s=150.0, dt_s=0.5)
    p = traj.pos
    dh = np.linalg.norm(p[:, :, None, :2] - p[:, None, :, :2], axis=-1)
    dz = np.abs(p[:, :, None, 2] - p[:, None, :, 2])
    i, j = np.triu_indices(n, 1)
    assert not ((dh < R_H) & (dz < H_HALF))[:, i, j].any()
    assert (traj.mode[-1] == COURSE).all()  # everyone resumed


@pytest.mark.parametrize(
    ("params", "share"), [({}, 0.15), ({"vertical": True}, 0.1)]  # BlueSky's / with vertical
)
def test_dense_random_traffic_loses_far_fewer_separations(params, share):
    rng = np.random.default_rng(3)
    n = 40
    psi, speed = rng.uniform(-np.pi, np.pi, n), rng.uniform(20.0, 60.0, n)
    vel = np.column_stack([speed * np.cos(psi), speed * np.sin(psi), np.zeros(n)])
    centre = np.column_stack([rng.uniform(-500.0, 500.0, (n, 2)), rng.uniform(280.0, 320.0, n)])
    pos = centre - vel * rng.uniform(30.0, 90.0, n)[:, None]  # all cross a 1 km core
    traj = simulate(Mvp, params, pos=pos, vel=vel, duration_s=180.0, dt_s=0.5, v_ref_mps=speed)
    i, j = np.triu_indices(n, 1)

    def lost(p):
        dh = np.linalg.norm(p[:, i, :2] - p[:, j, :2], axis=-1)
        return ((dh < R_H) & (np.abs(p[:, i, 2] - p[:, j, 2]) < H_HALF)).any(axis=0).sum()

    straight = pos[None] + vel[None] * traj.t_s[:, None, None]  # unmitigated: straight lines
    assert lost(straight) > 50
    assert lost(traj.pos) <= share * lost(straight)
    # nobody is slowed below the resolution speed floor (15 m/s; every v_ref is above it)
    assert np.hypot(traj.vel[..., 0], traj.vel[..., 1]).min() >= 15.0 - 1e-6
    # the control: without the floor the superposition slows some aircraft far below it
    traj = simulate(Mvp, {**params, "min_speed_mps": 0.0}, pos=pos, vel=vel, duration_s=180.0,
                    dt_s=0.5, v_ref_mps=speed)  # fmt: skip
    assert np.hypot(traj.vel[..., 0], traj.vel[..., 1]).min() < 12.0


def test_conformance_with_a_city():
    rng = np.random.default_rng(1)
    lo = rng.uniform(-20_000.0, 20_000.0, (60, 2))
    boxes = np.column_stack(
        [lo, lo + rng.uniform(300.0, 3000.0, (60, 2)), rng.uniform(10, 400, 60)]
    )
    check_guidance(Mvp, city=BoxCity(boxes), sizes=(0, 1, 300), timing_m=None)


def test_route_reference_resolves_a_pair_and_returns_to_course():
    """``reference: route`` (the change taken about the route velocity) still resolves a pair
    to the protected radius and flies back onto its course afterwards."""
    pos, vel = _head_on(gap=3000.0, y1=40.0)
    traj = simulate(Mvp, {"reference": "route"}, pos=pos, vel=vel, duration_s=150.0, dt_s=0.5)
    dh, dz = _separations(traj)
    assert dh.min() >= R_H
    assert (traj.mode[:, 0] == RESOLVE).any()
    heading = np.arctan2(traj.vel[:, 0, 1], traj.vel[:, 0, 0])
    k_cpa = int(dh.argmin())
    assert abs(heading[-1]) < 0.2 * np.abs(heading[: k_cpa + 1]).max()
