"""The guidance laws the core itself provides: ``none`` (course keeping only).

They are registered by :mod:`airspace.guidance.registry` without an entry point, so a scenario
can fly ``guidance: none`` with no plugin distribution installed.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict

from airspace.ecs.column import Col
from airspace.guidance.protocol import API_VERSION, GuidanceBatch, GuidanceOutput, PluginContext

__all__ = ["BUILTINS", "NoGuidance", "NoParams"]


class NoParams(BaseModel):
    """``none`` takes no parameters."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class NoGuidance:
    """Course keeping only: the engine's pre-filled command is left as it is."""

    name: ClassVar[str] = "none"
    api_version: ClassVar[int] = API_VERSION
    summary: ClassVar[str] = "Course keeping only (no avoidance, no information gathering)"
    Params: ClassVar[type[BaseModel]] = NoParams
    state_columns: ClassVar[dict[str, Col]] = {}
    modes: ClassVar[tuple[str, ...]] = ("course",)
    mode_kinds: ClassVar[dict[str, str]] = {"course": "course"}
    uses_tracks: ClassVar[bool] = False  # the engine need not gather tracks for it

    def __init__(self, params: NoParams, ctx: PluginContext | None) -> None:
        self.p = params

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        return None


#: Core guidance laws by name.
BUILTINS: dict[str, type] = {NoGuidance.name: NoGuidance}
