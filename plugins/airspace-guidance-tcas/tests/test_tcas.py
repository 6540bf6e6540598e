"""Encounter tests of the tcas plugin, in closed loop with airspace.testing.simulate."""

from __future__ import annotations

import numpy as np
import pytest
from airspace_guidance_tcas import (
    INTENT_EQUIPPED,
    INTENT_RA_DOWN,
    INTENT_RA_UP,
    Tcas,
    decode_intent,
)

from airspace.guidance import FT, G0, NM
from airspace.testing import BoxCity, batch_from_states, check_guidance, simulate

MODES = {name: i for i, name in enumerate(Tcas.modes)}
RA_MODES = [i for name, i in MODES.items() if name.startswith("ra_")]
ALIM_SL3 = 300 * FT
RA_TAU_SL3 = 15.0
RA_DMOD_SL3 = 0.20 * NM
DT = 0.5


STANDARD = {"sensitivity": "standard"}  # these encounters check the TCAS II levels


def _sim(params=None, **kw):
    """simulate() with the standard TCAS II sensitivity levels (plus ``params``)."""
    return simulate(Tcas, {**STANDARD, **(params or {})}, **kw)


def _pair(z0=300.0, z1=300.0, v0=(40.0, 0.0, 0.0), v1=(-40.0, 0.0, 0.0), x1=3000.0, y1=0.0):
    pos = np.array([[0.0, 0.0, z0], [x1, y1, z1]])
    return pos, np.array([v0, v1], dtype=float)


def _cpa_index(traj, i=0, j=1):
    d = np.linalg.norm(traj.pos[:, i, :2] - traj.pos[:, j, :2], axis=1)
    return int(d.argmin())


def _first_ra(traj, row):
    ra = np.flatnonzero(traj.state["ra_sense"][:, row] != 0)
    return int(ra[0]) if ra.size else None


def _tau_mod(traj, k, dmod=RA_DMOD_SL3):
    s = traj.pos[k, 0, :2] - traj.pos[k, 1, :2]
    v = traj.vel[k, 0, :2] - traj.vel[k, 1, :2]
    return (dmod**2 - s @ s) / (s @ v)


def test_conformance_default():
    check_guidance(Tcas)


@pytest.mark.parametrize(
    "params",
    [
        {"ra_below_1000ft_agl": False},
        {"priority_first": False, "max_reversals": 0, "report_ta": False},
    ],
)
def test_conformance_variants(params):
    check_guidance(Tcas, params, timing_m=None)


@pytest.mark.parametrize("weaken", [True, False])
def test_head_on_fires_at_ra_tau_with_complementary_senses_and_reaches_alim(weaken):
    pos, vel = _pair()
    traj = _sim({"weaken": weaken}, pos=pos, vel=vel, duration_s=80.0, dt_s=DT)
    k0, k1 = _first_ra(traj, 0), _first_ra(traj, 1)
    assert k0 is not None
    assert k0 == k1
    assert _tau_mod(traj, k0) <= RA_TAU_SL3 < _tau_mod(traj, k0 - 1)
    assert traj.mode[k0 - 1].tolist() == [MODES["ta"]] * 2  # a TA came first
    # Exact co-altitude tie: the master (lower eid) climbs, the other descends.
    assert traj.state["ra_sense"][k0].tolist() == [1, -1]
    assert (traj.intent[k0] & 3).tolist() == [INTENT_RA_UP & 3, INTENT_RA_DOWN & 3]
    assert decode_intent(traj.intent[k0])[1].tolist() == [1, -1]
    kc = _cpa_index(traj)
    assert abs(traj.pos[kc, 0, 2] - traj.pos[kc, 1, 2]) >= ALIM_SL3
    strengths = set(traj.state["ra_strength"][:, 0].tolist())
    assert (1 in strengths) == weaken  # weakened to level off once ALIM is assured
    # Clear of conflict after CPA, then back to the cleared altitude.
    assert (traj.mode[-1] == MODES["course"]).all()
    assert np.allclose(traj.pos[-1, :, 2], 300.0, atol=5.0)


def test_pilot_response_delay_and_acceleration():
    pos, vel = _pair()
    traj = _sim(pos=pos, vel=vel, duration_s=60.0, dt_s=DT)
    k0 = _first_ra(traj, 0)
    delay = round(5.0 / DT)
    assert np.allclose(traj.vel[: k0 + delay + 1, :, 2], 0.0)  # nothing happens for 5 s
    assert traj.acc_cmd[k0 + delay, 0, 2] > 0.0 > traj.acc_cmd[k0 + delay, 1, 2]
    in_ra = traj.state["ra_sense"] != 0
    strength = traj.state["ra_strength"]
    k_change = k0 + int(np.flatnonzero(strength[k0:, 0] != strength[k0, 0])[0])
    assert np.abs(traj.acc_cmd[k0:k_change, :, 2]).max() <= 0.25 * G0 + 1e-9  # initial response
    assert np.abs(traj.acc_cmd[:, :, 2][in_ra]).max() <= 0.35 * G0 + 1e-9  # weakening
    assert np.abs(traj.vel[:, :, 2][in_ra]).max() <= 1500 * FT / 60 + 1e-6  # no increase RA


def test_crossing_picks_non_crossing_senses():
    pos = np.array([[-1600.0, 0.0, 300.0], [0.0, -1600.0, 330.0]])
    vel = np.array([[40.0, 0.0, 0.0], [0.0, 40.0, 0.0]])
    traj = _sim(pos=pos, vel=vel, duration_s=70.0, dt_s=DT)
    k0 = _first_ra(traj, 0)
    assert k0 is not None
    assert traj.state["ra_sense"][k0 + 1].tolist() == [-1, 1]  # lower descends, upper climbs
    kc = _cpa_index(traj)
    assert traj.pos[kc, 1, 2] - traj.pos[kc, 0, 2] >= ALIM_SL3


def test_overtaking():
    pos, vel = _pair(z0=290.0, z1=300.0, v0=(60.0, 0.0, 0.0), v1=(25.0, 0.0, 0.0), x1=1500.0)
    traj = _sim(pos=pos, vel=vel, duration_s=90.0, dt_s=DT)
    k0 = _first_ra(traj, 0)
    assert k0 is not None
    assert _first_ra(traj, 1) is not None
    assert traj.state["ra_sense"][k0 + 1].tolist() == [-1, 1]
    kc = _cpa_index(traj)
    assert traj.pos[kc, 1, 2] - traj.pos[kc, 0, 2] >= 0.9 * ALIM_SL3


def test_vertical_chase_levels_off_the_climbing_intruder():
    # Same ground track 100 m apart (inside DMOD), intruder below climbing at 5 m/s.
    pos = np.array([[0.0, 0.0, 450.0], [0.0, 100.0, 250.0]])
    vel = np.array([[40.0, 0.0, 0.0], [40.0, 0.0, 5.0]])
    target = np.array([[1e5, 0.0, 450.0], [1e5, 100.0, 700.0]])  # the intruder wants to climb
    traj = _sim(pos=pos, vel=vel, duration_s=60.0, dt_s=DT, target=target,
                    envelope={"climb_max": 5.0})  # fmt: skip
    k0 = _first_ra(traj, 1)
    assert k0 is not None
    dz0 = traj.pos[k0, 0, 2] - traj.pos[k0, 1, 2]
    assert dz0 <= 600 * FT + 5.0  # fired on ZTHR, not earlier
    assert traj.state["ra_sense"][k0 + 1].tolist() == [1, -1]
    assert traj.mode[k0 + 1].tolist() == [MODES["ra_level_off"]] * 2  # preventive / level off
    dz = traj.pos[:, 0, 2] - traj.pos[:, 1, 2]
    assert dz.min() >= ALIM_SL3


def test_reversal_against_a_manoeuvring_unequipped_intruder():
    pos, vel = _pair(z0=320.0, z1=300.0)

    def intruder(t, pos, vel):  # climbs hard into the own aircraft's climb
        a = np.zeros((2, 3))
        a[1, 2] = 0.35 * G0 if t >= 24.0 and vel[1, 2] < 10.0 else 0.0
        return a

    traj = _sim(pos=pos, vel=vel, duration_s=60.0, dt_s=DT,
                    steered=np.array([True, False]), unsteered_acc=intruder)  # fmt: skip
    modes = traj.mode[:, 0]
    assert (traj.intent[:, 1] == 0).all()  # the unequipped intruder says nothing
    assert MODES["ra_climb"] in modes
    assert MODES["ra_increase_climb"] in modes
    assert traj.state["reversals"][:, 0].max() == 1
    k_rev = np.flatnonzero(traj.state["reversals"][:, 0] == 1)[0]
    assert traj.state["ra_sense"][k_rev, 0] == -1
    kc = _cpa_index(traj)
    assert traj.pos[kc, 1, 2] - traj.pos[kc, 0, 2] > 40.0  # the reversal crossed safely


def test_ta_only_below_1000ft_without_the_deviation():
    pos, vel = _pair(z0=200.0, z1=200.0)
    traj = _sim({"ra_below_1000ft_agl": False}, pos=pos, vel=vel, duration_s=50.0,
                    dt_s=DT)  # fmt: skip
    assert (traj.mode == MODES["ta"]).any()
    assert not np.isin(traj.mode, RA_MODES).any()
    assert np.allclose(traj.pos[:, :, 2], 200.0)
    # Above 1000 ft AGL the same encounter does get RAs.
    pos, vel = _pair(z0=400.0, z1=400.0)
    traj = _sim({"ra_below_1000ft_agl": False}, pos=pos, vel=vel, duration_s=50.0,
                    dt_s=DT)  # fmt: skip
    assert np.isin(traj.mode, RA_MODES).any()


def test_never_descends_into_rooftops():
    # Co-altitude head-on at 150 m; the slave (eid 2) has rooftops 110 m high below it.
    pos, vel = _pair(z0=150.0, z1=150.0)
    floor = np.array([0.0, 110.0])
    traj = _sim(pos=pos, vel=vel, duration_s=60.0, dt_s=DT, floor_m=floor)
    k0 = _first_ra(traj, 1)
    assert traj.state["ra_sense"][k0].tolist() == [1, -1]
    assert traj.mode[k0, 1] == MODES["ra_level_off"]  # downward sense, but no descent
    assert traj.pos[:, 1, 2].min() >= 150.0 - 1e-6
    kc = _cpa_index(traj)
    assert traj.pos[kc, 0, 2] - traj.pos[kc, 1, 2] >= 0.9 * ALIM_SL3


def test_floor_limited_master_climbs_and_the_slave_follows():
    # The master (eid 1) is below and would descend, but cannot: it climbs, the slave descends.
    pos, vel = _pair(z0=150.0, z1=165.0)
    floor = np.array([100.0, 0.0])
    traj = _sim(pos=pos, vel=vel, duration_s=60.0, dt_s=DT, floor_m=floor)
    sense = traj.state["ra_sense"]
    k0 = _first_ra(traj, 0)
    assert (sense[k0 + 2 :, 0] >= 0).all()
    assert sense[k0 + 2, 0] == 1
    both = (sense[:, 0] != 0) & (sense[:, 1] != 0)
    same = both & (sense[:, 0] == sense[:, 1])
    assert not (same[1:] & same[:-1]).any()  # never the same sense for two decisions
    assert (traj.pos[:, 0, 2] - floor[0] >= 50.0 - 1e-6).all()


@pytest.mark.parametrize(("priority", "priority_first", "climber"), [
    ((0, 1), True, 1), ((0, 1), False, 0), ((1, 0), True, 0),
])  # fmt: skip
def test_priority_flight_is_the_coordination_master(priority, priority_first, climber):
    pos, vel = _pair()
    traj = _sim({"priority_first": priority_first}, pos=pos, vel=vel, duration_s=40.0,
                    dt_s=DT, priority=np.array(priority))  # fmt: skip
    k0 = _first_ra(traj, 0)
    assert traj.state["ra_sense"][k0 + 1, climber] == 1
    assert traj.state["ra_sense"][k0 + 1, 1 - climber] == -1


def test_uses_cooperative_tracks_only():
    pos, vel = _pair()
    traj = _sim(pos=pos, vel=vel, duration_s=50.0, dt_s=DT,
                    cooperative=np.array([True, False]))  # fmt: skip
    # Row 0 sees the intruder only visually: no advisory. Row 1's transponder is off: standby.
    assert (traj.mode == MODES["course"]).all()
    assert (traj.intent[:, 0] == INTENT_EQUIPPED).all()
    assert (traj.intent[:, 1] == 0).all()


def test_decide_on_a_hand_built_batch_writes_only_vertical():
    pos, vel = _pair(x1=400.0)  # inside DMOD, co-altitude: immediate RA
    batch, out = batch_from_states(pos, vel, state_columns=Tcas.state_columns)
    ck = out.acc_cmd.copy()
    Tcas(Tcas.Params(), None).decide(batch, out)
    assert np.array_equal(out.acc_cmd[:, :2], ck[:, :2])  # horizontal: course keeping
    assert (batch.state["ra_sense"] != 0).all()


def test_coordination_never_same_sense_in_random_encounters():
    rng = np.random.default_rng(7)
    n_pairs = 60
    pos, vel, floor, prio = [], [], [], []
    for i in range(n_pairs):  # building the scenario, not the plugin: a loop is fine here
        center = np.array([i % 8 * 30_000.0, i // 8 * 30_000.0, rng.uniform(200.0, 500.0)])
        t_cpa = rng.uniform(35.0, 55.0)
        while True:  # closing at >= 40 m/s, so that the encounter starts >= 1.4 km apart
            speed = rng.uniform(20.0, 60.0, 2)
            psi = rng.uniform(-np.pi, np.pi, 2)
            v = np.column_stack([speed * np.cos(psi), speed * np.sin(psi), rng.uniform(-1, 1, 2)])
            if np.hypot(*(v[0, :2] - v[1, :2])) >= 40.0:
                break
        for side in (0, 1):
            miss = np.r_[rng.uniform(-150.0, 150.0, 2), rng.uniform(-40.0, 40.0)] * side
            pos.append(center + miss - v[side] * t_cpa)
            vel.append(v[side])
            floor.append(rng.choice([0.0, rng.uniform(0.0, center[2] - 170.0)]))
            prio.append(int(rng.random() < 0.2))
    eid = rng.permutation(2 * n_pairs) + 1
    traj = _sim(pos=np.array(pos), vel=np.array(vel), duration_s=90.0, dt_s=DT,
                    eid=eid, floor_m=np.array(floor), priority=np.array(prio))  # fmt: skip
    sense = traj.state["ra_sense"].reshape(-1, n_pairs, 2)
    both = (sense[..., 0] != 0) & (sense[..., 1] != 0)
    same = both & (sense[..., 0] == sense[..., 1])
    assert both.any(axis=0).mean() > 0.5  # most pairs had coordinated RAs
    assert not (same[1:] & same[:-1]).any()  # never the same sense beyond one decision
    p = traj.pos.reshape(-1, n_pairs, 2, 3)
    dh = np.linalg.norm(p[:, :, 0, :2] - p[:, :, 1, :2], axis=-1)
    dz = np.abs(p[:, :, 0, 2] - p[:, :, 1, 2])
    assert not ((dh < 500 * FT) & (dz < 100 * FT)).any()  # no NMAC
    z = traj.pos[..., 2].reshape(-1, n_pairs, 2)
    # RAs never descend into rooftops: clearance >= descend_stop_clearance_m (50 m), less a few
    # metres of discretisation (dt = 0.5 s).
    assert (z - np.array(floor).reshape(n_pairs, 2) >= 45.0).all()


def test_entry_point_resolves_to_the_class():
    from importlib.metadata import entry_points

    from airspace.guidance import load

    if not [ep for ep in entry_points(group="airspace.guidance") if ep.name == "tcas"]:
        pytest.skip("airspace-guidance-tcas is not installed (pip install -e plugins/...)")
    assert load("tcas") is Tcas


def test_no_descent_into_the_buildings_ahead_with_a_city():
    # Co-altitude head-on at 150 m; the slave (eid 2, westbound) would descend, but a 120 m block
    # lies on its track from x = 1300 m to x = 400 m. floor_m is 0: only the city shows it.
    pos, vel = _pair(z0=150.0, z1=150.0)
    block = BoxCity([[400.0, -50.0, 1300.0, 50.0, 120.0]])
    for city, hits in ((None, True), (block, False)):
        traj = _sim(pos=pos, vel=vel, duration_s=60.0, dt_s=DT, city=city)
        roof = block.roof_height(traj.pos[:, 1, :2])
        assert (traj.pos[:, 1, 2] < roof).any() == hits
    assert traj.state["ra_sense"][_first_ra(traj, 1), 1] == -1  # still the coordinated sense
    assert traj.pos[:, 1, 2].min() >= 150.0 - 1e-6  # ... flown as a level off


def test_conformance_with_a_city():
    rng = np.random.default_rng(1)
    lo = rng.uniform(-20_000.0, 20_000.0, (60, 2))
    boxes = np.column_stack(
        [lo, lo + rng.uniform(300.0, 3000.0, (60, 2)), rng.uniform(10, 400, 60)]
    )
    check_guidance(Tcas, city=BoxCity(boxes), sizes=(0, 1, 300), timing_m=None)
