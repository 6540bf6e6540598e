"""The run-level resource: resolved config, city, aircraft-type tables, plugins, stores.

:func:`build_sim` turns a :class:`~airspace.config.schema.Resolved` scenario into a :class:`Sim`
(everything systems need that is not a per-agent column). Nothing here runs per step.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from airspace.config.schema import Resolved, Scenario
from airspace.guidance import registry
from airspace.guidance.protocol import PluginContext, SeparationContext
from airspace.systems.resources import EncounterStore, EventLog, TypeTable, rng_stream

log = logging.getLogger(__name__)


@dataclass
class PluginInstance:
    """One plugin instance: the agents of one fleet (share) that use one plugin."""

    name: str  # entry-point name
    label: str  # "<fleet>/<plugin>", unique
    plugin: Any
    modes: tuple[str, ...]
    mode_ids: np.ndarray  # (len(modes),) int16 global mode id of each plugin mode
    state_keys: dict[str, str]  # state field -> table column key
    stride: int  # decide every `stride` steps
    fleet: int
    dist: str  # "distribution version", for provenance
    uses_tracks: bool = True  # the plugin class may say False (course keeping only)
    kinds: tuple[str, ...] = ()  # kind of each of ``modes`` (protocol.MODE_KINDS)


@dataclass
class Monitor:
    """Pairs currently in loss of separation / NMAC (sorted keys), for start/end events."""

    los_keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    los_a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    los_b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    nmac_keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass
class Sim:
    """Everything a run needs besides the fleet table."""

    resolved: Resolved
    scenario: Scenario
    city: Any
    types: TypeTable
    plugins: list[PluginInstance]
    mode_names: list[str]  # global mode id -> name ("course" is 0)
    mode_is_course: np.ndarray  # (modes,) bool
    guidance_names: list[str]  # slot -> plugin name
    events: EventLog = field(default_factory=EventLog)
    encounters: EncounterStore = field(default_factory=EncounterStore)
    monitor: Monitor = field(default_factory=Monitor)
    streams: dict[str, np.random.Generator] = field(default_factory=dict)
    agents_done: dict[str, list[np.ndarray]] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)
    demand: Any = None
    phase_names: list[str] = field(default_factory=lambda: ["climb", "cruise", "descent"])
    missions: Any = None  # the mission controller's state (airspace.missions), if any
    recorder: Any = None

    @cached_property
    def mode_kind(self) -> np.ndarray:
        """(plugin instances, global modes) int8: index into ``MODE_KINDS`` of each plugin's
        modes (0, course, where a plugin has no such mode)."""
        from airspace.guidance.protocol import MODE_KINDS

        out = np.zeros((max(len(self.plugins), 1), len(self.mode_names)), np.int8)
        for si, p in enumerate(self.plugins):  # plugin instances, not agents
            kinds = p.kinds or ("course",) + ("resolution",) * (len(p.modes) - 1)
            out[si, p.mode_ids] = [MODE_KINDS.index(k) for k in kinds]
        return out

    def stream(self, name: str) -> np.random.Generator:
        """The RNG stream of one system, created on first use from the run seed."""
        if name not in self.streams:
            self.streams[name] = rng_stream(self.scenario.run.seed, "system", name)
        return self.streams[name]


def build_types(scn: Scenario) -> TypeTable:
    """Arrays of per-type parameters, in the order of ``scenario.aircraft_types``."""
    names = list(scn.aircraft_types)
    ts = [scn.aircraft_types[n] for n in names]
    vis = scn.weather.visibility_m
    arr = np.array
    return TypeTable(
        names=names,
        visual_on=arr([t.sensors.visual.enabled for t in ts], bool),
        visual_range=arr([min(t.sensors.visual.range_m, vis) for t in ts], float),
        visual_cos_half_fov=arr([np.cos(np.deg2rad(t.sensors.visual.fov_deg / 2)) for t in ts]),
        coop_tx=arr([t.sensors.cooperative.transponder for t in ts], bool),
        coop_rx=arr([t.sensors.cooperative.receiver for t in ts], bool),
        coop_range=arr([t.sensors.cooperative.range_m for t in ts], float),
        coop_dropout=arr([t.sensors.cooperative.dropout_p for t in ts], float),
        coop_period=arr([t.sensors.cooperative.update_every_s for t in ts], float),
        track_timeout=arr(
            [
                [
                    t.sensors.visual.track_timeout_s or t.sensors.track_timeout_s,
                    t.sensors.cooperative.track_timeout_s or t.sensors.track_timeout_s,
                ]
                for t in ts
            ],
            float,
        ).reshape(len(ts), 2),
        envelope={
            "accel_max": arr([t.accel_max_mps2 for t in ts], float),
            "accel_box": arr([t.accel_limit == "box" for t in ts], bool),
            "v_min": arr([t.v_min_mps for t in ts], float),
            "v_max": arr([t.v_max_mps for t in ts], float),
            "climb_max": arr([t.climb_max_mps for t in ts], float),
            "descent_max": arr([t.descent_max_mps for t in ts], float),
            "vz_accel_max": arr([t.vz_accel_max_mps2 for t in ts], float),
            "turn_rate_max": arr([np.deg2rad(t.turn_rate_max_dps) for t in ts], float),
            "radius": arr([t.radius_m for t in ts], float),
        },
    )


def build_plugins(resolved: Resolved, city: Any, table) -> tuple[list[PluginInstance], list[str]]:
    """Instantiate one plugin per fleet share; add its state columns to the fleet table."""
    scn = resolved.scenario
    dt = scn.run.dt_s
    infos = registry.available()
    plugins: list[PluginInstance] = []
    mode_names = ["course"]
    sep = scn.separation
    separation = SeparationContext(
        horizontal_m=sep.horizontal_m, vertical_m=sep.vertical_m,
        nmac_horizontal_m=sep.nmac_horizontal_m, nmac_vertical_m=sep.nmac_vertical_m,
        lookahead_s=sep.lookahead_s,
    )  # fmt: skip
    for fi, fleet in enumerate(scn.fleets):
        for si, (share, params) in enumerate(
            zip(fleet.shares(), resolved.plugin_params[fi], strict=True)
        ):
            cls = registry.load(share.plugin)
            label = f"{fleet.name}/{share.plugin}" + (f"#{si}" if len(fleet.shares()) > 1 else "")
            ctx = PluginContext(
                rng=rng_stream(scn.run.seed, "plugin", fleet.name, share.plugin, si),
                city=city,
                log=logging.getLogger(f"airspace.plugin.{share.plugin}"),
                dt_s=dt,
                separation=separation,
            )
            inst = cls(params, ctx)
            ids = []
            for m in cls.modes:
                name = "course" if m == cls.modes[0] else m
                if name not in mode_names:
                    mode_names.append(name)
                ids.append(mode_names.index(name))
            owner = f"plugin{len(plugins)}"
            table.add_columns(owner, dict(cls.state_columns))
            stride = round((fleet.decide_every_s or dt) / dt)
            if stride < 1 or abs(stride * dt - (fleet.decide_every_s or dt)) > 1e-9:
                from airspace.errors import ConfigError

                raise ConfigError(
                    f"{resolved.path}: fleets.{fi}.decide_every_s: "
                    f"{fleet.decide_every_s} is not a multiple of run.dt_s={dt}"
                )
            info = infos.get(share.plugin)
            plugins.append(
                PluginInstance(
                    name=share.plugin,
                    label=label,
                    plugin=inst,
                    modes=tuple(cls.modes),
                    mode_ids=np.asarray(ids, np.int16),
                    state_keys={k: f"{owner}.{k}" for k in cls.state_columns},
                    stride=stride,
                    fleet=fi,
                    dist=f"{info.dist} {info.version}".strip() if info else "(local)",
                    uses_tracks=bool(getattr(cls, "uses_tracks", True)),
                    kinds=registry.mode_kinds(cls),
                )
            )
    return plugins, mode_names
