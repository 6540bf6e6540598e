"""The wind feature: air-relative flight, the wind triangle, the profiles, the ``wind:`` spec."""

from __future__ import annotations

import json
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from airspace import runner
from airspace.cli import app
from airspace.config import schema
from airspace.systems.air import AirMass, fly
from airspace.wind.field import WindField
from airspace.wind.spec import WindSpec

# Two aircraft on straight legs (2 L long, 1.6 km by default) at 30 m/s airspeed, 100 m up,
# then a landing: one flies east along y = 0, one west along y = 1000.
PAIR = """\
city: {{kind: none, extent_m: [6000, 6000]}}
run: {{duration_s: {duration}, seed: 1, record_every_s: 0.5}}
{wind}
fleets:
  - {{name: e, count: 1, guidance: none, replace_on_arrival: false,
     routes: {{kind: explicit, start_m: [-{L}, 0, 100], start_speed_mps: 30,
              start_heading_deg: 0, waypoints: [[{L}, 0, 100, 30], [{L}, 0, 0, 0]]}}}}
  - {{name: w, count: 1, guidance: none, replace_on_arrival: false,
     routes: {{kind: explicit, start_m: [{L}, 1000, 100], start_speed_mps: 30,
              start_heading_deg: 180, waypoints: [[-{L}, 1000, 100, 30],
                                                  [-{L}, 1000, 0, 0]]}}}}
"""


def _run(tmp_path, wind: str, duration: float = 100.0, name: str = "o", half_m: int = 800):
    p = tmp_path / f"{name}.yaml"
    p.write_text(PAIR.format(wind=wind, duration=duration, L=half_m))
    s = runner.run(schema.load(p), tmp_path / name)
    read = {t: pq.read_table(tmp_path / name / f"{t}.parquet")
            for t in ("trajectories", "agents", "events")}  # fmt: skip
    return s, read


def _still(n: int):
    """Arrays of n aircraft for ``fly``: pos, vel, heading, wind, acc, envelope, flown."""
    return (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)),
            np.full(n, 72.0), np.full(n, 7.6), np.full(n, 7.6), np.zeros(n))  # fmt: skip


def test_uncontrolled_aircraft_drift_with_the_air():
    # no command: an aircraft hovering in the air mass moves exactly with the wind, a moving one
    # at its air velocity plus the wind; the velocity through the air is kept
    w = WindField(WindSpec(speed_mps=7.0, from_deg=300.0))
    wind_v = np.array([-7.0 * np.sin(np.deg2rad(300)), -7.0 * np.cos(np.deg2rad(300)), 0.0])
    pos, vel, hd, wind, acc, vmax, climb, desc, flown = _still(2)
    pos[:] = [[100.0, -50.0, 120.0], [0.0, 0.0, 300.0]]
    v_air = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    wind[:] = wind_v  # already flying in the wind
    vel[:] = v_air + wind_v  # over the ground
    p0 = pos.copy()
    dt, steps = 0.1, 600
    for i in range(steps):
        fly(w, i * dt, pos, vel, hd, wind, acc, dt, vmax, climb, desc, flown)
    t = steps * dt
    np.testing.assert_allclose(pos, p0 + (v_air + wind_v) * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vel, v_air + wind_v, rtol=0, atol=1e-12)  # over the ground
    np.testing.assert_allclose(wind, np.tile(wind_v, (2, 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(flown, np.linalg.norm((v_air + wind_v) * t, axis=1), rtol=1e-9)
    assert hd[1] == 0.0  # the heading is the air velocity's: no turn without a command


def test_a_spawned_aircraft_meets_the_air_trimmed():
    # its wind is zero (not yet moved by the air): the spawn velocity is over the ground and
    # stays so; its nose turns into the wind at once; from then on the air velocity is kept
    w = WindField(WindSpec(speed_mps=10.0, from_deg=0.0))  # toward -y
    pos, vel, hd, wind, acc, vmax, climb, desc, flown = _still(1)
    pos[0] = [0.0, 0.0, 100.0]
    vel[0] = [30.0, 0.0, 0.0]
    fly(w, 0.0, pos, vel, hd, wind, acc, 0.1, vmax, climb, desc, flown)
    np.testing.assert_allclose(vel[0], [30.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pos[0], [3.0, 0.0, 100.0], atol=1e-12)
    assert hd[0] == pytest.approx(np.arctan2(10.0, 30.0))  # crabbed into the wind from the north
    np.testing.assert_allclose(wind[0], [0.0, -10.0, 0.0])
    fly(w, 0.1, pos, vel, hd, wind, acc, 0.1, vmax, climb, desc, flown)  # held: straight on
    np.testing.assert_allclose(pos[0], [6.0, 0.0, 100.0], atol=1e-12)


def test_still_air_is_the_integrator_itself():
    from airspace.kernels import dynamics

    rng = np.random.default_rng(3)
    a = _still(50)
    a[0][:] = rng.uniform(-1e3, 1e3, (50, 3))
    a[1][:] = rng.uniform(-30, 30, (50, 3))
    a[4][:] = rng.uniform(-2, 2, (50, 3))
    b = tuple(x.copy() for x in a)
    fly(AirMass(), 0.0, *a[:4], a[4], 0.1, *a[5:])
    dynamics.integrate(b[0], b[1], b[2], b[4], 0.1, b[5], b[6], b[7], b[8])
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


def test_shear_profiles_match_their_formulas():
    east = dict(speed_mps=10.0, from_deg=270.0, ref_height_m=10.0)
    power = WindField(WindSpec(**east, profile="power", exponent=0.25))
    log = WindField(WindSpec(**east, profile="log", roughness_m=0.1))
    uni = WindField(WindSpec(**east))
    z = np.array([-5.0, 0.0, 0.05, 10.0, 40.0, 100.0, 160.0])
    pos = np.c_[np.zeros_like(z), np.zeros_like(z), z]
    # power: 10 (z/10)^0.25: 40 m -> 10 sqrt(2), 160 m -> 20; zero at and below the ground
    np.testing.assert_allclose(power.sample(pos, 0.0)[:, 0],
                               [0, 0, 10 * 0.005**0.25, 10, 10 * 2**0.5, 10 * 10**0.25, 20],
                               rtol=1e-12)  # fmt: skip
    # log: 10 ln(z/0.1)/ln(100): 100 m -> 15, 10 m -> 10; zero below the roughness length
    np.testing.assert_allclose(log.sample(pos, 0.0)[:, 0],
                               [0, 0, 0, 10, 10 * np.log(400) / np.log(100), 15,
                                10 * np.log(1600) / np.log(100)], rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(uni.sample(pos, 5.0)[:, 0], 10.0, rtol=0)
    for f in (power, log, uni):  # from the west: toward +x only
        w = f.sample(pos, 0.0)
        assert np.all(w[:, 1] == 0.0) and np.all(w[:, 2] == 0.0)


def test_gusts_are_seeded_frozen_turbulence_of_the_given_strength():
    spec = WindSpec(speed_mps=5.0, from_deg=180.0, gusts={"std_mps": 2.0, "length_m": 200.0})
    a = WindField(spec, np.random.default_rng(1))
    b = WindField(spec, np.random.default_rng(1))
    c = WindField(spec, np.random.default_rng(2))
    rng = np.random.default_rng(0)
    pos = np.c_[rng.uniform(-2e4, 2e4, (20000, 2)), np.full(20000, 100.0)]
    wa = a.sample(pos, 3.0)
    assert np.array_equal(wa, b.sample(pos, 3.0))  # same stream, same gusts
    assert not np.array_equal(wa, c.sample(pos, 3.0))
    gust = wa[:, :2] - [0.0, 5.0]  # the mean blows north (from the south)
    assert np.abs(gust.mean(axis=0)).max() < 0.3
    np.testing.assert_allclose(gust.std(axis=0), 2.0, rtol=0.25)
    # frozen: carried along with the mean wind
    moved = pos + np.array([0.0, 5.0, 0.0]) * 40.0
    np.testing.assert_allclose(a.sample(moved, 43.0), wa, atol=1e-9)
    assert np.abs(a.sample(pos, 43.0) - wa).max() > 0.5  # a fixed point feels them change


def test_crosswind_route_is_tracked_over_the_ground_by_crabbing(tmp_path):
    # 10 m/s from the north at the cruise height (a power-law profile, weaker below) across
    # legs flown at 30 m/s: both flights land on their pads, the ground track points at the
    # waypoint and the nose into the wind by asin(10/30); the unimpeded baseline flies the same
    # wind, so a flight alone has no delay
    wind = "wind: {speed_mps: 10, from_deg: 0, profile: power, ref_height_m: 100}"
    s, t = _run(tmp_path, wind, 130.0)
    assert s.arrivals == 2 and s.collisions == 0
    for a in t["agents"].to_pylist():
        assert a["arrived"]
        assert a["delay_s"] == pytest.approx(0.0, abs=1e-9)
        assert a["extra_distance_m"] == pytest.approx(0.0, abs=1e-6)
    tr = t["trajectories"].to_pandas()
    for fleet, y0, sign in (("e", 0.0, 1.0), ("w", 1000.0, -1.0)):
        g = tr[tr.fleet == fleet]
        ahead = sign * g.x_m  # the slowing to the pad starts about 670 m before it
        cruise = g[(ahead > -300.0) & (ahead < 100.0) & (g.t_s > 20.0)]
        assert len(cruise) > 15
        # it meets the wind trimmed (crabbed) at its departure and holds the route's line
        off = np.abs(g.y_m.to_numpy() - y0)
        assert off.max() < 15.0  # the most on the descent into the weaker wind near the pad
        assert np.abs(cruise.y_m - y0).max() < 3.0
        end = g[g.t_s == g.t_s.max()].iloc[0]
        arrive_m = schema.CourseKeeping().arrive_radius_m  # landed within it of the pad
        assert np.hypot(end.x_m - sign * 800.0, end.y_m - y0) < arrive_m
        track = np.rad2deg(np.arctan2(cruise.vy_mps, cruise.vx_mps))
        to_wp = np.rad2deg(np.arctan2(y0 - cruise.y_m, sign * 800.0 - cruise.x_m))
        assert np.abs((track - to_wp + 180) % 360 - 180).max() < 1.0
        # the wind triangle: nose minus track = asin(crosswind / airspeed), into the wind
        nose = (cruise.heading_deg - track + 180) % 360 - 180
        crab = np.rad2deg(np.arcsin(10.0 * np.cos(np.deg2rad(track)) / 30.0))
        np.testing.assert_allclose(nose.to_numpy(), crab, atol=1.0)
        assert np.all(sign * nose > 18.0)
        np.testing.assert_allclose(cruise.airspeed_mps, 30.0, atol=0.05)
        np.testing.assert_allclose(cruise.wind_y_mps, -10.0, atol=1e-3)
        assert np.all(cruise.wind_x_mps == 0.0)
        # the landing: hovering over the pad into the (weaker, low) wind
        low = g[g.t_s > g.t_s.max() - 1.0]
        wind = np.hypot(low.wind_x_mps, low.wind_y_mps)
        assert np.all(low.ground_speed_mps < 1.0) and np.all(wind > 3.0)  # sinking in shear
        np.testing.assert_allclose(low.airspeed_mps, wind, atol=1.0)


def test_ground_speed_downwind_exceeds_upwind_by_twice_the_wind(tmp_path):
    # 4 km legs: the slowing to the pad starts 1.2 km before it downwind, 0.4 km upwind
    s, t = _run(tmp_path, "wind: {speed_mps: 8, from_deg: 270}", duration=115.0, half_m=2000)
    tr = t["trajectories"].to_pandas()
    cruise = tr[(np.abs(tr.x_m) < 500.0) & (tr.t_s > 10.0)]
    assert set(cruise.fleet) == {"e", "w"}
    gs = cruise.groupby("fleet").ground_speed_mps
    assert gs.min()["e"] > 37.8 and gs.max()["e"] < 38.2  # 30 + 8 east, downwind
    assert gs.min()["w"] > 21.8 and gs.max()["w"] < 22.2  # 30 - 8 west, upwind
    assert gs.mean()["e"] - gs.mean()["w"] == pytest.approx(16.0, abs=0.1)
    np.testing.assert_allclose(cruise.airspeed_mps, 30.0, atol=0.05)  # the same airspeed
    np.testing.assert_allclose(np.hypot(cruise.vx_mps, cruise.vy_mps), cruise.ground_speed_mps,
                               rtol=1e-5)  # fmt: skip
    # what leaves the process says what it is: units on the new columns, the wind in the
    # manifest
    sch = t["trajectories"].schema
    for name in ("airspeed_mps", "ground_speed_mps", "wind_x_mps", "wind_y_mps"):
        assert sch.field(name).metadata[b"unit"] == b"m/s", name
    man = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert man["config"]["wind"]["speed_mps"] == 8.0
    assert man["config"]["wind"]["from_deg"] == 270.0


def test_calm_wind_section_changes_nothing(tmp_path):
    _, a = _run(tmp_path, "", duration=30.0, name="none")
    _, b = _run(tmp_path, "wind: {speed_mps: 0, from_deg: 90, profile: power}", duration=30.0,
                name="calm")  # fmt: skip
    for name in ("trajectories", "agents", "events"):
        assert a[name].equals(b[name]), name
    assert "airspeed_mps" not in a["trajectories"].column_names


@pytest.mark.parametrize(
    ("text", "line", "path", "msg"),
    [
        ("wind: {speed_mps: -3}\n", "1", "wind.speed_mps", "greater than or equal to 0"),
        ("wind:\n  speed_mps: 5\n  from_deg: 360\n", "3", "wind.from_deg", "less than 360"),
        ("wind:\n  speed_mps: 5\n  sped_mps: 5\n", "3", "wind.sped_mps", "unknown key"),
        ("wind: {profile: logarithmic}\n", "1", "wind.profile", "log"),
        ("wind:\n  profile: log\n  roughness_m: 20\n", "1", "wind",
         "roughness_m must be below ref_height_m"),
        ("wind:\n  gusts: {std_mps: 2, lenght_m: 5}\n", "2", "wind.gusts.lenght_m",
         "unknown key"),
    ],
)  # fmt: skip
def test_bad_wind_input_is_one_located_line(tmp_path, text, line, path, msg):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    r = CliRunner().invoke(app, ["validate", str(p)])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1, r.output
    m = re.match(rf"{re.escape(str(p))}:(?P<line>\d+):\d+: (?P<path>\S+): (?P<msg>.*)", lines[0])
    assert m, lines[0]
    assert (m["line"], m["path"]) == (line, path), lines[0]
    assert msg in m["msg"], lines[0]
    assert "Traceback" not in r.output
