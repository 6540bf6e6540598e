"""``airspace world`` commands and the plan-view plot."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import trimesh
from typer.testing import CliRunner

from airspace.city.plot import plot_run
from airspace.errors import AssetError

from .conftest import WORLDS

runner = CliRunner()


def app():
    from airspace.city.cli import world_app

    return world_app


def test_info_json():
    res = runner.invoke(app(), ["info", str(WORLDS / "helsinki.yaml"), "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["building_count"] == 446
    assert d["defaults_applied"] == 279
    assert d["height_m"]["max"] == 70.0
    assert d["triangle_count"] == 25284
    assert len(d["helipads"]) == 3
    assert set(d["height_m"]) == {"min", "median", "p90", "max"}


def test_info_table_and_errors(tmp_path):
    res = runner.invoke(app(), ["info", str(WORLDS / "helsinki.yaml")])
    assert res.exit_code == 0 and "446" in res.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("city:\n  kind: boxes\n")
    res = runner.invoke(app(), ["info", str(bad)])
    assert res.exit_code == 2
    assert "city.boxes" in res.output


def test_export_glb(tmp_path):
    out = tmp_path / "h.glb"
    res = runner.invoke(app(), ["export", str(WORLDS / "helsinki.yaml"), "--glb", str(out)])
    assert res.exit_code == 0, res.output
    scene = trimesh.load(out)
    meta = scene.metadata["airspace"]
    assert meta["origin"]["lat_deg"] == pytest.approx(60.1716)
    assert meta["up_axis"] == "y"
    mesh = scene.to_mesh()
    assert len(mesh.faces) == 25284
    assert mesh.bounds[1, 1] == pytest.approx(70.0)  # y is up in glTF


def write_run(run_dir, n_agents=5, n_t=50):
    t = np.repeat(np.arange(n_t) * 1.0, n_agents)
    aid = np.tile(np.arange(n_agents), n_t)
    x = -800 + 30 * t + 50 * aid
    y = 200 * np.sin(t / 10 + aid)
    z = np.full_like(t, 80.0)
    pq.write_table(pa.table({"t_s": t, "agent_id": aid, "x_m": x, "y_m": y, "z_m": z}),
                   run_dir / "trajectories.parquet")
    ev = pa.table({
        "t_s": [3.0, 5.0, 9.0, 12.0],
        "kind": ["los_start", "nmac", "collision", "other"],
        "agent_a": [0, 1, 2, 3], "agent_b": [1, 2, -1, 4],
        "x_m": [0.0, 100.0, 200.0, 300.0], "y_m": [0.0, 50.0, -50.0, 0.0],
    })
    pq.write_table(ev, run_dir / "events.parquet")


def test_plot_run(tmp_path, helsinki):
    write_run(tmp_path)
    out = plot_run(tmp_path, tmp_path / "plan.png", helsinki)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    # Without a city and without events.
    (tmp_path / "events.parquet").unlink()
    assert plot_run(tmp_path, tmp_path / "bare.png", None).is_file()


def test_plot_run_errors(tmp_path):
    with pytest.raises(AssetError, match="trajectories"):
        plot_run(tmp_path, tmp_path / "x.png", None)
