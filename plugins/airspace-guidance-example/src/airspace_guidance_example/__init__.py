"""Example third-party guidance plugin: climb away from close cooperative traffic.

``climb-away-example`` commands a constant climb acceleration to every agent that has a
cooperative track (``SOURCE_COOPERATIVE`` in ``tracks.source``) closer than ``radius_m`` in 3-D,
and leaves the course-keeping command untouched otherwise. It is deliberately minimal: it shows
the plugin contract, the CSR reduction per owner and the packaging, not a good avoidance law.

Priority: an agent never climbs away from traffic of lower priority than its own (``tracks.priority
< batch.priority``), so a Doctor-heli (priority > 0) keeps its course and the others give way.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from airspace.guidance import (
    SOURCE_COOPERATIVE,
    Col,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    col,
)

__all__ = ["ClimbAway"]
__version__ = "0.1.0"


class ClimbAway:
    """Climb away from any cooperative track closer than ``radius_m``."""

    name = "climb-away-example"
    api_version = 1
    summary = "example plugin: climb away from cooperative traffic closer than radius_m"
    modes = ("course", "climb")
    mode_kinds: ClassVar[dict[str, str]] = {"climb": "resolution"}  # see protocol.MODE_KINDS
    state_columns: ClassVar[dict[str, Col]] = {
        "climb_since_s": col(np.float64, default=np.nan, unit="s"),  # start of the current climb
    }

    class Params(BaseModel):
        """Parameters of :class:`ClimbAway`."""

        model_config = ConfigDict(frozen=True, extra="forbid")

        radius_m: float = Field(300.0, gt=0.0, description="3-D distance that triggers a climb [m]")
        climb_accel_mps2: float = Field(2.0, gt=0.0, description="vertical acceleration [m/s^2]")

    def __init__(self, params: Params, ctx: PluginContext) -> None:
        self.p = params

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        """Write ``a_z = climb_accel_mps2`` and mode "climb" for rows with close traffic.

        Parameters
        ----------
        batch : GuidanceBatch
            m agents; ``tracks`` in CSR with ``owner`` (c,).
        out : GuidanceOutput
            ``acc_cmd`` (m, 3) [m/s^2] pre-filled with course keeping; ``mode`` (m,) int8.
        """
        tr = batch.tracks
        dist = np.linalg.norm(tr.pos - batch.pos[tr.owner], axis=1)  # (c,) [m]
        cooperative = (tr.source & SOURCE_COOPERATIVE) != 0
        gives_way = tr.priority >= batch.priority[tr.owner]
        close = np.zeros(batch.eid.shape[0], dtype=bool)  # (m,)
        np.logical_or.at(close, tr.owner, cooperative & gives_way & (dist < self.p.radius_m))
        out.acc_cmd[close, 2] = self.p.climb_accel_mps2
        out.mode[close] = 1
        since = batch.state["climb_since_s"]
        since[close & np.isnan(since)] = batch.t_s
        since[~close] = np.nan
