"""BlueSky scenario import: parsing, units, reports, and the initial states of the imported run."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from airspace.cli import app
from airspace.components import Agent, Kinematics
from airspace.config import schema
from airspace.interop import bluesky as bs
from airspace.runner import build_world, run
from airspace.units import FT, KT

DATA = Path(__file__).parent / "data"
G = 9.80665


@dataclass
class Done:
    returncode: int
    stdout: str
    stderr: str


def cli(*args: str) -> Done:
    """The ``airspace`` command in this process (exit code, stdout, stderr)."""
    r = CliRunner().invoke(app, list(args))
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return Done(r.exit_code, r.stdout, r.stderr)


def _import(scn: Path, out: Path, *extra: str) -> Done:
    return cli("import-scn", str(scn), "-o", str(out), *extra)


# ------------------------------------------------------------------ units


def test_units_feet_flight_levels_and_coordinates():
    assert bs.parse_alt("FL100") == pytest.approx(10000 * FT)
    assert bs.parse_alt("fl015") == pytest.approx(1500 * FT)
    assert bs.parse_alt("2500") == pytest.approx(2500 * FT)
    assert bs.parse_coord("N52'30'00.0", "S") == pytest.approx(52.5)
    assert bs.parse_coord("W004'15'00", "W") == pytest.approx(-4.25)
    assert bs.parse_coord("-33.5", "S") == pytest.approx(-33.5)
    assert bs.parse_hdg("450") == pytest.approx(90.0)
    assert bs.parse_time("01:02:03.50") == pytest.approx(3723.5)
    with pytest.raises(bs.ArgError):
        bs.parse_alt("high")


def test_airspeeds_against_the_standard_atmosphere():
    # sea level: CAS = TAS; 250 KCAS at 10,000 ft is about 288 KTAS (ISA rule of thumb)
    assert bs.parse_spd("100", 0.0) == pytest.approx(100 * KT, rel=1e-7)
    assert 286 < bs.parse_spd("250", 10000 * FT) / KT < 291
    # Mach 0.8 at FL350 (ISA -54.3 C, a = 296.5 m/s): 237.2 m/s, written either way
    assert bs.parse_spd("M0.8", 35000 * FT) == pytest.approx(0.8 * 296.5, rel=2e-3)
    assert bs.parse_spd("0.8", 35000 * FT) == pytest.approx(bs.parse_spd("M0.8", 35000 * FT))
    # tas_to_cas inverts cas_to_tas
    h = np.array([0.0, 3000.0, 11000.0])
    assert bs.tas_to_cas(bs.cas_to_tas(120.0, h), h) == pytest.approx(120.0)


# ------------------------------------------------------------------ the file format


def test_lines_commands_comments_and_continuations(tmp_path):
    f = tmp_path / "a.scn"
    f.write_text("# header\n"
                 "00:00:01.50>CRE A1,EC35,60,25,90,1000,80 ; a1 alt fl20   # comment\n"
                 "0:00:02>  addwpt a1 60.01 , 25.01 ,,40 ;\\\n"
                 " DEL A1\n"
                 "garbage without time\n")  # fmt: skip
    report: list[str] = []
    cmds = bs.read_scn(f, report)
    assert [(c.t_s, c.name) for c in cmds] == [(1.5, "CRE"), (1.5, "A1"), (2.0, "ADDWPT"),
                                               (2.0, "DEL")]  # fmt: skip
    assert cmds[0].args == ["A1", "EC35", "60", "25", "90", "1000", "80"]
    assert cmds[2].args == ["a1", "60.01", "25.01", "", "40"]  # empty field kept
    assert cmds[1].where.endswith(":2:44")  # the second command of line 2
    assert report == [f"{f}:5:1: line: no HH:MM:SS.hh> time stamp; ignored"]


def test_unknown_commands_are_reported_once_each_with_their_line(tmp_path):
    out = tmp_path / "m.yaml"
    p = _import(DATA / "mixed.scn", out)
    assert p.returncode == 0, p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines == [
        f"{DATA / 'mixed.scn'}:11:13: WIND: not supported; ignored",
        f"{DATA / 'mixed.scn'}:13:13: DEST: cannot resolve the position 'EFHK' (give lat,lon "
        "or a DEFWPT name); ignored",
    ]
    assert out.exists()
    strict = _import(DATA / "mixed.scn", tmp_path / "s.yaml", "--strict")
    assert strict.returncode == 2
    assert "--strict: 2 command(s) not understood" in strict.stderr
    assert "Traceback" not in strict.stderr
    assert not (tmp_path / "s.yaml").exists()


def test_pcall_includes_with_relative_times_and_arguments(tmp_path):
    imp = bs.to_scenario(DATA / "main.scn")
    assert imp.report == []
    fl = {f["id"]: f for fleet in imp.scenario["fleets"] for f in fleet["routes"]["flights"]}
    assert sorted(fl) == ["MAIN", "PA", "PB", "QA", "QB"]
    assert [fl[k]["t_departure_s"] for k in ("PA", "PB", "QA", "QB")] == [10, 15, 30, 35]
    assert fl["PA"]["start_m"][2] == pytest.approx(1200 * FT)
    assert imp.scenario["run"]["duration_s"] == 120.0  # HOLD


def test_asas_and_reso_pick_the_guidance_plugin(tmp_path):
    def guidance(text):
        f = tmp_path / "g.scn"
        f.write_text("00:00:00.00>CRE A,EC35,60,25,0,1000,80\n" + text)
        imp = bs.to_scenario(f)
        return {fl["guidance"] for fl in imp.scenario["fleets"]}, imp.report

    assert guidance("00:00:00.00>ASAS ON\n00:00:00.00>RESO MVP\n") == ({"mvp"}, [])
    assert guidance("00:00:00.00>ASAS ON\n") == ({"none"}, [])  # detection only
    assert guidance("00:00:00.00>RESO MVP\n00:00:09.00>RESO OFF\n") == ({"none"}, [])
    g, rep = guidance("00:00:00.00>RESO SSD\n")
    assert g == {"none"} and "has no airspace plugin" in rep[0]


# ------------------------------------------------------------------ initial states


def _cre_lines(scn: Path) -> dict[str, tuple]:
    """Independent reading of the CRE lines: id -> (t, lat, lon, hdg, alt_m, cas or Mach)."""
    out = {}
    for line in scn.read_text().splitlines():
        line = line.split("#")[0]
        if ">" not in line:
            continue
        t, rest = line.split(">", 1)
        h, m, s = (float(v) for v in t.strip().split(":"))
        for cmd in rest.split(";"):
            if "," in cmd:
                parts = [p.strip() for p in cmd.split(",")]
                a = parts[0].split() + parts[1:]
            else:
                a = cmd.split()
            if a and a[0].upper() == "CRE":
                alt = a[6].upper()
                alt_m = float(alt[2:]) * 100 * FT if alt.startswith("FL") else float(alt) * FT
                out[a[1].upper()] = (3600 * h + 60 * m + s, _deg(a[3]), _deg(a[4]),
                                     float(a[5] or 0.0), alt_m, a[7])  # fmt: skip
    return out


def _deg(v: str) -> float:
    if v[0] in "NE":
        d, m, sec = (float(x) for x in v[1:].split("'"))
        return d + m / 60 + sec / 3600
    return float(v)


def _states_after_one_step(yaml_path: Path, overrides=(), until_s: float = 0.0):
    """Build the imported world and fly it; {flight id: (pos, vel, city)} as spawned.

    Each flight's state is read right after the SPAWN phase of the step it departs in, before
    guidance and integration change it; the steps run in full, as ``World.step`` does.
    """
    from airspace.ecs.schedule import Phase
    from airspace.city.city import City

    res = schema.load(yaml_path, list(overrides))
    world = build_world(res)
    city = world.resources[City]
    ids = [[fl.id for fl in fleet.routes.flights] for fleet in res.scenario.fleets]
    out: dict = {}
    seen: set = set()
    while True:
        for phase in Phase:
            for spec, stride in world.plan[phase]:
                if world.clock.step % stride == 0:
                    spec.fn(world)
            if phase is Phase.SPAWN:
                world.commands.apply_spawns(world.fleet)
                f = world.fleet
                k, a = f.view(Kinematics), f.view(Agent)
                for row in np.flatnonzero(~np.isin(f.eid, list(seen))):
                    seen.add(int(f.eid[row]))
                    fid = ids[a.fleet[row]][a.demand_slot[row]]
                    out[fid] = (k.pos[row].copy(), k.vel[row].copy(), city)
            elif phase is Phase.INTEGRATE:
                world.clock.step += 1
        world.commands.apply_despawns(world.fleet)
        assert np.isfinite(world.fleet.column("kinematics.pos")).all()
        if world.clock.t_s > until_s:
            return out


def _check_states(states, cre):
    from airspace.interop.geo import Frame

    assert set(states) == set(cre)
    for fid, (pos, vel, city) in states.items():
        _, lat, lon, hdg, alt, spd = cre[fid]
        ll = city.to_latlon(pos[:1], pos[1:2])[0]
        # position: metres on the ground from the CRE latitude/longitude
        dn = (ll[0] - lat) * 111_000.0
        de = (ll[1] - lon) * 111_000.0 * math.cos(math.radians(lat))
        assert math.hypot(dn, de) < 0.01, fid
        assert pos[2] == pytest.approx(alt, abs=1e-3), fid
        v = math.hypot(vel[0], vel[1])
        assert v == pytest.approx(bs.parse_spd(spd, alt), rel=1e-4), fid
        if v > 1.0:
            frame = Frame(city.origin[0], city.origin[1], 0.0, use_pyproj=False)
            trk = frame.true_track_deg(pos[0], pos[1], vel[0], vel[1])
            assert abs((trk - hdg + 180) % 360 - 180) < 0.01, fid


def test_initial_states_match_the_cre_lines_head_on_and_mixed(tmp_path):
    for name in ("headon", "mixed"):
        out = tmp_path / f"{name}.yaml"
        bs_out = _import(DATA / f"{name}.scn", out)
        assert bs_out.returncode == 0, bs_out.stderr
        cre = _cre_lines(DATA / f"{name}.scn")
        cre = {k: v for k, v in cre.items() if v[0] == 0.0}  # those that exist at t = 0
        _check_states(_states_after_one_step(out), cre)


def _big_scn(path: Path, n: int, seed: int = 5) -> None:
    rng = np.random.default_rng(seed)
    types = ["EC35", "EC135", "H145", "AS50", "R44", "MAVIC", "M600", "MP20", "A320", "B744"]
    lines = ["# generated converging and crossing traffic", "00:00:00.00>ASAS ON"]
    for i in range(n):
        typ = types[i % len(types)]
        lat, lon = 60.17 + rng.uniform(-0.05, 0.05), 24.94 + rng.uniform(-0.1, 0.1)
        heli = typ not in ("A320", "B744")
        alt = f"FL{rng.integers(5, 30):03d}" if i % 3 == 0 else f"{rng.integers(300, 3000)}"
        spd = rng.integers(60, 130) if heli else rng.integers(180, 300)
        if typ in ("MAVIC", "M600", "MP20"):
            spd, alt = rng.integers(10, 25), f"{rng.integers(100, 400)}"
        sep = ", " if i % 2 else ","
        lines.append(f"00:00:00.00>CRE UAM{i:03d}{sep}{typ}{sep}{lat:.6f}{sep}{lon:.6f}{sep}"
                     f"{rng.uniform(0, 360):.1f}{sep}{alt}{sep}{spd}")  # fmt: skip
        lines.append(f"00:00:00.00>DEST UAM{i:03d} {lat + rng.uniform(-0.03, 0.03):.6f} "
                     f"{lon + rng.uniform(-0.05, 0.05):.6f}")  # fmt: skip
    path.write_text("\n".join(lines) + "\n00:10:00.00>HOLD\n")


def test_three_hundred_cre_lines_with_dest(tmp_path):
    scn = tmp_path / "big.scn"
    _big_scn(scn, 300)
    out = tmp_path / "big.yaml"
    p = _import(scn, out, "--strict")
    assert p.returncode == 0, p.stderr
    res = schema.load(out)
    assert sum(len(f.routes.flights) for f in res.scenario.fleets) == 300
    # helicopters and drones get their table envelopes, airliners a generic fixed-wing one
    types = res.scenario.aircraft_types
    assert types["ec35"].v_max_mps == 72.0 and types["mavic"].v_max_mps == 20.0
    assert types["a320"].v_min_mps > 0 and types["a320"].turn_rate_max_dps == 3.0
    # every flight ends over its destination and then on the ground there
    for fleet in res.scenario.fleets:
        for fl in fleet.routes.flights:
            assert fl.waypoints[-1][2] == 0.0 and fl.waypoints[-1][:2] == fl.waypoints[-2][:2]
    _check_states(_states_after_one_step(out), _cre_lines(scn))


def test_circle_of_converging_aircraft_loses_separation_without_resolution(tmp_path):
    n, r_deg = 12, 0.02
    lines = ["00:00:00.00>ASAS ON"]
    for i in range(n):
        b = 360.0 * i / n
        lat = 60.17 + r_deg * math.cos(math.radians(b))
        lon = 24.94 + r_deg * math.sin(math.radians(b)) / math.cos(math.radians(60.17))
        lines.append(f"00:00:00.00>CRE C{i},EC35,{lat:.6f},{lon:.6f},{(b + 180) % 360:.3f},"
                     f"1000,100")  # fmt: skip
    lines.append("00:01:00.00>HOLD")
    scn = tmp_path / "circle.scn"
    scn.write_text("\n".join(lines) + "\n")
    out = tmp_path / "circle.yaml"
    assert _import(scn, out).returncode == 0
    _check_states(_states_after_one_step(out), _cre_lines(scn))
    res = schema.load(out, ["run.duration_s=45"])
    s = run(res, tmp_path / "run")
    assert s.los_events >= n  # everyone meets in the centre (2.2 km away, about 43 s)
    ev = pq.read_table(tmp_path / "run" / "events.parquet").to_pandas()
    los = ev[ev.kind == "los_start"]
    assert los.t_s.min() < 45.0


def test_timed_commands_reach_the_engine(tmp_path):
    out = tmp_path / "mixed.yaml"
    assert _import(DATA / "mixed.scn", out).returncode == 0
    res = schema.load(out, ["run.dt_s=0.1", "run.duration_s=60"])
    run(res, tmp_path / "run")
    tr = pq.read_table(tmp_path / "run" / "trajectories.parquet").to_pandas()
    ag = pq.read_table(tmp_path / "run" / "agents.parquet").to_pandas()
    by = dict(tuple(tr.groupby("fleet")))
    # AB14 (a drone) is deleted at 20 s; the airliner AB15 is created at 40 s
    assert ag[ag.fleet == "mavic"].t_end_s.iloc[0] == pytest.approx(20.0, abs=0.11)
    assert ag[ag.fleet == "b738"].t_departure_s.iloc[0] == pytest.approx(40.0, abs=0.11)
    # AB12: ALT FL30, then HDG 090 at 5 s: it ends flying east at 3000 ft
    ab12 = by["as50"].sort_values("t_s")
    last = ab12.iloc[-1]
    assert last.z_m == pytest.approx(3000 * FT, abs=2.0)
    assert abs(math.degrees(math.atan2(last.vy_mps, last.vx_mps))) < 3.0
    assert math.hypot(last.vx_mps, last.vy_mps) == pytest.approx(bs.parse_spd("70", 3000 * FT),
                                                                  rel=0.03)  # fmt: skip
    # AB13 passes its first ADDWPT (added at 10 s)
    wp = res.scenario.fleets[1].routes.flights[0].waypoints[1]
    ab13 = by["r44"]
    assert np.hypot(ab13.x_m - wp[0], ab13.y_m - wp[1]).min() < 80.0


def test_head_on_conflict_with_and_without_mvp(tmp_path):
    out = tmp_path / "h.yaml"
    assert _import(DATA / "headon.scn", out).returncode == 0
    res = schema.load(out, ["run.duration_s=40", "run.dt_s=0.1"])
    assert {f.guidance for f in res.scenario.fleets} == {"mvp"}
    assert res.scenario.separation.horizontal_m == pytest.approx(0.16 * 1852)
    assert res.scenario.separation.vertical_m == pytest.approx(200 * FT)
    none = run(schema.load(out, ["run.duration_s=40", "run.dt_s=0.1",
                                 "fleets.0.guidance=none", "fleets.1.guidance=none"]),
               tmp_path / "none")  # fmt: skip
    assert none.los_events == 1 and none.nmac_events == 1  # straight through each other
    # the NMAC goes to Google Earth as a time-stamped placemark where it happened
    etree = pytest.importorskip("lxml.etree")
    assert cli("export", str(tmp_path / "none"), "--format", "kml").returncode == 0
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    pm = [p for p in etree.parse(str(tmp_path / "none" / "traffic.kml")).findall(".//k:Placemark",
                                                                               ns)
          if (p.findtext("k:name", namespaces=ns) or "").startswith("nmac")]  # fmt: skip
    assert len(pm) == 1
    ev = pq.read_table(tmp_path / "none" / "events.parquet").to_pandas()
    nmac = ev[ev.kind == "nmac"].iloc[0]
    lon, lat, h = (float(v) for v in pm[0].findtext(".//k:coordinates", namespaces=ns).split(","))
    city = schema.load(out).scenario.city
    from airspace.city.geodesy import LocalProjection

    want = LocalProjection(city.origin.lat_deg, city.origin.lon_deg).to_latlon(
        np.array([nmac.x_m]), np.array([nmac.y_m]))[0]  # fmt: skip
    assert (lat, lon) == pytest.approx(tuple(want), abs=1e-7)
    assert h == pytest.approx(nmac.z_m, abs=0.01)
    when = pm[0].findtext(".//k:when", namespaces=ns)
    assert np.datetime64(when.rstrip("Z"), "ms") == np.datetime64("2026-01-01T00:00:00", "ms") + (
        np.timedelta64(round(nmac.t_s * 1000), "ms"))  # fmt: skip
    mvp = run(res, tmp_path / "mvp")
    a_none = pq.read_table(tmp_path / "none" / "agents.parquet").to_pandas()
    a_mvp = pq.read_table(tmp_path / "mvp" / "agents.parquet").to_pandas()
    assert a_mvp.min_separation_m.min() > a_none.min_separation_m.min() + 50.0
    assert mvp.nmac_events == 0


def test_vertical_speed_sets_the_climb_rate(tmp_path):
    """ALT with VS 500 ft/min climbs 1,000 ft in about two minutes; without VS much faster."""
    times = {}
    for vs in ("", "; VS A 500"):
        f = tmp_path / "vs.scn"
        f.write_text(f"00:00:00.00>CRE A,EC35,60.17,24.94,90,1000,100\n"
                     f"00:00:00.00>ALT A,2000 {vs}\n00:03:00.00>HOLD\n")  # fmt: skip
        y = tmp_path / "vs.yaml"
        assert _import(f, y, "--strict").returncode == 0
        run(schema.load(y, ["run.duration_s=160"]), tmp_path / "r")
        tr = pq.read_table(tmp_path / "r" / "trajectories.parquet").to_pandas()
        times[vs] = float(tr[tr.z_m > 1950 * FT].t_s.min())
    assert times[""] < 60.0  # the envelope's 7.6 m/s, after the course-keeping lag
    assert times["; VS A 500"] == pytest.approx(120.0, abs=15.0)
