"""``routes: {kind: streets}``: origin-destination flights along streets, below the roofs.

Declared apart from the core schema (which adds it to its ``Routes`` union); the graph and the
routing live in :mod:`airspace.city.streets` and :mod:`airspace.systems.streets`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from airspace.config.base import Frozen

#: OpenStreetMap ``highway`` values that are streets (open to the sky, between buildings).
DEFAULT_HIGHWAYS = (
    "motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
    "living_street", "service", "pedestrian", "motorway_link", "trunk_link", "primary_link",
    "secondary_link", "tertiary_link", "road",
)  # fmt: skip


class StreetRoutes(Frozen):
    """Flights between street nodes along shortest paths of the street graph.

    The graph comes from the city's own street grid (``network: grid``, procedural cities), the
    ways of an OpenStreetMap ``.osm.pbf`` (``network: osm_pbf``, needs the optional ``osmium``
    package) or GeoJSON ``LineString`` features in lon/lat (``network: geojson``). A street
    segment is used only where the aircraft's rotor disc keeps ``wall_clearance_m`` from every
    building footprint. Each directed street segment flies at the **layer of its heading**:
    of ``layers`` equal heading sectors centred on ``k * 360 / layers`` deg (counter-clockwise
    from east; for four: east 0, north 1, west 2, south 3, each +-45 deg), sector ``k`` cruises
    at ``layer_base_m + k * layer_step_m`` above the ground, and a segment is open in a
    direction only when that layer is at least ``roof_margin_m`` below the **rooftop height of
    the street** (the median roof of the buildings within ``corridor_m`` of the segment; a
    segment with no building that near has no roof and is open at every layer). Turns sharper
    than ``turn_angle_deg`` are flown at ``turn_speed_mps`` over the first ``turn_exit_m`` of
    the new street. Where two streets of different layers meet, the node is flown at the lower
    layer and the climb or descent over ``layer_change_m`` of the higher street, so no part of a
    route is above the layer of the street it follows.
    """


    kind: Literal["streets"] = "streets"
    # auto: the procedural city's own grid; other cities need network and path
    network: Literal["auto", "grid", "osm_pbf", "geojson"] = "auto"
    path: str | None = None  # .osm.pbf or .geojson, relative to the scenario file
    highways: list[str] = Field(default_factory=lambda: list(DEFAULT_HIGHWAYS), min_length=1,
                                max_length=100)  # fmt: skip
    min_length_m: float = Field(300.0, gt=0.0, le=1e6)  # along the streets
    max_length_m: float = Field(2000.0, gt=0.0, le=1e6)
    cruise_speed_mps: float = Field(12.0, gt=0.0, le=500.0)
    turn_speed_mps: float = Field(3.0, gt=0.0, le=500.0)
    turn_angle_deg: float = Field(15.0, ge=0.0, le=180.0)
    turn_exit_m: float = Field(10.0, ge=0.0, le=1e4)
    # a change of layer at a node is flown over this length of the higher street
    layer_change_m: float = Field(15.0, gt=0.0, le=1e4)
    layers: int = Field(4, ge=1, le=36)  # heading sectors, one altitude layer each
    layer_base_m: float = Field(3.0, gt=0.0, le=2e4)  # above the ground
    layer_step_m: float = Field(2.0, ge=0.0, le=2e4)
    roof_margin_m: float = Field(2.0, ge=0.0, le=2e4)  # layer at least this below the street's roof
    corridor_m: float = Field(15.0, ge=0.0, le=1e4)  # buildings this near line the street
    wall_clearance_m: float = Field(3.0, ge=0.0, le=1e4)  # rotor disc edge to walls
    warm_start: bool = True  # initial flights start mid-route, not on the ground

    @model_validator(mode="after")
    def _check(self) -> StreetRoutes:
        if self.min_length_m > self.max_length_m:
            raise ValueError("min_length_m must not exceed max_length_m")
        if self.network in ("osm_pbf", "geojson") and not self.path:
            raise ValueError(f"network {self.network!r} needs a path")
        if self.network in ("auto", "grid") and self.path:
            raise ValueError("a path needs network: osm_pbf or geojson")
        if self.turn_speed_mps > self.cruise_speed_mps:
            raise ValueError("turn_speed_mps must not exceed cruise_speed_mps")
        return self

    def layer_z(self) -> list[float]:
        """Cruise altitude of each heading sector above the ground [m]."""
        return [self.layer_base_m + k * self.layer_step_m for k in range(self.layers)]
