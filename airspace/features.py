"""Features: how a run's World is assembled from parts that each add what they own.

A :class:`Feature` has a ``name``, optionally a scenario ``section`` with the ``spec`` model
that validates it (see :mod:`airspace.config.sections`), and ``build(builder)``, which adds
components, extra columns, systems, resources, output files and summary entries to a
:class:`WorldBuilder`. The World is then built once and checks that every resource a scheduled
system declares exists.

The core features, always on, in build order: :class:`Traffic` (demand, routes, departures,
arrivals, collisions, timed fleets), :class:`Sensing` (sensors, tracks, track conflicts),
:class:`Safety` (losses of separation, NMACs, encounters on the truth), :class:`Control`
(course keeping, guidance plugins, building guard, envelope, dynamics) and :class:`Recording`
(trajectories and the agents' rows). Optional features (the Doctor-heli missions,
:mod:`airspace.missions.feature`; the wind, :mod:`airspace.wind.feature`) are on when their
section is in the scenario. Adding a
feature: write it, add it to :func:`features` (and its section, if any, to
``config.sections.FEATURE_SECTIONS``); the runner does not change.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from airspace.city.city import City
from airspace.components import Agent, Envelope, Kinematics, Route, TrackSlots
from airspace.components import Control as ControlColumns
from airspace.config.schema import CourseKeeping, Rates, Resolved, Run, Separation
from airspace.ecs.column import Col
from airspace.ecs.schedule import with_rate
from airspace.ecs.world import Resources, World
from airspace.systems.air import AirMass
from airspace.systems.resources import (
    AgentRows,
    EncounterStore,
    EventLog,
    Fleets,
    Monitor,
    PhaseNames,  # fmt: skip
    RunStats,
    Streams,
    build_types,
)


@runtime_checkable
class Feature(Protocol):
    """A part of the simulation: what it adds to the World, and its scenario section."""

    name: str
    section: str | None  # top-level scenario key of its spec; None: always on

    def build(self, builder: WorldBuilder) -> None: ...


@dataclass
class Hooks:
    """What features ask of the runner besides the step loop (a World resource)."""

    #: called with ``(world, rows)`` before ``rows`` are despawned
    on_despawn: list[Callable[[World, np.ndarray], None]] = field(default_factory=list)
    #: files of a complete run: ``fn(out_dir, world)``, after the core tables
    outputs: list[Callable[[Path, World], None]] = field(default_factory=list)
    #: summary entries of a complete run: name -> ``fn(world)``
    summaries: dict[str, Callable[[World], Any]] = field(default_factory=dict)


class WorldBuilder:
    """Collects what features add; :meth:`build` makes the World.

    Every run has these resources before any feature builds: the resolved scenario
    (:class:`Resolved`), the city (:class:`City`), the scenario sections :class:`Run`,
    :class:`Rates`, :class:`Separation` and :class:`CourseKeeping`, the fleets
    (:class:`Fleets`), the aircraft-type table (``TypeTable``), the event log, the RNG streams,
    the run counters, the flight phase names and the air (still: :class:`AirMass`); and the
    components every agent has.
    """

    def __init__(self, resolved: Resolved, city: Any) -> None:
        scn = resolved.scenario
        self.resolved, self.scenario = resolved, scn
        self.components: list[type] = [Kinematics, Envelope, Route, ControlColumns, Agent]
        self.columns: list[tuple[str, dict[str, Col]]] = []
        self.systems: list[Callable] = []
        self.resources = Resources()
        res = self.resources
        res.insert(resolved, Resolved)
        res.insert(city, City)
        res.insert(scn.run, Run)
        res.insert(scn.rates, Rates)
        res.insert(scn.separation, Separation)
        res.insert(scn.course_keeping, CourseKeeping)
        res.insert(Fleets(tuple(scn.fleets)))
        res.insert(build_types(scn))
        res.insert(EventLog())
        res.insert(Streams(scn.run.seed))
        res.insert(RunStats())
        res.insert(PhaseNames(["climb", "cruise", "descent"]))
        res.insert(AirMass())  # still air; a wind feature inserts its field under this key
        self.hooks: Hooks = res.insert(Hooks())

    def spec(self, section: str) -> Any:
        """The validated spec of a feature section (None when the scenario has none)."""
        return self.resolved.sections.get(section)

    def add_component(self, *components: type) -> None:
        self.components.extend(c for c in components if c not in self.components)

    def add_columns(self, owner: str, specs: dict[str, Col]) -> None:
        """Extra columns ``owner.<field>`` (a feature's own, plugin state)."""
        self.columns.append((owner, dict(specs)))

    def add_system(self, fn: Callable, every_s: float | None = None) -> None:
        """Schedule ``fn`` (at ``every_s`` when given: rates come from the scenario)."""
        self.systems.append(fn if every_s is None else with_rate(fn, every_s))

    def insert(self, value: Any, key: type | None = None) -> Any:
        """Insert a resource (keyed by its own type unless ``key``); return it."""
        return self.resources.insert(value, key)

    def build(self) -> World:
        hooks = self.hooks

        def on_despawn(world: World, rows: np.ndarray) -> None:
            for fn in hooks.on_despawn:
                fn(world, rows)

        world = World(self.components, self.systems, self.scenario.run.dt_s, self.resources,
                      on_despawn=on_despawn)  # fmt: skip
        for owner, specs in self.columns:
            world.fleet.add_columns(owner, specs)
        # the rows of the fleets' own counts at once: the first step spawns most of them, and a
        # later growth would copy every column of the table (unwritten rows take no memory)
        world.fleet.reserve(sum(f.count for f in self.scenario.fleets))
        world.check_resources()
        return world


class Traffic:
    """Demand and routes, departures, waypoints, arrivals, collisions; timed fleets."""

    name, section = "traffic", None

    def build(self, b: WorldBuilder) -> None:
        from airspace.interop import timed
        from airspace.systems import traffic

        scn = b.scenario
        demand = b.insert(traffic.build_demand(scn, b.resources[City]))
        b.insert(timed.setup(scn, b.resources[City], b.resolved.base_dir, demand))
        for fn in (traffic.spawn_flights, traffic.announce_departures, traffic.check_collisions,
                   traffic.advance_routes):  # fmt: skip
            b.add_system(fn)
        b.add_system(traffic.update_phase, scn.run.record_every_s)  # only the records need it
        if timed.has_timed(scn):  # explicit flights with departure times, replayed recordings
            b.add_system(timed.timed_traffic)
            b.add_columns("plan", timed.PLAN_COLUMNS)
        from airspace.systems import streets

        b.insert(streets.setup(b.resolved, b.resources[City]))
        if streets.has_streets(scn):  # street routes: their long routes are paged
            b.add_system(streets.page_system(("spawn_flights",) + (("timed_traffic",)
                                             if timed.has_timed(scn) else ())))  # fmt: skip
            b.add_columns("street", streets.COLUMNS)


class Sensing:
    """Sensors to tracks (``airspace.sensors``), floors, building clearance, track conflicts."""

    name, section = "sensing", None

    def build(self, b: WorldBuilder) -> None:
        from airspace import sensors
        from airspace.systems import sense

        rates = b.scenario.rates
        b.add_component(TrackSlots)
        sensors.build(b)  # candidates, one system per sensor, the merge into the tracks
        b.add_system(sense.update_floor, rates.sense_every_s)
        b.add_system(sense.building_clearance, rates.clearance_every_s)
        b.add_system(sense.detect_track_conflicts, rates.detect_every_s)


class Safety:
    """Safety monitors on the truth: losses of separation, NMACs, encounters."""

    name, section = "safety", None

    def build(self, b: WorldBuilder) -> None:
        from airspace.systems import safety

        rates = b.scenario.rates
        b.insert(Monitor())
        b.insert(EncounterStore())
        b.add_system(safety.monitor_separation, rates.monitor_every_s)
        b.add_system(safety.predict_encounters, rates.encounter_every_s)


class Control:
    """Course keeping, the guidance plugins (one slot per fleet share), the building guard,
    envelope, dynamics."""

    name, section = "control", None

    def build(self, b: WorldBuilder) -> None:
        from airspace.systems import control
        from airspace.systems.slots import GuidanceSlots, build_plugins

        plugins, mode_names = build_plugins(b.resolved, b.resources[City], b)
        b.insert(GuidanceSlots(plugins, mode_names))
        b.resources[EventLog].modes = ["", *mode_names]  # events other than mode_change: ""
        for fn in (control.course_keeping, control.run_guidance, control.apply_envelope,
                   control.integrate_kinematics):  # fmt: skip
            b.add_system(fn)
        from airspace.systems.guard import building_guard

        b.add_system(building_guard)  # between the plugins and the envelope (per fleet switch)


class Recording:
    """Trajectories (buffered, at ``run.record_every_s``) and the agents' rows as they end."""

    name, section = "recording", None

    def build(self, b: WorldBuilder) -> None:
        from airspace.systems import record
        from airspace.systems.slots import GuidanceSlots

        scn = b.scenario
        slots = b.resources[GuidanceSlots]
        b.insert(record.Recorder(None, [f.name for f in scn.fleets], slots.guidance_names,
                                 slots.mode_names, b.resources[PhaseNames]))  # fmt: skip
        b.insert(AgentRows())
        b.add_system(record.record_trajectories, scn.run.record_every_s)
        b.hooks.on_despawn.append(lambda world, rows: record.agent_rows(world, rows,
                                                                        world.clock.t_s))


def features(resolved: Resolved) -> list[Feature]:
    """The features of a run, in build order: the core ones, then those whose section is set."""
    from airspace.missions.feature import Missions
    from airspace.wind.feature import Wind

    core: list[Feature] = [Traffic(), Sensing(), Safety(), Control(), Recording()]
    optional: list[Feature] = [Missions(), Wind()]
    return core + [f for f in optional if f.section in resolved.sections]


def build_world(resolved: Resolved, city: Any) -> World:
    """The World of one run: every feature built into one builder."""
    b = WorldBuilder(resolved, city)
    for feature in features(resolved):
        feature.build(b)
    return b.build()
