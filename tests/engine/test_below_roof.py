"""Random routes below the roofs where the straight corridor allows, clear of the walls."""

from __future__ import annotations

import numpy as np
import pytest

import airspace
from airspace.config import schema
from airspace.city.city import City

# An avenue 160 m wide between two rows of 60 m towers, open ground beyond: legs along the
# avenue (or outside the rows) can cruise at 20 m, legs across a row must climb over it.
WORLD = """\
city:
  kind: boxes
  extent_m: [2400, 1200]
  boxes:
    - {center_m: [0, 120], size_m: [1600, 80], height_m: 60}
    - {center_m: [0, -120], size_m: [1600, 80], height_m: 60}
run: {duration_s: 120, dt_s: 0.1, seed: 4, record_every_s: 1.0}
fleets:
  - name: low
    count: 40
    guidance: none
    routes: {kind: random, min_length_m: 300, max_length_m: 1500, cruise_speed_mps: 25,
             cruise: below_roofs, wall_clearance_m: 15, cruise_alt_min_m: 20,
             layer_step_m: 5, cruise_clearance_m: 30}
"""


def test_below_roof_legs_keep_their_clearance_and_others_climb_over(tmp_path):
    p = tmp_path / "avenue.yaml"
    p.write_text(WORLD)
    sim = airspace.Simulation(schema.load(p))
    sim.step(1)
    city = sim.world.resources[City]
    f = sim.world.fleet
    wp = f.column("route.wp")
    pos = f.column("kinematics.pos")
    z = wp[:, 1, 2]
    low = z <= 20.0 + 3 * 5.0 + 1e-9
    assert low.sum() >= 10  # legs along the avenue and beyond the rows fly low
    assert (~low).sum() >= 5  # legs across a row climb over it (60 m + 30 m)
    assert np.all(z[~low] >= 60.0 + 30.0 - 1e-9)
    # the low legs, from where each flight is now to its destination: the rotor disc keeps
    # the wall clearance everywhere (exact prism distances), the vertical descent included
    a = np.column_stack([pos[low, :2], z[low]])
    b = np.column_stack([wp[low, 1, :2], z[low]])
    t = np.linspace(0.0, 1.0, 200)[None, :, None]
    pts = (a[:, None, :] * (1 - t) + b[:, None, :] * t).reshape(-1, 3)
    assert city.disc_clearance(pts, 6.0).min() >= 15.0 - 1e-6
    down = np.column_stack([np.repeat(wp[low, 1, :2], 20, axis=0),
                            np.tile(np.linspace(0.0, 1.0, 20), int(low.sum())) * 20.0])  # fmt: skip
    assert city.disc_clearance(down, 6.0).min() >= 15.0 - 1e-6
    # and they do fly below the roofs of the towers beside them
    assert np.any(z[low] < 60.0)
    sim.step(10**6)
    res = sim.result()
    kinds = res.events["kind"].to_pylist()
    assert kinds.count("collision") == 0
    assert res.summary.arrivals >= 10


def test_above_roofs_is_the_default():
    rt = schema.RandomRoutes()
    assert rt.cruise == "above_roofs"
    with pytest.raises(ValueError, match="below_roofs"):
        schema.RandomRoutes(cruise="under")
