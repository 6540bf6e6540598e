"""The page's data: positions through the city projection, flights, events, decimation, CLI."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from airspace.cli import app
from airspace.view import export
from airspace.view.export import DECKGL_VERSION, build_payload, decimate, write_view


def _dec(s, dtype):
    return np.frombuffer(base64.b64decode(s), dtype=dtype)


def test_positions_round_trip_through_the_city_projection(run_dir, run_city):
    pay, n = build_payload(run_dir, run_city, max_points=0)
    tr = pq.read_table(run_dir / "trajectories.parquet").to_pandas()
    tr = tr.sort_values(["agent_id", "t_s"], kind="stable").reset_index(drop=True)
    pos = _dec(pay["points"]["pos"], np.float32).reshape(-1, 3).astype(np.float64)
    lon0, lat0 = pay["origin"]
    xy = run_city.from_latlon(pos[:, 1] + lat0, pos[:, 0] + lon0)
    assert n["drawn"] == n["recorded"] == len(tr)
    # float32 degree offsets are ~1e-6 m per m of offset; the frame is 2 km across
    np.testing.assert_allclose(xy[:, 0], tr["x_m"], atol=0.05)
    np.testing.assert_allclose(xy[:, 1], tr["y_m"], atol=0.05)
    np.testing.assert_allclose(pos[:, 2], tr["z_m"], atol=1e-3)
    t = _dec(pay["points"]["t"], np.float32)
    np.testing.assert_allclose(t, tr["t_s"], atol=1e-4)
    v = _dec(pay["points"]["v"], np.float32)
    np.testing.assert_allclose(v, np.sqrt(tr.vx_mps**2 + tr.vy_mps**2 + tr.vz_mps**2), rtol=1e-5)
    # one flight per agent; its slice starts where the agent's rows start
    starts = _dec(pay["flights"]["start"], np.int32)
    assert pay["flights"]["ids"] == sorted(tr.agent_id.unique().tolist())
    assert (tr.agent_id.to_numpy()[starts] == np.array(pay["flights"]["ids"])).all()
    fleets = [pay["names"]["fleet"][k] for k in _dec(pay["flights"]["fleet"], np.uint8)]
    assert fleets.count("east") == fleets.count("west") == 1
    guid = dict(zip(fleets, [pay["names"]["guidance"][k]
                             for k in _dec(pay["flights"]["guidance"], np.uint8)], strict=False))
    assert guid["traffic"] == "avoidance"
    assert guid["east"] == "none"
    assert set(pay["names"]["aircraft"]) >= {"ec135"}


def test_events_are_the_safety_events_in_time_order(run_dir, run_city):
    pay, _ = build_payload(run_dir, run_city)
    ev = pq.read_table(run_dir / "events.parquet").to_pandas()
    want = ev[ev.kind.isin(["los_start", "nmac", "collision", "ground_collision"])]
    e = pay["events"]
    assert e["n"] == len(want) > 0
    t = _dec(e["t"], np.float32)
    assert (np.diff(t) >= 0).all()
    kinds = sorted(e["kinds"][k] for k in _dec(e["kind"], np.uint8))
    assert kinds == sorted(want.kind.astype(str))
    # the head-on pair (east, west) loses separation: one of the events names both
    ids = pq.read_table(run_dir / "agents.parquet").to_pandas().set_index("fleet").agent_id
    pair = {int(ids["east"]), int(ids["west"])}
    assert any({a, b} == pair for a, b in zip(e["a"], e["b"], strict=True))


def test_buildings_and_camera(run_dir, run_city):
    pay, n = build_payload(run_dir, run_city)
    assert n["buildings"] == run_city.building_count == len(pay["buildings"])
    b = pay["buildings"][0]
    assert b["h"] == pytest.approx(run_city.heights_m[0] - run_city.base_m[0], abs=0.01)
    ring = np.array(b["p"][0])
    lon0, lat0 = pay["origin"]
    xy = run_city.from_latlon(ring[:, 1] + lat0, ring[:, 0] + lon0)
    fp = np.asarray(run_city.footprints[0].exterior.coords)[:, :2]
    np.testing.assert_allclose(xy, fp, atol=0.01)
    cam = pay["camera"]  # inside the city, on the traffic
    cx, cy = run_city.from_latlon(np.array([cam["lat"]]), np.array([cam["lon"]]))[0]
    assert abs(cx) < 1000
    assert abs(cy) < 1000
    assert 400 < cam["span_m"] < 4000


def test_decimate_keeps_every_kth_the_last_and_mode_changes():
    agent = np.array([0] * 10 + [1] * 5)
    mode = np.zeros(15, int)
    mode[6] = 1  # a mode change on agent 0 (and back at 7)
    keep, k = decimate(agent, mode, max_points=5)
    assert k == 3
    assert keep.tolist() == [0, 3, 6, 7, 9, 10, 13, 14]
    assert decimate(agent, mode, 0)[0].tolist() == list(range(15))
    assert decimate(agent, mode, 100)[1] == 1


def test_decimated_page_keeps_each_flight_end_to_end(run_dir, run_city):
    full, _ = build_payload(run_dir, run_city, max_points=0)
    dec, n = build_payload(run_dir, run_city, max_points=200)
    assert n["stride"] > 1
    assert n["drawn"] < n["recorded"]
    assert dec["flights"]["ids"] == full["flights"]["ids"]
    assert dec["t0"] == full["t0"]
    assert dec["t1"] == full["t1"]


def test_page_is_one_offline_file(run_dir, run_city, tmp_path):
    st = write_view(run_dir, tmp_path / "v.html", run_city)
    page = st.path.read_text()
    assert st.bytes == st.path.stat().st_size
    assert f"deck.gl {DECKGL_VERSION}" in page
    bundle = (Path(export.__file__).parent / "vendor" / f"deckgl-{DECKGL_VERSION}.min.js")
    assert bundle.read_text() in page  # inlined whole
    own = page.replace(bundle.read_text(), "")
    # the page's own markup loads nothing from elsewhere
    assert not re.search(r"<(script|link|img|iframe)[^>]*(src|href)=", own)
    assert own.count("<script") == 3
    data = page.split('<script id="data" type="application/json">')[1].split("</script>")[0]
    assert json.loads(data)["tiles"] is None
    assert not (tmp_path / "v.html.partial").exists()


def test_cli_view_and_its_errors(run_dir, tmp_path):
    cli = CliRunner()
    out = tmp_path / "page.html"
    res = cli.invoke(app, ["view", str(run_dir), "--out", str(out), "--tiles",
                           "https://tile.example.org/{z}/{x}/{y}.png"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert out.is_file()
    assert "tile.example.org/{z}/{x}/{y}.png" in out.read_text()
    assert "flights" in res.stderr
    res = cli.invoke(app, ["view", str(tmp_path), "--out", str(out)])
    assert res.exit_code == 2
    assert res.stderr.strip().count("\n") == 0
    assert "manifest.json" in res.stderr
    res = cli.invoke(app, ["view", str(run_dir), "--tiles", "https://tiles.example.org/a.png"])
    assert res.exit_code == 2
    assert "--tiles" in res.stderr
