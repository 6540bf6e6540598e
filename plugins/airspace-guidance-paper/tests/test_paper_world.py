"""``worlds/paper_wall.yaml`` in the engine agrees with the reference simulator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

WORLD = Path(__file__).resolve().parents[3] / "worlds" / "paper_wall.yaml"


def test_paper_world_validates_with_the_plugin_params():
    schema = pytest.importorskip("airspace.config.schema")
    resolved = schema.load(WORLD)
    p = resolved.plugin_params[0][0]
    assert p.info_model == "wall_corner"
    assert p.max_track_age_s == pytest.approx(0.03)
    assert [f.guidance for f in resolved.scenario.fleets] == ["iafb", "none"]


@pytest.mark.slow
def test_engine_minimum_distance_matches_the_reference(tmp_path):
    runner = pytest.importorskip("airspace.runner")
    schema = pytest.importorskip("airspace.config.schema")
    pq = pytest.importorskip("pyarrow.parquet")
    from airspace_guidance_paper.reference import Scenario, simulate

    # y0 = -40 (group B): its closest approach is at 23.2 s, so 24 s of flight suffice
    sets = [
        "fleets.0.routes.start_m=[-150, -40, 50]",
        "fleets.0.routes.waypoints=[[100000, -40, 50, 10]]",
        "run.duration_s=25",
        "run.record_every_s=0.1",
    ]
    runner.run(schema.load(WORLD, sets), tmp_path)
    t = pq.read_table(tmp_path / "trajectories.parquet").to_pydict()
    fleet = np.array(t["fleet"])
    xy = np.column_stack([t["x_m"], t["y_m"]])
    d_engine = np.linalg.norm(xy[fleet == "evader"] - xy[fleet == "intruder"], axis=1).min()
    ref = simulate("iafb", scenario=Scenario(y0_m=(-40.0,), t_end_s=24.0)).summary[0]
    assert ref["group"] == "B"
    # engine: exact-arc integrator, 0.2 m thick wall, float32 records, 0.1 s sampling
    assert d_engine == pytest.approx(ref["min_distance_m"], abs=0.2)
