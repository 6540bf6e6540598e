"""Features assemble the World: core ones always, optional ones by their scenario section."""

from __future__ import annotations

import numpy as np

from airspace import features
from airspace.city.build import build_city
from airspace.config import schema
from airspace.config.sections import FEATURE_SECTIONS, spec_model
from airspace.ecs.schedule import Phase, system
from airspace.missions.feature import Missions
from airspace.systems.resources import EventLog
from airspace.wind.feature import Wind

CITY = "worlds/city.yaml"
SMALL = ["fleets.0.count=6", "run.duration_s=3", "city.extent_m=[1500, 1500]"]


def test_optional_features_follow_their_sections():
    plain = schema.load(CITY, SMALL)
    assert [f.name for f in features.features(plain)] == [
        "traffic", "sensing", "safety", "control", "recording"]  # fmt: skip
    dh = schema.load("worlds/doctor_heli_city.yaml")
    assert [f.name for f in features.features(dh)][-1] == "missions"
    windy = schema.load(CITY, [*SMALL, "wind.speed_mps=5"])
    assert [f.name for f in features.features(windy)][-1] == "wind"
    for feature in (Missions, Wind):
        assert isinstance(feature(), features.Feature)
        # the config layer names the same spec model as the feature
        assert spec_model(feature.section) is feature.spec
    assert set(FEATURE_SECTIONS) == {Missions.section, Wind.section}


class Counter:
    """A feature's own resource."""

    def __init__(self) -> None:
        self.steps = 0
        self.departures = 0


@system(Phase.RECORD, reads={EventLog}, writes={Counter})
def count_steps(world) -> None:
    c = world.resources[Counter]
    c.steps += 1
    c.departures = world.resources[EventLog].count("departure")


class Counting:
    """A feature written outside the package: a resource, a column and a system."""

    name, section = "counting", None

    def build(self, b: features.WorldBuilder) -> None:
        from airspace.ecs.column import col

        b.insert(Counter())
        b.add_columns("counting", {"mark": col(np.int8, default=3)})
        b.add_system(count_steps)


def test_a_new_feature_needs_no_runner_change():
    resolved = schema.load(CITY, SMALL)
    b = features.WorldBuilder(resolved, build_city(resolved.scenario.city, resolved.base_dir))
    for f in [*features.features(resolved), Counting()]:
        f.build(b)
    world = b.build()
    for _ in range(5):
        world.step()
    c = world.resources[Counter]
    assert c.steps == 5
    assert c.departures == world.resources[EventLog].count("departure") > 0
    assert np.all(world.fleet.column("counting.mark") == 3)
