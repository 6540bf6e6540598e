"""``airspace plot``: what the figure says (title, colours, density, panels) on a real run."""

from __future__ import annotations

import json

import shutil

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from matplotlib.collections import LineCollection, PolyCollection
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
from typer.testing import CliRunner

from airspace.city.plot import figure_run, plot_run
from airspace.cli import app
from airspace.errors import AssetError


@pytest.fixture
def fig_of(run_dir, run_city):
    figs = []

    def make(d=run_dir, **kw):
        f = figure_run(d, run_city, **kw)
        figs.append(f)
        return f

    yield make
    for f in figs:
        plt.close(f)


def _tracks(ax):
    return [c for c in ax.collections if isinstance(c, LineCollection)]


def _rows(run_dir, fleet=None):
    tr = pq.read_table(run_dir / "trajectories.parquet").to_pandas()
    if fleet:
        tr = tr[tr.fleet == fleet]
    return len(tr) - tr.agent_id.nunique()  # segments between consecutive samples of a flight


def test_title_names_world_guidance_per_fleet_aircraft_and_duration(fig_of, run_dir):
    fig = fig_of()
    title = fig._suptitle.get_text()
    traj = pq.read_table(run_dir / "trajectories.parquet", columns=["agent_id"])
    flights = len(set(traj.column("agent_id").to_pylist()))
    peak = json.loads((run_dir / "manifest.json").read_text())["summary"]["peak_airborne"]
    assert title.startswith(f"view: {flights} flights (up to {peak} airborne) in 60 s simulated")
    assert "traffic (10 x ec135): avoidance" in title
    assert "east (1 x ec135): none" in title
    assert "west (1 x ec135): none" in title


def test_plan_and_altitude_panels_carry_every_segment_with_units(fig_of, run_dir, run_city):
    fig = fig_of()
    plan, alt = fig.axes[0], fig.axes[1]
    assert plan.get_xlabel().endswith("[m] (city frame)")
    assert plan.get_ylabel() == "y north [m]"
    assert alt.get_xlabel() == "time t [s]"
    assert alt.get_ylabel() == "altitude z [m]"
    n = _rows(run_dir)
    assert [len(c.get_segments()) for c in _tracks(plan)] == [n]
    assert [len(c.get_segments()) for c in _tracks(alt)] == [n]
    # colour by altitude: the segment values are altitudes, the colour bar says so
    assert "altitude z [m]" in [a.get_ylabel() for a in fig.axes[3:]]
    vals = _tracks(plan)[0].get_array()
    z = pq.read_table(run_dir / "trajectories.parquet").column("z_m").to_numpy()
    assert z.min() - 1e-3 <= vals.min()
    assert vals.max() <= z.max() + 1e-3
    # buildings, one polygon each; a scale bar
    polys = [c for c in plan.collections if isinstance(c, PolyCollection)
             and len(c.get_paths()) == run_city.building_count]  # fmt: skip
    assert len(polys) == 1
    assert any(isinstance(a, AnchoredSizeBar) for a in plan.artists)
    texts = " ".join(t.get_text() for t in fig.axes[2].texts)
    assert "losses of separation" in texts
    assert "per flight hour" in texts


def test_colour_by_guidance_has_a_legend_entry_per_plugin(fig_of):
    fig = fig_of(color_by="guidance")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "guidance: avoidance" in labels
    assert "guidance: none" in labels
    assert "altitude z [m]" not in [a.get_ylabel() for a in fig.axes[3:]]


def test_fleet_filter_keeps_that_fleets_tracks_and_events(fig_of, run_dir):
    fig = fig_of(fleets=["east"])
    assert [len(c.get_segments()) for c in _tracks(fig.axes[0])] == [_rows(run_dir, "east")]
    assert fig.axes[0].get_legend() is not None
    texts = " ".join(t.get_text() for t in fig.axes[2].texts)
    assert "fleets east" in texts


def test_many_losses_of_separation_become_a_density_layer(fig_of, run_dir, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    rng = np.random.default_rng(1)
    n = 300
    ev = pa.table({"t_s": rng.uniform(0, 60, n), "kind": ["los_start"] * n,
                   "agent_a": np.zeros(n, np.int64), "agent_b": np.ones(n, np.int64),
                   "x_m": rng.normal(200, 50, n), "y_m": rng.normal(-100, 50, n),
                   "z_m": np.full(n, 200.0)})  # fmt: skip
    pq.write_table(ev, d / "events.parquet")
    fig = fig_of(d)
    hexes = [c for c in fig.axes[0].collections
             if isinstance(c, PolyCollection) and c.get_array() is not None]  # fmt: skip
    assert len(hexes) == 1
    counts = hexes[0].get_array()
    assert counts.sum() == n
    assert counts.min() >= 1
    assert "losses of separation per hexagon" in [a.get_ylabel() for a in fig.axes[3:]]
    # few events stay rings; no events asked: neither
    fig2 = fig_of(events=["nmac"])
    assert not any(c.get_array() is not None and isinstance(c, PolyCollection)
                   for c in fig2.axes[0].collections)  # fmt: skip
    assert not any("loss of separation" in t.get_text()
                   for t in fig2.axes[0].get_legend().get_texts())  # fmt: skip


def test_errors_name_the_option(run_dir, run_city, tmp_path):
    with pytest.raises(AssetError, match="--fleet: no fleet 'nope'"):
        figure_run(run_dir, run_city, fleets=["nope"])
    with pytest.raises(AssetError, match="--events: unknown kind 'crash'"):
        figure_run(run_dir, run_city, events=["crash"])
    with pytest.raises(AssetError, match="--color"):
        figure_run(run_dir, run_city, color_by="speed")
    res = CliRunner().invoke(app, ["plot", str(run_dir), "--fleet", "nope", "--out",
                                   str(tmp_path / "p.png")])  # fmt: skip
    assert res.exit_code == 2
    assert res.stderr.count("\n") == 1
    assert "--fleet" in res.stderr
    res = CliRunner().invoke(app, ["plot", str(run_dir), "--out", str(tmp_path / "p.png"),
                                   "--color", "guidance", "--events", "none"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_plot_run_writes_atomically(run_dir, run_city, tmp_path):
    out = plot_run(run_dir, tmp_path / "a" / "plot.png", run_city, dpi=60)
    assert out.is_file()
    assert not list(out.parent.glob("*.partial*"))
