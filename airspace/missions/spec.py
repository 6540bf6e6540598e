"""The ``missions:`` section of a scenario: Doctor-heli (HEMS) missions and loop traffic.

Validated by :func:`airspace.config.schema.load` as a feature section
(``config.sections``). Cross references (fleet names, helipad names) are checked when the World
is built (:func:`airspace.missions.controller.setup`), because helipads exist only once the
city is. Defaults follow Japanese Doctor-heli practice:
airborne about 5 min after the call, about 300 m above ground, 200-250 km/h, 15 min on scene.

Example::

    fleets:
      - {name: doctor_heli, count: 0, aircraft: bk117, guidance: mvp, priority: 10}
    missions:
      fleet: doctor_heli
      bases: [{helipad: Hospital A helipad, aircraft: 1}]
      dispatch_rate_per_h: 2.0
      incidents: {distribution: density, hotspots: [{center_m: [0, 0], sigma_m: 800}]}
"""

from __future__ import annotations

from typing import Literal

from pydantic import (
    Field,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    model_serializer,
    model_validator,
)

from airspace.config.base import Frozen as _Frozen


class Hotspot(_Frozen):
    """One Gaussian component of the incident density layer (city frame)."""

    center_m: tuple[float, float]
    sigma_m: PositiveFloat = 800.0
    weight: PositiveFloat = 1.0


class Incidents(_Frozen):
    """Where incidents happen: uniform over the free ground, or weighted by a density layer.

    ``density`` is a Gaussian mixture of ``hotspots`` plus a uniform share ``uniform_weight``
    (relative to the sum of hotspot weights). Sites are drawn from ``candidates`` free ground
    points at least ``margin_m`` from any building (a landing site), once per run.
    """

    distribution: Literal["uniform", "density"] = "uniform"
    hotspots: list[Hotspot] = []
    uniform_weight: NonNegativeFloat = 0.0
    margin_m: NonNegativeFloat = 20.0
    edge_margin_m: NonNegativeFloat = 200.0  # keep sites this far inside the world extent
    candidates: PositiveInt = 8192

    @model_validator(mode="after")
    def _layer(self) -> Incidents:
        if self.distribution == "density" and not self.hotspots:
            raise ValueError("distribution 'density' needs at least one hotspot")
        return self


class Base(_Frozen):
    """A Doctor-heli base: a hospital helipad (by name) and its number of aircraft."""

    helipad: str
    aircraft: PositiveInt = 1


class Dispatch(_Frozen):
    """One scheduled dispatch (in addition to the Poisson ones)."""

    t_s: NonNegativeFloat
    site_m: tuple[float, float]


class Loop(_Frozen):
    """Background helicopters flying closed loops (sightseeing, news, police orbits).

    ``count`` aircraft of fleet ``fleet`` (which must have ``count: 0`` in ``fleets``) fly
    8-point polygons round a centre drawn uniformly over the city, radius and altitude uniform in
    their ranges; the altitude is raised to ``rooftop_clearance_m`` above the highest rooftop
    under the loop. They start airborne on their loop and fly it until the end of the run.
    """

    fleet: str
    count: NonNegativeInt = 0
    radius_min_m: PositiveFloat = 300.0
    radius_max_m: PositiveFloat = 800.0
    alt_min_m: NonNegativeFloat = 150.0
    alt_max_m: PositiveFloat = 450.0
    speed_mps: PositiveFloat = 40.0
    rooftop_clearance_m: NonNegativeFloat = 60.0

    @model_validator(mode="after")
    def _ranges(self) -> Loop:
        if self.radius_min_m > self.radius_max_m or self.alt_min_m > self.alt_max_m:
            raise ValueError("min must not exceed max (radius_*_m, alt_*_m)")
        return self


class Approach(_Frozen):
    """Low-level scene approach and departure, below the roofs along the street network.

    A mission with an approach cruises above the rooftops only to an **entry node** of the
    street graph (of the nodes within ``distance_m`` along the streets of the scene, the one
    nearest the point ``distance_m`` from the site towards the origin pad, or half way to the
    pad when that is closer), descends over it vertically into the street to ``height_m`` above the
    ground, follows the shortest open street path at that level (turns, speeds and corner
    slow-downs as street routes fly them) to the **scene node** and flies the straight link from
    it to the scene, where it lands. The scene node is the nearest node of the graph within
    ``link_m`` of the site whose straight link at ``height_m`` keeps the rotor disc
    ``wall_clearance_m`` from every wall. With ``departure: streets`` the leg from the scene to
    the hospital is the mirror image (climb over the site to ``height_m``, the link, the
    streets to the **exit node** (chosen the same way towards the hospital), a vertical climb
    there to cruise). A mission whose site has no such link flies the default profile. The
    street graph is built as for ``routes: {kind: streets}`` (same ``network``, ``path`` and
    ``highways``) for the mission aircraft, with one layer at ``height_m``: a street is open
    when the disc keeps ``wall_clearance_m`` from its walls and ``height_m + roof_margin_m``
    is below the street's rooftop height (median roof within ``corridor_m``).
    Street flying needs tight course keeping: ``course_keeping.switch_radius_m`` and
    ``arrive_radius_m`` may not exceed ``wall_clearance_m`` (a waypoint switch cuts a corner by
    up to the switch radius).
    """

    network: Literal["auto", "grid", "osm_pbf", "geojson"] = "auto"
    path: str | None = None  # .osm.pbf or .geojson, relative to the scenario file
    highways: list[str] | None = None  # OSM highway values (None: those of street routes)
    distance_m: PositiveFloat = 600.0  # longest street path flown below the roofs
    height_m: PositiveFloat = 12.0  # level of the below-roof flight above the ground
    speed_mps: PositiveFloat = 10.0  # along the streets
    turn_speed_mps: PositiveFloat = 3.0  # through turns sharper than turn_angle_deg
    turn_angle_deg: NonNegativeFloat = 15.0
    turn_exit_m: NonNegativeFloat = 15.0
    roof_margin_m: NonNegativeFloat = 3.0
    corridor_m: NonNegativeFloat = 15.0
    wall_clearance_m: NonNegativeFloat = 3.0  # rotor disc edge to walls
    link_m: PositiveFloat = 150.0  # longest straight link from the scene node to the site
    departure: Literal["streets", "vertical"] = "streets"

    @model_validator(mode="after")
    def _check(self) -> Approach:
        if self.network in ("osm_pbf", "geojson") and not self.path:
            raise ValueError(f"network {self.network!r} needs a path")
        if self.network in ("auto", "grid") and self.path:
            raise ValueError("a path needs network: osm_pbf or geojson")
        if self.turn_speed_mps > self.speed_mps:
            raise ValueError("turn_speed_mps must not exceed speed_mps")
        return self

    def street_routes(self):
        """The :class:`~airspace.config.streets.StreetRoutes` whose graph and waypoint rules the
        approach flies: one layer at ``height_m``."""
        from airspace.config.streets import StreetRoutes

        extra = {} if self.highways is None else {"highways": list(self.highways)}
        return StreetRoutes(network=self.network, path=self.path, min_length_m=1.0,
                            max_length_m=1e6, cruise_speed_mps=self.speed_mps,
                            turn_speed_mps=self.turn_speed_mps,
                            turn_angle_deg=self.turn_angle_deg, turn_exit_m=self.turn_exit_m,
                            layers=1, layer_base_m=self.height_m, layer_step_m=0.0,
                            roof_margin_m=self.roof_margin_m, corridor_m=self.corridor_m,
                            wall_clearance_m=self.wall_clearance_m, warm_start=False,
                            **extra)  # fmt: skip


class MissionsSpec(_Frozen):
    """Doctor-heli missions: bases, Poisson dispatches, mission timing and flight profile.

    A mission is dispatched at ``t_dispatch``; the nearest base with a free aircraft takes it
    (FIFO queue when none is free), lifts off ``liftoff_delay_s`` later, climbs over its pad to
    cruise, flies to the incident site, lands, stays ``on_scene_s``, flies the patient to the
    nearest receiving hospital, hands over for ``handover_s`` and returns to its base (no
    return leg when the receiving hospital is its base). The aircraft type, guidance plugin and
    priority are those of fleet ``fleet`` (``count: 0``, one plugin).
    """

    fleet: str = "doctor_heli"
    bases: list[Base] = Field(min_length=1)
    receiving: list[str] | None = None  # receiving hospitals' helipads; None: every helipad
    dispatch_rate_per_h: NonNegativeFloat = 2.0  # Poisson rate over the whole city
    dispatch_until_s: PositiveFloat | None = None  # no Poisson dispatch after this (None: end)
    dispatches: list[Dispatch] = []
    incidents: Incidents = Incidents()
    liftoff_delay_s: NonNegativeFloat = 300.0  # call to lift-off (crew to the aircraft)
    on_scene_s: NonNegativeFloat = 900.0
    handover_s: NonNegativeFloat = 300.0  # at the receiving hospital
    cruise_speed_mps: PositiveFloat = 60.0  # 216 km/h
    cruise_agl_m: PositiveFloat = 300.0  # above ground ...
    rooftop_clearance_m: NonNegativeFloat = 60.0  # ... and at least this above the rooftops
    clearance_radius_m: NonNegativeFloat = 100.0  # corridor half-width for those rooftops
    max_cruise_m: PositiveFloat | None = None  # cap on the cruise height (None: the ceiling)
    liftoff_height_m: PositiveFloat = 30.0  # above the pad: lift-off phase, then climb
    pad_clearance_m: NonNegativeFloat = 1.0  # skid height of a landed aircraft above the pad
    # departure sequencing: a lift-off waits while another mission helicopter is within this
    # horizontal distance of the pad (0: no sequencing)
    departure_separation_m: NonNegativeFloat = 300.0
    loops: list[Loop] = []
    approach: Approach | None = None  # low-level scene approach (None: vertical, from cruise)

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # without an approach the dump (and so the config hash) is that of a section that has
        # no approach key at all: scenarios written before it keep their identity
        doc = handler(self)
        if isinstance(doc, dict) and doc.get("approach", 0) is None:
            doc.pop("approach")
        return doc
