"""The Python API: same tables as the CLI, stepping in pieces equals one run, README example."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import airspace
from airspace.cli import app

ROOT = Path(__file__).resolve().parents[2]

SMALL = """\
city: {kind: procedural, seed: 3, extent_m: [2000, 2000]}
run: {duration_s: 30, dt_s: 0.1, seed: 5, record_every_s: 1.0}
fleets:
  - name: traffic
    count: 12
    routes: {kind: random, min_length_m: 500, max_length_m: 1800, cruise_speed_mps: 40}
"""
TABLES = ("trajectories", "events", "agents", "encounters")


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("api") / "small.yaml"
    p.write_text(SMALL)
    return p


@pytest.fixture(scope="module")
def one_run(small):
    return airspace.run(small)


def test_run_gives_the_same_tables_as_the_cli(small, one_run, tmp_path):
    out = tmp_path / "cli"
    r = CliRunner().invoke(app, ["run", str(small), "--out", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    assert one_run.summary.status == "complete"
    assert one_run.agents.num_rows > 0
    assert one_run.trajectories.num_rows > 0
    for name in TABLES:
        on_disk = pq.read_table(out / f"{name}.parquet")
        mem = one_run.tables[name]
        assert mem.schema.equals(on_disk.schema, check_metadata=False), name
        assert mem.equals(on_disk), name
        assert on_disk.schema.metadata[b"airspace.config_sha256"] == (
            mem.schema.metadata[b"airspace.config_sha256"])  # fmt: skip
    assert one_run.manifest["config_sha256"] == one_run.agents.schema.metadata[
        b"airspace.config_sha256"].decode()  # fmt: skip


def test_out_writes_the_tables_it_returns(small, one_run, tmp_path):
    res = airspace.run(small, out=tmp_path / "r")
    lazy = airspace.run(small, out=tmp_path / "lazy", in_memory=False)
    assert lazy.tables == {}  # nothing held until asked for
    for name in TABLES:
        assert pq.read_table(tmp_path / "r" / f"{name}.parquet").equals(res.table(name))
        assert lazy.table(name).equals(one_run.table(name)), name
    assert res.manifest["status"] == "complete" == lazy.manifest["status"]


def test_stepping_in_pieces_gives_the_tables_of_one_run(small, one_run):
    sim = airspace.Simulation(small)
    assert sim.t_s == 0.0
    assert sim.n_steps == 300
    sim.step()
    sim.step(99)
    assert sim.t_s == pytest.approx(10.0)
    now = sim.states()
    # the current states are the trajectory rows recorded at this time (record_every_s = 1)
    mid = sim.result()
    assert mid.summary.status == "running"
    traj = mid.trajectories
    at = traj.filter(pc.equal(traj["t_s"], now["t_s"][0]))
    assert now.num_rows == at.num_rows == mid.summary.peak_airborne > 0
    assert now.equals(at)
    assert set(now.column_names) >= {"x_m", "y_m", "z_m", "vx_mps", "heading_deg", "t_s"}
    assert pc.max(traj["t_s"]).as_py() == pytest.approx(10.0)
    # a result in the middle changes nothing: step on in uneven pieces to the end
    for n in (37, 1, 150, 10**6):
        sim.step(n)
    assert sim.done
    assert sim.t_s == pytest.approx(30.0)
    sim.step(5)  # past the end: nothing happens
    assert sim.t_s == pytest.approx(30.0)
    fin = sim.result()
    assert fin.summary.status == "complete"
    for name in TABLES:
        assert fin.table(name).equals(one_run.table(name)), name
    for k in ("agents", "flight_hours", "los_events", "arrivals", "peak_airborne"):
        assert getattr(fin.summary, k) == getattr(one_run.summary, k), k


def test_overrides_apply_to_a_loaded_scenario(small, one_run):
    scn = airspace.load(small)
    same = airspace.run(scn)
    assert same.agents.equals(one_run.agents)
    other = airspace.run(scn, overrides=["run.seed=9"])
    direct = airspace.run(small, overrides=["run.seed=9"])
    assert other.manifest["config_sha256"] == direct.manifest["config_sha256"]
    assert other.trajectories.equals(direct.trajectories)
    assert not np.array_equal(other.agents["route_length_m"].to_numpy(),
                              one_run.agents["route_length_m"].to_numpy())  # fmt: skip


def test_bad_override_is_a_located_config_error(small):
    from airspace.errors import ConfigError

    with pytest.raises(ConfigError, match=r"run\.dt_s"):
        airspace.load(small, ["run.dt_s=-1"])


def test_import_airspace_stays_cheap():
    code = ("import sys, airspace; airspace.load; "
            "print(sorted(m for m in ('numba', 'airspace.runner', 'pyarrow', 'trimesh') "
            "if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.strip()  # fmt: skip
    assert out == "[]"


def test_readme_api_example_runs(monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(# Python API example.*?)```", text, re.S)
    assert len(blocks) == 1, "README must hold exactly one '# Python API example' block"
    monkeypatch.chdir(ROOT)
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    assert ns["res"].summary.status == "complete"
    assert ns["sim"].t_s > 0
