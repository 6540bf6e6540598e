"""Scenario schema: one YAML file holds the city and the traffic (``worlds/city.yaml``).

Every model is frozen and forbids unknown keys (a typo is an error, not a silent default). Field
names carry their unit. Validation runs in two stages: this core schema, then each guidance
plugin's own ``Params`` for its ``params`` mapping, with errors at ``file:line:col``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    Field,
    PositiveFloat,
    ValidationError,
    field_validator,
    model_validator,
)

from airspace.city.config import CitySpec, ProceduralCity
from airspace.config import yamlio
from airspace.config.base import Frozen
from airspace.config.sections import FEATURE_SECTIONS, spec_model
from airspace.config.streets import StreetRoutes
from airspace.errors import ConfigError, PluginError
from airspace.guidance.protocol import SeparationContext

SCHEMA_VERSION = 1

#: physical bounds shared by many fields: positions within 1,000 km of the origin, heights up to
#: 20 km, speeds up to 500 m/s, at most a million aircraft in a fleet
L_MAX_M = 1e6
Z_MAX_M = 2e4
V_MAX_MPS = 500.0
MAX_FLEET = 1_000_000
Coord = Annotated[float, Field(ge=-L_MAX_M, le=L_MAX_M)]
Alt = Annotated[float, Field(ge=-1e4, le=Z_MAX_M)]
Speed = Annotated[float, Field(ge=0.0, le=V_MAX_MPS)]


class Run(Frozen):
    """``run:`` time step, duration, seed, recording rate."""

    duration_s: float = Field(600.0, gt=0.0, le=1e7)  # 1e7 s: four months
    dt_s: float = Field(0.1, ge=1e-3, le=10.0)
    seed: int = Field(0, ge=0, lt=2**63)
    record_every_s: float = Field(1.0, gt=0.0, le=1e5)
    # numba threads for the kernels; 1 is fastest on small or shared machines (a parallel
    # kernel's threads compete with everything else); results never depend on it
    threads: int = Field(1, ge=1, le=256)
    # a run whose estimated cost (agent-steps, steps, buildings, memory) exceeds the limits
    # of airspace.config.schema.COST_LIMITS is refused unless this is true (or --force-large)
    allow_large: bool = False


class Rates(Frozen):
    """``rates:`` how often the periodic systems run (multiples of ``run.dt_s``)."""

    # sensors -> tracks
    sense_every_s: float = Field(0.5, gt=0.0, le=3600.0)
    # conflict detection on tracks, for guidance
    detect_every_s: float = Field(0.5, gt=0.0, le=3600.0)
    # truth safety monitors; None: every step
    monitor_every_s: Annotated[float, Field(gt=0.0, le=3600.0)] | None = 0.2
    # truth conflict prediction for encounters.parquet
    encounter_every_s: float = Field(1.0, gt=0.0, le=3600.0)
    # building clearance (exact distance / python-fcl)
    clearance_every_s: float = Field(2.0, gt=0.0, le=3600.0)


_SEP = SeparationContext()


class Separation(Frozen):
    """``separation:`` loss-of-separation cylinder, NMAC cylinder and look-ahead."""

    # The defaults are the one set of separation defaults, SeparationContext's (what plugins see).
    horizontal_m: float = Field(_SEP.horizontal_m, gt=0.0, le=1e5)
    vertical_m: float = Field(_SEP.vertical_m, gt=0.0, le=1e4)  # half-height: |dz| < vertical_m
    lookahead_s: float = Field(_SEP.lookahead_s, gt=0.0, le=600.0)
    nmac_horizontal_m: PositiveFloat = _SEP.nmac_horizontal_m
    nmac_vertical_m: PositiveFloat = _SEP.nmac_vertical_m

    @model_validator(mode="after")
    def _nmac_inside_los(self) -> Separation:
        if self.nmac_horizontal_m > self.horizontal_m or self.nmac_vertical_m > self.vertical_m:
            raise ValueError("the NMAC cylinder must fit inside the loss-of-separation cylinder")
        return self


class Weather(Frozen):
    """``weather:`` meteorological visibility limits every visual sensor."""

    visibility_m: float = Field(10_000.0, gt=0.0, le=1e6)


class VisualSensor(Frozen):
    """See-and-avoid: blocked by buildings, limited by range, visibility and field of view."""

    enabled: bool = True
    range_m: float = Field(3000.0, gt=0.0, le=1e5)
    fov_deg: float = Field(240.0, gt=0.0, le=360.0)  # centred on the heading
    # a track keeps this source this long after its last sighting (None: sensors.track_timeout_s)
    track_timeout_s: PositiveFloat | None = None


class CooperativeSensor(Frozen):
    """Transponder / ADS-B-like link: not blocked by buildings, needs both ends equipped."""

    transponder: bool = True  # this aircraft is visible to others' receivers
    receiver: bool = True  # this aircraft receives others' broadcasts
    range_m: float = Field(10_000.0, gt=0.0, le=1e6)
    # broadcast period of this aircraft's transponder
    update_every_s: float = Field(1.0, gt=0.0, le=3600.0)
    dropout_p: float = Field(0.05, ge=0.0, le=1.0)  # per observation
    # a track keeps this source (and its intent) this long after the last message heard
    # (None: sensors.track_timeout_s)
    track_timeout_s: PositiveFloat | None = None
    # buildings block this aircraft's reception (the link needs a clear line of sight)
    line_of_sight: bool = False


class RadarSensor(Frozen):
    """On-board primary radar: range, field of view, scan period; needs nothing from the target
    (no transponder, no visibility); no identity or intent (``airspace.sensors.radar``)."""

    enabled: bool = False
    range_m: float = Field(1000.0, gt=0.0, le=50_000.0)
    fov_deg: float = Field(120.0, gt=0.0, le=360.0)  # centred on the heading
    update_every_s: float = Field(1.0, gt=0.0, le=60.0)  # scan period
    line_of_sight: bool = True  # buildings block the beam
    track_timeout_s: PositiveFloat | None = None  # None: sensors.track_timeout_s


class RemoteIdSensor(Frozen):
    """Drone Remote ID broadcast: short range, blocked by buildings
    (``airspace.sensors.remote_id``)."""

    broadcast: bool = False  # this aircraft broadcasts (a fleet's ``remote_id`` overrides it)
    receiver: bool = False  # this aircraft receives others' broadcasts
    range_m: float = Field(300.0, gt=0.0, le=10_000.0)
    update_every_s: float = Field(1.0, gt=0.0, le=60.0)  # broadcast period of this aircraft
    dropout_p: float = Field(0.0, ge=0.0, le=1.0)  # per observation
    line_of_sight: bool = True  # buildings block this aircraft's reception
    track_timeout_s: PositiveFloat | None = None  # None: sensors.track_timeout_s


class Sensors(Frozen):
    """An aircraft type's sensors and how long a track survives without observations.

    A track keeps each source (visual, cooperative) until that source's own timeout; the track
    is dropped when no source is left.
    """

    visual: VisualSensor = VisualSensor()
    cooperative: CooperativeSensor = CooperativeSensor()
    radar: RadarSensor = RadarSensor()
    remote_id: RemoteIdSensor = RemoteIdSensor()
    track_timeout_s: float = Field(5.0, gt=0.0, le=3600.0)


class AircraftType(Frozen):
    """A flight envelope (defaults: an EC135-like light twin helicopter)."""

    accel_max_mps2: float = Field(1.0, gt=0.0, le=100.0)  # horizontal, as in the paper
    accel_limit: Literal["norm", "box"] = "norm"  # box: clip a_x, a_y separately (the paper)
    v_min_mps: float = Field(0.0, ge=0.0, le=V_MAX_MPS)  # 0: hover allowed
    v_max_mps: float = Field(72.0, gt=0.0, le=V_MAX_MPS)
    climb_max_mps: float = Field(7.6, gt=0.0, le=200.0)
    descent_max_mps: float = Field(7.6, gt=0.0, le=200.0)
    vz_accel_max_mps2: float = Field(2.0, gt=0.0, le=100.0)
    turn_rate_max_dps: float = Field(20.0, gt=0.0, le=720.0)
    radius_m: float = Field(6.0, gt=0.0, le=500.0)  # rotor radius, for building clearance
    sensors: Sensors = Sensors()

    @model_validator(mode="after")
    def _speeds(self) -> AircraftType:
        if self.v_min_mps >= self.v_max_mps:
            raise ValueError("v_min_mps must be below v_max_mps")
        return self


def _default_types() -> dict[str, AircraftType]:
    return {"ec135": AircraftType()}


class CourseKeeping(Frozen):
    """``course_keeping:`` gains of Eq. 13 and the route-following thresholds."""

    k_v_per_s: PositiveFloat = 0.2
    k_psi_per_s: PositiveFloat = 0.2
    k_z_per_s: PositiveFloat = 0.2
    k_vz_per_s: PositiveFloat = 1.0
    decel_fraction: float = Field(0.6, gt=0.0, le=1.0)  # of accel_max, for stopping
    switch_radius_m: PositiveFloat = 60.0
    arrive_radius_m: PositiveFloat = 30.0
    dz_switch_m: PositiveFloat = 10.0
    arrive_dz_m: PositiveFloat = 2.0  # a landing ends this close above the pad


class RandomRoutes(Frozen):
    """Origin-destination flights between random free points (or helipads) of the city."""

    kind: Literal["random"] = "random"
    endpoints: Literal["free", "helipads", "mixed"] = "free"
    min_length_m: float = Field(1000.0, gt=0.0, le=L_MAX_M)
    max_length_m: float = Field(4000.0, gt=0.0, le=L_MAX_M)
    cruise_speed_mps: float = Field(50.0, gt=0.0, le=V_MAX_MPS)
    # above the highest rooftop near the route
    cruise_clearance_m: float = Field(60.0, gt=0.0, le=Z_MAX_M)
    clearance_radius_m: float = Field(60.0, ge=0.0, le=1e4)  # how far from the route rooftops count
    cruise_alt_min_m: float = Field(150.0, ge=0.0, le=Z_MAX_M)
    cruise_alt_max_m: float = Field(600.0, gt=0.0, le=Z_MAX_M)
    # Quadrantal rule: cruise altitude rises by this step per 90 deg quadrant of the course,
    # so crossing and head-on traffic is vertically layered (0 disables).
    layer_step_m: float = Field(75.0, ge=0.0, le=Z_MAX_M)
    warm_start: bool = True  # initial flights start mid-cruise, not on the ground
    # below_roofs: cruise at cruise_alt_min_m (+ the layer of the course) wherever the straight
    # corridor allows it: no roof within the rotor radius + wall_clearance_m of the leg higher
    # than wall_clearance_m below that altitude; other legs cruise above the roofs as usual
    cruise: Literal["above_roofs", "below_roofs"] = "above_roofs"
    wall_clearance_m: float = Field(10.0, ge=0.0, le=1e4)

    @model_validator(mode="after")
    def _lengths(self) -> RandomRoutes:
        if self.min_length_m > self.max_length_m:
            raise ValueError("min_length_m must not exceed max_length_m")
        return self


class ExplicitRoute(Frozen):
    """One fixed flight: start state and waypoints ``[x_m, y_m, z_m, v_mps]``."""

    kind: Literal["explicit"] = "explicit"
    start_m: tuple[Coord, Coord, Alt]
    start_speed_mps: float = Field(0.0, ge=0.0, le=V_MAX_MPS)
    start_heading_deg: float = Field(0.0, ge=-3600.0, le=3600.0)
    waypoints: list[tuple[Coord, Coord, Alt, Speed]] = Field(min_length=1, max_length=100_000)


class PlannedFlight(Frozen):
    """One flight of a ``flights`` list: departure time, start state, waypoints, optional end."""

    id: str = Field("", max_length=64)  # a callsign, kept in agents.parquet order (BlueSky's id)
    t_departure_s: float = Field(0.0, ge=0.0, le=1e7)
    t_end_s: float | None = Field(None, gt=0.0, le=1e7)  # removed then (DEL); None: on arrival
    start_m: tuple[Coord, Coord, Alt]
    start_speed_mps: float = Field(0.0, ge=0.0, le=V_MAX_MPS)
    start_heading_deg: float = Field(0.0, ge=-3600.0, le=3600.0)  # CCW from east, as trajectories
    # [x_m, y_m, z_m, v_mps]: any number (the engine pages them into its route window)
    waypoints: list[tuple[Coord, Coord, Alt, Speed]] = Field(min_length=1, max_length=100_000)


class FlightList(Frozen):
    """Explicit flights, each with its own departure time and waypoints (``import-scn``)."""

    kind: Literal["flights"] = "flights"
    flights: list[PlannedFlight] = Field(min_length=1, max_length=MAX_FLEET)


class ReplayRoutes(Frozen):
    """Recorded trajectories replayed as background traffic: seen by sensors, never steered.

    ``path`` is a Parquet or CSV file in the ``traffic``/OpenSky columns (``timestamp``,
    ``icao24`` or ``flight_id``, ``latitude``, ``longitude``, ``altitude`` or ``geoaltitude``)
    or an airspace ``trajectories.parquet`` (``t_s``, ``agent_id``, ``x_m``, ``y_m``, ``z_m``).
    """

    kind: Literal["replay"] = "replay"
    path: str
    altitude_column: Literal["auto", "altitude", "geoaltitude", "baroaltitude"] = "auto"
    altitude_unit: Literal["ft", "m"] = "ft"  # traffic writes feet; raw OpenSky state vectors m
    start_utc: str | None = None  # recorded time of t = 0; None: the file's first timestamp
    time_offset_s: float = Field(0.0, ge=-1e9, le=1e9)  # added to the recorded times
    max_gap_s: float = Field(60.0, gt=0.0, le=1e7)  # a longer gap between samples splits a track


Routes = Annotated[
    RandomRoutes | ExplicitRoute | FlightList | ReplayRoutes | StreetRoutes,
    Field(discriminator="kind"),
]
yamlio.register_union_tags(
    "random", "explicit", "procedural", "geojson", "mesh", "boxes", "none", "osm_pbf",
    "flights", "replay", "streets",
)  # fmt: skip


class GuidanceShare(Frozen):
    """One plugin for a fraction of a fleet (mixed equipage)."""

    plugin: str
    fraction: float = Field(gt=0.0, le=1.0)
    params: dict[str, Any] = {}


class Fleet(Frozen):
    """``fleets:`` a group of aircraft of one type with one demand model."""

    name: str
    count: int = Field(0, ge=0, le=MAX_FLEET)  # kept airborne (replace_on_arrival) or flown once
    aircraft: str = "ec135"
    guidance: str | list[GuidanceShare] = "none"
    guidance_params: dict[str, Any] = {}  # for a single plugin; checked by its Params
    decide_every_s: Annotated[float, Field(gt=0.0, le=3600.0)] | None = None  # None: every step
    priority: int = Field(0, ge=0, le=100)
    transponder: bool | None = None  # None: as the aircraft type says
    remote_id: bool | None = None  # broadcasts Remote ID; None: as the aircraft type says
    routes: Routes = RandomRoutes()
    replace_on_arrival: bool = True
    # the engine's building guard (airspace/systems/guard.py): commands that lead into a
    # building within a short horizon are replaced by the closest clear alternative
    building_guard: bool = True

    @field_validator("guidance")
    @classmethod
    def _shares(cls, v: str | list[GuidanceShare]) -> str | list[GuidanceShare]:
        if isinstance(v, list):
            if not v:
                raise ValueError("give at least one plugin")
            total = sum(s.fraction for s in v)
            if abs(total - 1.0) > 1e-6:
                raise ValueError(f"fractions must add up to 1, they add up to {total:g}")
        return v

    def shares(self) -> list[GuidanceShare]:
        """The plugin mix as a list (a single plugin has fraction 1)."""
        if isinstance(self.guidance, str):
            return [GuidanceShare(plugin=self.guidance, fraction=1.0, params=self.guidance_params)]
        return list(self.guidance)


class Scenario(Frozen):
    """A whole scenario file."""

    schema_version: Literal[1] = 1
    description: str = ""
    city: CitySpec = ProceduralCity()
    run: Run = Run()
    rates: Rates = Rates()
    separation: Separation = Separation()
    weather: Weather = Weather()
    course_keeping: CourseKeeping = CourseKeeping()
    aircraft_types: dict[str, AircraftType] = Field(default_factory=_default_types, max_length=1000)
    fleets: list[Fleet] = Field(
        default_factory=lambda: [Fleet(name="traffic", count=200)], max_length=1000
    )


@dataclass(frozen=True)
class Resolved:
    """A scenario whose every part, plugin parameters included, passed validation."""

    path: Path
    scenario: Scenario
    plugin_params: tuple[tuple[BaseModel, ...], ...]  # [fleet][share]
    sections: dict[str, BaseModel] = field(default_factory=dict)  # feature sections present
    doc: yamlio.Located | None = None  # the parsed file, for error positions

    def where(self, loc: tuple) -> str:
        """``file:line:col`` of a dotted place in the scenario file."""
        return self.doc.where(loc) if self.doc is not None else f"{self.path}:1:1"

    def to_dict(self) -> dict[str, Any]:
        """Every default spelled out, plugin parameters included."""
        doc = self.scenario.model_dump(mode="json")
        for fdoc, params in zip(doc["fleets"], self.plugin_params, strict=True):
            shares = fdoc["guidance"]
            if isinstance(shares, str):
                fdoc["guidance_params"] = params[0].model_dump(mode="json")
            else:
                for sdoc, p in zip(shares, params, strict=True):
                    sdoc["params"] = p.model_dump(mode="json")
        for name in FEATURE_SECTIONS:  # absent sections are null, as every section is
            spec = self.sections.get(name)
            doc[name] = None if spec is None else spec.model_dump(mode="json")
        return doc

    def to_json(self) -> str:
        """Canonical JSON of :meth:`to_dict`, stored in every results file."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.to_json().encode()).hexdigest()

    @property
    def base_dir(self) -> Path:
        return self.path.parent


def scenario_from_config(config: dict[str, Any]) -> Scenario:
    """The core :class:`Scenario` of a resolved config (:meth:`Resolved.to_dict`, a manifest's
    ``config``): feature sections (``missions``) are not part of it."""
    return Scenario.model_validate({k: v for k, v in config.items() if k not in FEATURE_SECTIONS})


def json_schema() -> dict[str, Any]:
    """JSON Schema of scenario files: the core sections and every feature section."""
    out = Scenario.model_json_schema()
    for name in FEATURE_SECTIONS:
        sub = spec_model(name).model_json_schema()
        out.setdefault("$defs", {}).update(sub.pop("$defs", {}))
        out["properties"][name] = {"anyOf": [sub, {"type": "null"}], "default": None}
    return out


def _cross_checks(scn: Scenario) -> list[tuple[tuple, str]]:
    """What one field cannot check alone: references, rates, speeds. ``(loc, message)``."""
    import difflib

    out: list[tuple[tuple, str]] = []
    dt = scn.run.dt_s

    def multiple(x: float | None) -> bool:
        return x is None or (round(x / dt) >= 1 and abs(round(x / dt) * dt - x) <= 1e-9 * max(1, x))

    for name in ("record_every_s",):
        v = getattr(scn.run, name)
        if not multiple(v):
            out.append((("run", name), f"{v} s is not a multiple of run.dt_s = {dt} s; use e.g. "
                        f"{max(1, round(v / dt)) * dt:g}"))  # fmt: skip
    for name in Rates.model_fields:
        v = getattr(scn.rates, name)
        if not multiple(v):
            out.append((("rates", name), f"{v} s is not a multiple of run.dt_s = {dt} s; use e.g. "
                        f"{max(1, round(v / dt)) * dt:g}"))  # fmt: skip
    sense = scn.rates.sense_every_s
    for type_name, actype in scn.aircraft_types.items():  # a sensing step delivers one update per sensor
        rid = actype.sensors.remote_id
        for sn, s, on in (("radar", actype.sensors.radar, actype.sensors.radar.enabled),
                          ("remote_id", rid, rid.broadcast or rid.receiver)):  # fmt: skip
            if on and s.update_every_s < sense - 1e-9:
                out.append((("aircraft_types", type_name, "sensors", sn, "update_every_s"),
                            f"{s.update_every_s} s is shorter than rates.sense_every_s = {sense} "
                            "s, so it could not update that often; raise it or sense more "
                            "often"))  # fmt: skip
    names = [f.name for f in scn.fleets]
    for i, f in enumerate(scn.fleets):
        if names.count(f.name) > 1:
            out.append((("fleets", i, "name"), f"fleet name {f.name!r} is used twice; names must "
                        "be unique"))  # fmt: skip
        if f.aircraft not in scn.aircraft_types:
            close = difflib.get_close_matches(f.aircraft, list(scn.aircraft_types), n=1)
            hint = (
                f"did you mean {close[0]!r}?"
                if close
                else f"define it under aircraft_types ({', '.join(sorted(scn.aircraft_types))})"
            )
            out.append((("fleets", i, "aircraft"), f"unknown aircraft type {f.aircraft!r}; {hint}"))
            continue
        if not multiple(f.decide_every_s):
            out.append((("fleets", i, "decide_every_s"), f"{f.decide_every_s} s is not a multiple "
                        f"of run.dt_s = {dt} s"))  # fmt: skip
        vmax = scn.aircraft_types[f.aircraft].v_max_mps
        if isinstance(f.routes, RandomRoutes | StreetRoutes) and f.routes.cruise_speed_mps > vmax:
            out.append((("fleets", i, "routes", "cruise_speed_mps"),
                        f"{f.routes.cruise_speed_mps} m/s exceeds the {f.aircraft!r} v_max_mps of "
                        f"{vmax} m/s"))  # fmt: skip
        if isinstance(f.routes, FlightList | ReplayRoutes):
            n = len(f.routes.flights) if isinstance(f.routes, FlightList) else 0
            if f.count not in (0, n):
                out.append((("fleets", i, "count"), f"a {f.routes.kind!r} fleet flies its listed "
                            f"flights once; leave count out (or give {n})"))  # fmt: skip
        if isinstance(f.routes, FlightList):
            for j, fl in enumerate(f.routes.flights):
                for k, w in enumerate(fl.waypoints):
                    if w[3] > vmax:
                        out.append((("fleets", i, "routes", "flights", j, "waypoints", k),
                                    f"speed {w[3]} m/s exceeds the {f.aircraft!r} v_max_mps of "
                                    f"{vmax} m/s"))  # fmt: skip
        if isinstance(f.routes, ExplicitRoute):
            for k, w in enumerate(f.routes.waypoints):
                if w[3] > vmax:
                    out.append((("fleets", i, "routes", "waypoints", k),
                                f"speed {w[3]} m/s exceeds the {f.aircraft!r} v_max_mps of "
                                f"{vmax} m/s"))  # fmt: skip
    return out


#: what one run may cost before it needs ``run.allow_large: true`` (or ``--force-large``)
COST_LIMITS = {
    "agent_steps": 1e9,  # aircraft x steps: ~1e4-1e5 agent-steps/s per core, so about a day
    "steps": 1e8,  # run.duration_s / run.dt_s
    "buildings": 5e5,  # procedural lots that get a building (~1 min and ~1 GB to build)
    "trajectory_rows": 2e9,  # aircraft x duration / record_every_s (~30 B per row on disk)
    "memory_fraction": 0.5,  # of the machine's RAM for the estimated working set
}
#: no number in a scenario (plugin parameters and missions included) is this large, except seeds
MAX_MAGNITUDE = 1e9


def _ram_bytes() -> float:
    import os

    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8e9


def estimate_cost(scn: Scenario) -> dict[str, float]:
    """Rough cost of a run: steps, aircraft, agent-steps, buildings, rows, memory [bytes]."""
    steps = scn.run.duration_s / scn.run.dt_s
    agents = float(sum(f.count for f in scn.fleets))
    city = scn.city
    buildings = 0.0
    if isinstance(city, ProceduralCity):
        pitch = city.block_m + city.street_m
        lots = (city.extent_m[0] // pitch + 1) * (city.extent_m[1] // pitch + 1)
        buildings = lots * city.built_fraction
    elif getattr(city, "boxes", None) is not None:
        buildings = float(len(city.boxes))
    rows = agents * scn.run.duration_s / scn.run.record_every_s
    # per aircraft: ECS rows, tracks, buffers; per building: mesh, footprint, index entries
    memory = agents * 20e3 + buildings * 3e3 + 64e6
    return {"steps": steps, "agents": agents, "agent_steps": agents * steps,
            "buildings": buildings, "trajectory_rows": rows, "memory_bytes": memory}  # fmt: skip


def _cost_checks(scn: Scenario) -> list[tuple[tuple, str]]:
    """Refuse what this machine cannot do in reasonable time or memory (``run.allow_large``)."""
    if scn.run.allow_large:
        return []
    c = estimate_cost(scn)
    lim = COST_LIMITS
    big = max(range(len(scn.fleets)), key=lambda i: scn.fleets[i].count, default=None)
    fleet_loc = ("fleets", big, "count") if big is not None else ("fleets",)
    hint = "; lower it, or set run.allow_large: true (or --force-large) if you mean it"
    out: list[tuple[tuple, str]] = []
    if c["steps"] > lim["steps"]:
        out.append((("run", "dt_s"), f"{c['steps']:.3g} steps (run.duration_s / run.dt_s) "
                    f"exceed the limit of {lim['steps']:.0e}{hint}"))  # fmt: skip
    elif c["agent_steps"] > lim["agent_steps"]:
        out.append((fleet_loc, f"{c['agents']:,.0f} aircraft x {c['steps']:,.0f} steps = "
                    f"{c['agent_steps']:.3g} agent-steps exceed the limit of "
                    f"{lim['agent_steps']:.0e} (about a day of computing){hint}"))  # fmt: skip
    elif c["trajectory_rows"] > lim["trajectory_rows"]:
        out.append((("run", "record_every_s"), f"{c['trajectory_rows']:.3g} trajectory rows "
                    f"exceed the limit of {lim['trajectory_rows']:.0e}{hint}"))  # fmt: skip
    if c["buildings"] > lim["buildings"]:
        out.append((("city", "block_m"), f"about {c['buildings']:.3g} buildings (city.extent_m / "
                    f"(block_m + street_m), squared) exceed the limit of "
                    f"{lim['buildings']:.0e}{hint}"))  # fmt: skip
    ram = _ram_bytes()
    if c["memory_bytes"] > lim["memory_fraction"] * ram:
        out.append(
            (
                fleet_loc,
                f"the run needs about {c['memory_bytes'] / 2**30:.1f} GiB of "
                f"memory, more than half of this machine's {ram / 2**30:.1f} GiB{hint}",
            )
        )
    return out


def _number_checks(data: Any, loc: tuple = ()) -> list[tuple[tuple, str]]:
    """Every number in the document is finite and of a physical size (seeds excepted)."""
    import math

    out: list[tuple[tuple, str]] = []
    stack = [(data, loc)]
    while stack:
        node, at = stack.pop()
        if isinstance(node, dict):
            stack.extend((v, (*at, k)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, (*at, i)) for i, v in enumerate(node))
        elif isinstance(node, float) and not math.isfinite(node):
            out.append((at, f"{node} is not a finite number"))
        elif isinstance(node, int | float) and not isinstance(node, bool):
            seed = bool(at) and str(at[-1]).endswith("seed")
            if abs(node) > (2**63 if seed else MAX_MAGNITUDE):
                out.append((at, f"{node:.3g} is larger than any quantity a scenario takes "
                            f"(|x| <= {2**63 if seed else MAX_MAGNITUDE:.0e})"))  # fmt: skip
    return sorted(out, key=lambda p: tuple(map(str, p[0])))


def load(path: Path | str, overrides: list[str] | tuple[str, ...] = ()) -> Resolved:
    """YAML -> ``--set`` overrides -> core schema -> each plugin's ``Params``."""
    from airspace.guidance import registry

    path = Path(path)
    doc = yamlio.load_yaml(path)
    for item in overrides:  # "key=value", or ("key=value", "--option") from a CLI option
        if isinstance(item, tuple):
            yamlio.apply_override(doc, item[0], item[1])
        else:
            yamlio.apply_override(doc, item)
    numbers = _number_checks(doc.data)
    if numbers:
        raise ConfigError("\n".join(f"{doc.where(loc)}: {yamlio._dotted(loc)}: {msg}"
                                     for loc, msg in numbers[:20]))  # fmt: skip
    data = doc.data
    present = [k for k in FEATURE_SECTIONS if isinstance(data, dict) and data.get(k) is not None]
    if isinstance(data, dict):  # feature sections are validated by their own spec models
        data = {k: v for k, v in data.items() if k not in FEATURE_SECTIONS}
    scenario = yamlio.validate(Scenario, doc, data)
    problems = _cross_checks(scenario) or _cost_checks(scenario)
    if problems:
        raise ConfigError("\n".join(f"{doc.where(loc)}: {yamlio._dotted(loc)}: {msg}"
                                     for loc, msg in problems))  # fmt: skip
    params: list[tuple[BaseModel, ...]] = []
    for i, fleet in enumerate(scenario.fleets):
        per: list[BaseModel] = []
        for k, share in enumerate(fleet.shares()):
            single = isinstance(fleet.guidance, str)
            at = ("fleets", i, "guidance") if single else ("fleets", i, "guidance", k, "plugin")
            try:
                cls = registry.load(share.plugin)
            except PluginError as exc:
                raise ConfigError(f"{doc.where(at)}: {yamlio._dotted(at)}: {exc}") from None
            ploc = (
                ("fleets", i, "guidance_params")
                if single
                else ("fleets", i, "guidance", k, "params")
            )
            try:
                per.append(cls.Params.model_validate(share.params))
            except ValidationError as exc:
                raise ConfigError(yamlio.explain(doc, exc, cls.Params, ploc)) from None
        params.append(tuple(per))
    sections = {k: yamlio.validate(spec_model(k), doc, doc.data[k], prefix=(k,)) for k in present}
    return Resolved(path, scenario, tuple(params), sections, doc)
