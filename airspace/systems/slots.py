"""Guidance slots: the plugin instances of a run (one per fleet share) and their modes.

:func:`build_plugins` instantiates them from a resolved scenario (the control feature makes the
:class:`GuidanceSlots` resource of them). Nothing here runs per step.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from airspace.config.schema import Resolved
from airspace.guidance import registry
from airspace.guidance.builtin import NoGuidance
from airspace.guidance.protocol import PluginContext, SeparationContext
from airspace.systems.resources import rng_stream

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
    passive: bool = False  # the core's ``none``: its decide() leaves the batch as it is


@dataclass
class GuidanceSlots:
    """The guidance plugin instances of a run (``agent.slot`` indexes them) and their modes."""

    plugins: list[PluginInstance]
    mode_names: list[str]  # global mode id -> name ("course" is 0)

    @cached_property
    def mode_is_course(self) -> np.ndarray:
        """(modes,) bool: which global modes are course keeping."""
        return np.array([m == "course" for m in self.mode_names])

    @property
    def guidance_names(self) -> list[str]:
        """Slot -> plugin name."""
        return [p.name for p in self.plugins]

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
                    passive=cls is NoGuidance,
                )
            )
    return plugins, mode_names
