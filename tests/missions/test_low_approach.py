"""Doctor-heli low-level approach (``missions.approach``): below the roofs to a street scene."""

from __future__ import annotations

import re

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace.city.city import City
from airspace.config import schema
from airspace.errors import ConfigError
from airspace.missions.spec import MissionsSpec
from airspace.runner import build_world, run

# A street grid (65 m pitch, 20 m streets) of 25-60 m buildings; the scene is on the street
# x = 0 between two intersections, the base on a hospital roof 390 m away on both axes.
LOW = """\
description: low-level Doctor-heli approach to a street scene
city:
  kind: procedural
  seed: 3
  extent_m: [1300, 1300]
  built_fraction: 0.9
  height: {distribution: lognormal, min_m: 25, max_m: 60, median_m: 35, sigma: 0.3}
  hospitals:
    - {name: Hospital A, center_m: [-390, -390], height_m: 30}
run: {duration_s: 330, dt_s: 0.1, seed: 1, record_every_s: 1.0}
course_keeping: {switch_radius_m: 2, arrive_radius_m: 3, dz_switch_m: 2, k_psi_per_s: 1.0,
                 k_v_per_s: 1.0, decel_fraction: 0.3}
aircraft_types:
  bk117: {accel_max_mps2: 2.0, v_max_mps: 70.0, climb_max_mps: 7.6, descent_max_mps: 7.6,
          radius_m: 5.5}
fleets:
  - {name: doctor_heli, count: 0, aircraft: bk117, guidance: none, priority: 10,
     replace_on_arrival: false}
missions:
  fleet: doctor_heli
  bases: [{helipad: Hospital A helipad, aircraft: 1}]
  dispatch_rate_per_h: 0
  dispatches: [{t_s: 0, site_m: [0, 97.5]}]
  liftoff_delay_s: 5
  on_scene_s: 20
  handover_s: 10
  cruise_agl_m: 150
  approach: {distance_m: 400, height_m: 12}
"""


def _scenario(tmp_path, text=LOW, overrides=()):
    p = tmp_path / "low.yaml"
    p.write_text(text)
    return schema.load(p, list(overrides))


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("low")
    scn = _scenario(tmp)
    out = tmp / "out"
    run(scn, out)
    city = build_world(scn).resources[City]
    return scn, city, out


def test_reaches_the_street_scene_below_the_roofs_clear_of_walls(flown):
    scn, city, out = flown
    ev = pq.read_table(out / "events.parquet").to_pydict()
    kinds = ev["kind"]
    assert "mission_on_scene" in kinds
    assert "collision" not in kinds
    i = kinds.index("mission_on_scene")
    assert np.hypot(ev["x_m"][i] - 0.0, ev["y_m"][i] - 97.5) < 3.5  # on the site
    tr = pq.read_table(out / "trajectories.parquet").to_pydict()
    p = np.column_stack([tr["x_m"], tr["y_m"], tr["z_m"]])
    ph = np.array(tr["phase"])
    ap = scn.sections["missions"].approach
    for name in ("dh_approach", "dh_climbout"):
        m = ph == name
        assert m.sum() > 20, name  # tens of seconds flown low, each way
        # the rotor disc keeps the approach's wall clearance from every wall
        assert city.disc_clearance(p[m], 5.5).min() >= ap.wall_clearance_m, name
        # below the roofs round it: the highest roof within 30 m is above the aircraft
        roofs = city.height_grid.max_along(p[m, :2], p[m, :2], 30.0)
        assert np.all(p[m, 2] < roofs), name
        assert p[m, 2].max() <= ap.height_m + 2.0, name
    # the leg to the scene: cruise, then descent over the entry node, then low, then landing
    order = [x for j, x in enumerate(ph) if j == 0 or x != ph[j - 1]]
    assert order[:6] == ["dh_liftoff", "dh_climb", "dh_cruise", "dh_descent", "dh_approach",
                         "dh_on_scene"]  # fmt: skip
    assert order[6:8] == ["dh_climbout", "dh_to_hospital"]
    # the cruise stays above the rooftops along its track
    cruise = ph == "dh_cruise"
    assert np.all(p[cruise, 2] > city.height_grid.max_along(p[cruise, :2], p[cruise, :2], 10.0))
    ms = pq.read_table(out / "missions.parquet").to_pylist()[0]
    assert ms["t_on_scene_s"] is not None
    assert ms["nominal_to_scene_s"] > 0


def test_default_dump_has_no_approach_key():
    """Without an approach the section dumps (and hashes) as before the option existed."""
    spec = MissionsSpec(bases=[{"helipad": "X"}])
    assert "approach" not in spec.model_dump(mode="json")
    low = MissionsSpec(bases=[{"helipad": "X"}], approach={"height_m": 10})
    assert low.model_dump(mode="json")["approach"]["height_m"] == 10


def test_bad_approach_is_one_located_error(tmp_path):
    with pytest.raises(ConfigError, match=r"approach.*turn_speed_mps"):
        _scenario(tmp_path, LOW.replace("height_m: 12}", "height_m: 12, turn_speed_mps: 20}"))
    with pytest.raises(ConfigError, match="approach"):
        _scenario(tmp_path, LOW.replace("height_m: 12}", "height_m: 12, speed: 3}"))
    # street flying needs tight course keeping: the helicopter default of 60 m is refused
    scn = _scenario(tmp_path, LOW.replace("switch_radius_m: 2", "switch_radius_m: 60"))
    with pytest.raises(
        ConfigError,
        match=re.escape("missions.approach.wall_clearance_m: course_keeping.switch_radius_m"),
    ):
        build_world(scn)


def test_site_without_a_street_link_flies_the_default_profile(tmp_path):
    # link_m shorter than the distance from the site to any street node: no link
    scn = _scenario(tmp_path, LOW.replace("height_m: 12}", "height_m: 12, link_m: 5}"))
    from airspace.missions.controller import MissionState

    ms = build_world(scn).resources[MissionState]
    assert ms.approach.scene_node.tolist() == [-1]  # (with a link: the flown test above)
