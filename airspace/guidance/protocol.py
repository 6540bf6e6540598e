"""Guidance plugin contract, API version 1.

A guidance plugin steers a *group* of agents with one vectorised call per decide step. It never
sees the World or the truth: it sees its own agents' state and their **tracks** of the others
(what their sensors observed, dead-reckoned to now). It never loops over agents in Python and
never keeps the arrays it is handed: the engine reuses them.

Commands are accelerations in the agent's **body axes**, the axes of the paper's laws:

* ``acc_cmd[:, 0]`` along-track (``a_x``, changes speed) [m/s^2];
* ``acc_cmd[:, 1]`` lateral, positive to the left (``a_y``, turns: ``omega = a_y / V``) [m/s^2];
* ``acc_cmd[:, 2]`` vertical, positive up [m/s^2].

``out.acc_cmd`` arrives pre-filled with the course-keeping command (``batch.acc_ck``, Eq. 13 of
the paper plus a vertical altitude-hold loop), so a plugin that writes nothing keeps course.
Rows a plugin leaves in mode 0 follow fresh course keeping at every engine step, also between
the plugin's decisions; rows in any other mode hold the plugin's last command until it decides
again (``decide_every_s``). The
ACT phase clips whatever the plugin writes into the aircraft's flight envelope: plugins may
command anything finite, the envelope is never trusted to them.

Frames and units: SI, city frame (x east, y north, z up). Headings are counter-clockwise from +x
(``psi = atan2(vy, vx)``), as in the paper.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from airspace.ecs.column import Col
from airspace.units import FT

API_VERSION = 1
F64 = NDArray[np.float64]

#: Kinds of guidance modes (``GuidanceClass.mode_kinds``), in the order of the results columns:
#: course keeping; gathering information (e.g. IAFB's manoeuvre to see round a corner);
#: resolution (avoiding or resolving a conflict: an avoidance manoeuvre, a TCAS RA, an MVP
#: resolution, holding or recovering from it); advisory (traffic information without a
#: manoeuvre of its own, e.g. a TCAS TA).
MODE_KINDS = ("course", "information", "resolution", "advisory")

#: Track sources (bit flags in ``Tracks.source``).
SOURCE_VISUAL = 1
SOURCE_COOPERATIVE = 2
SOURCE_RADAR = 4  # primary radar: position and velocity, no identity or intent
SOURCE_REMOTE_ID = 8  # drone Remote ID broadcast: identity, position, velocity, no intent


@dataclass(frozen=True, slots=True)
class Tracks:
    """What each agent of the batch knows of the others: CSR over batch rows.

    Batch row ``r`` owns entries ``ptr[r]:ptr[r + 1]``; ``owner`` repeats ``r`` for each of its
    entries, ready for ``np.add.at(acc, owner, x)`` or ``np.maximum.at``. Entries of one owner are
    sorted by the other's entity index (``eid & 0xFFFFFFFF``). ``c`` is the number of entries.
    """

    ptr: NDArray[np.int64]  # (m + 1,)
    owner: NDArray[np.int64]  # (c,) batch row that holds the track
    eid: NDArray[np.int64]  # (c,) entity id of the tracked aircraft
    pos: F64  # (c, 3) estimated position now (dead-reckoned from the last observation) [m]
    vel: F64  # (c, 3) last observed velocity [m/s]
    age_s: F64  # (c,) time since the last observation [s]
    source: NDArray[np.int8]  # (c,) SOURCE_* bit flags of the observations behind the track
    cooperative: NDArray[np.bool_]  # (c,) the tracked aircraft has a working transponder
    priority: NDArray[np.int8]  # (c,) its priority (0 normal; higher gives way less)
    intent: NDArray[np.int16]  # (c,) its broadcast intent code (cooperative link only; 0 none)
    # Conflict prediction on the track (the engine's DETECT phase: straight-line extrapolation of
    # the track against the own state, the scenario's separation cylinder and look-ahead). Filled
    # by the engine; ``None`` in hand-built batches.
    conflict: NDArray[np.bool_] | None = None  # (c,) loss of separation predicted in look-ahead
    t_in_s: F64 | None = None  # (c,) predicted start of the loss of separation (inf: none) [s]
    t_cpa_s: F64 | None = None  # (c,) time of horizontal closest approach, >= 0 [s]
    d_cpa_h_m: F64 | None = None  # (c,) horizontal distance at that time [m]

    @property
    def count(self) -> NDArray[np.int64]:
        """Number of tracks per batch row, shape (m,)."""
        return np.diff(self.ptr)


@dataclass(frozen=True, slots=True)
class GuidanceBatch:
    """Read-only inputs for the m agents one plugin instance steers; row r = one agent."""

    t_s: float  # simulation time [s]
    dt_s: float  # time until this plugin's next decision [s]
    eid: NDArray[np.int64]  # (m,) stable entity ids (for logs and tie-breaks, never as rows)
    pos: F64  # (m, 3) [m]
    vel: F64  # (m, 3) [m/s]
    heading_rad: F64  # (m,) body x axis, CCW from +x (kept through hover) [rad]
    target: F64  # (m, 3) current route waypoint [m]
    psi_ref_rad: F64  # (m,) course to the target [rad]
    v_ref_mps: F64  # (m,) reference horizontal speed [m/s]
    acc_ck: F64  # (m, 3) course-keeping command, body axes [m/s^2]
    accel_max: F64  # (m,) max horizontal acceleration [m/s^2]
    v_min: F64  # (m,) min horizontal speed [m/s]
    v_max: F64  # (m,) max horizontal speed [m/s]
    climb_max: F64  # (m,) max climb rate [m/s]
    descent_max: F64  # (m,) max descent rate (positive number) [m/s]
    turn_rate_max: F64  # (m,) [rad/s]
    floor_m: F64  # (m,) highest rooftop within the aircraft's clearance radius (0: none) [m]
    priority: NDArray[np.int8]  # (m,) 0 normal; higher = priority flight (e.g. Doctor-heli)
    cooperative: NDArray[np.bool_]  # (m,) this aircraft has a working transponder
    tracks: Tracks
    state: Mapping[str, np.ndarray]  # this plugin's own per-agent columns, (m, ...), writable


@dataclass(frozen=True, slots=True)
class GuidanceOutput:
    """Outputs, pre-filled with course keeping. Frozen: write in place (``out.acc_cmd[:] = x``)."""

    acc_cmd: F64  # (m, 3) body-axis acceleration command [m/s^2]
    mode: NDArray[np.int8]  # (m,) index into the plugin's ``modes``; pre-filled 0
    intent: NDArray[np.int16]  # (m,) broadcast on the cooperative link; pre-filled 0


@dataclass(frozen=True, slots=True)
class SeparationContext:
    """The scenario's separation standards (its ``separation:`` section), as plugins see them.

    One source of truth for plugins that size a protected zone, a risk radius or a horizon:
    take them from ``ctx.separation`` rather than copying numbers. These defaults are *the*
    separation defaults: the scenario schema takes its own from them, so a hand-built context
    (tests, the conformance suite, other tools) sees what a scenario without a
    ``separation:`` section gives. :meth:`lost` and :meth:`nmac` are the cylinder test of
    :func:`airspace.kernels.api.in_cylinder` with these cylinders.
    """

    horizontal_m: float = 300.0  # loss of separation: horizontal distance below this [m]
    vertical_m: float = 60.0  # ... and vertical distance below this (half height) [m]
    nmac_horizontal_m: float = 500 * FT  # near mid-air collision cylinder radius [m]
    nmac_vertical_m: float = 100 * FT  # ... and its half height [m]
    lookahead_s: float = 60.0  # conflict-prediction look-ahead of the DETECT phase [s]

    def lost(self, dh_m: np.ndarray, dv_m: np.ndarray) -> NDArray[np.bool_]:
        """Which pairs (horizontal, vertical distances [m]) are in loss of separation."""
        return _in_cylinder(dh_m, dv_m, self.horizontal_m, self.vertical_m)

    def nmac(self, dh_m: np.ndarray, dv_m: np.ndarray) -> NDArray[np.bool_]:
        """Which pairs (horizontal, vertical distances [m]) are inside the NMAC cylinder."""
        return _in_cylinder(dh_m, dv_m, self.nmac_horizontal_m, self.nmac_vertical_m)


def _in_cylinder(dh_m, dv_m, radius_m, half_height_m):
    from airspace.kernels.api import in_cylinder

    return in_cylinder(dh_m, dv_m, radius_m, half_height_m)


@dataclass(frozen=True, slots=True)
class PluginContext:
    """What a plugin instance gets once, at construction."""

    rng: np.random.Generator  # this instance's own stream, derived from the run seed
    city: Any  # read-only geometry service (airspace.city.City) or None
    log: logging.Logger
    dt_s: float  # engine time step [s]
    # the scenario's separation cylinders and look-ahead (defaults: the schema's defaults)
    separation: SeparationContext = SeparationContext()


class Guidance(Protocol):
    """Instance side: what the DECIDE phase calls."""

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None: ...


class GuidanceClass(Protocol):
    """Class side: what an ``airspace.guidance`` entry point must resolve to.

    ``modes[0]`` is the mode a row is in when the plugin leaves ``out.mode`` at 0 (by convention
    ``"course"``: course keeping). Mode names appear in the results tables. An optional class
    attribute ``uses_tracks = False`` tells the engine not to gather tracks for the plugin (its
    batches then carry empty tracks).

    An optional class attribute ``mode_kinds`` maps mode names to one of :data:`MODE_KINDS`,
    e.g. ``{"course": "course", "iafb": "information", "avoid": "resolution"}`` or, for a TCAS,
    ``{"ta": "advisory", "ra_climb": "resolution", ...}``. The results report the time each
    flight spends in each kind (``agents.parquet``: ``time_information_s``,
    ``time_resolution_s``, ``time_advisory_s``; ``time_avoiding_s`` counts resolution modes
    whose command overrode course keeping), so that gathering information or showing an
    advisory is not counted as avoiding. Modes it leaves out: ``modes[0]`` is ``"course"``,
    every other mode ``"resolution"`` (the default for plugins that do not declare kinds).
    """

    name: ClassVar[str]  # equals the entry-point name, e.g. "iafb"
    api_version: ClassVar[int]
    summary: ClassVar[str]  # one line for ``airspace plugins``
    Params: ClassVar[type[BaseModel]]  # validates the fleet's ``guidance_params``
    state_columns: ClassVar[Mapping[str, Col]]  # per-agent state the engine stores for it
    modes: ClassVar[tuple[str, ...]]
    # optional: mode_kinds: ClassVar[Mapping[str, str]] (see above)

    def __call__(self, params: BaseModel, ctx: PluginContext) -> Guidance: ...
