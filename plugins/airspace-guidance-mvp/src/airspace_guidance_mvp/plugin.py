"""``mvp``: Modified Voltage Potential conflict resolution, vectorised.

Two variants, chosen by the ``horizontal`` / ``vertical`` parameters:

* ``horizontal: true, vertical: false`` (the **default**) is **BlueSky's default MVP**: it
  resolves with heading and speed changes only (BlueSky's ``RMETHH BOTH``, ``RMETHV NONE``);
  the altitude is left to course keeping (except the rooftop floor, item 6 below).
* ``vertical: true`` adds this plugin's **own vertical law** (item 2 below; not BlueSky's
  vertical MVP): the predicted relative altitude at CPA is pushed to the zone's half height.
  ``horizontal: false, vertical: true`` resolves vertically only.

Method (Hoekstra, Ruigrok & van Gent, *Free flight in a crowded airspace?*, 2000; Hoekstra's
MVP as described in the BlueSky documentation and papers), written from that description, one
term per track entry, summed per owner with ``np.add.at``:

1. **Detection**, state based: straight-line extrapolation of the own state and each track; a
   conflict is a predicted loss of the protected zone (cylinder of radius ``r_h_m`` and half
   height ``h_half_m``) starting within ``lookahead_s`` and not yet over.
2. **Resolution per conflict.** Let ``d`` be the intruder's position relative to the own
   aircraft, ``v_r`` its relative velocity, ``t_cpa`` the time to horizontal closest approach and
   ``d_cpa = d_h + v_r,h t_cpa`` the predicted relative position there. The velocity change that
   moves the CPA to the edge of the enlarged zone (``resolution_factor`` x the radius) in the time
   left is ``dv_h = -(R' - |d_cpa|) d_cpa / (|d_cpa| t_cpa)``, with BlueSky's geometric
   correction ``R' = R / cos(asin(R / |d|) - asin(|d_cpa| / |d|))`` while outside the zone (the
   tangent of the velocity obstacle). A (nearly) head-on conflict, ``|d_cpa| < dcpa_min_m``,
   takes the miss direction perpendicular to the line of sight so that **both aircraft turn
   right** (rules of the air; BlueSky's choice turns them left). Vertically, the predicted
   relative altitude at CPA ``dz*`` is pushed to ``+-H'``: ``dv_z = -sign(dz*) (H' - |dz*|) / t*``;
   on an exact tie the lower eid climbs. ``t*`` is the time of horizontal CPA, or the entry time for
   vertical-only conflicts, at least ``tcpa_min_s``.
3. **Sum** the velocity changes of all conflicts of an aircraft (the "voltage potential"
   superposition), switch off the axes not enabled (``horizontal`` / ``vertical``), then clip the
   target velocity ``v + dv`` into the climb and descent limits and its horizontal speed into
   ``[max(v_min, min(min_speed_mps, v_ref)), v_max]``: the aircraft's envelope and a minimum
   resolution speed (never above the route's own reference speed ``v_ref_mps``, so an aircraft
   slowing for its landing is not pushed faster). Without that floor the superposition of
   several conflicts can cancel the velocity and leave a rotorcraft hovering in the conflict.
4. **Command**: ``a = dv / tau_response_s`` in the city frame, rotated into body axes
   (along-track, lateral-left, up); the engine clips it into the envelope.
5. **Resume** (after BlueSky's ``PastCPA``): the intruders of the conflicts being resolved are
   kept per agent in the state column ``reso_eids`` (at most :data:`MAX_RESO` of them, the most
   urgent first). While none of them is in conflict but one is not yet past its CPA (still
   closing, or inside the zone) *and* flying the route again (``v_ref_mps`` along
   ``psi_ref_rad``, level at the target's altitude) would put it back in conflict, the agent
   holds its resolved horizontal velocity (mode ``"hold"``, zero
   body acceleration) and levels off at the altitude the resolution reached (a held vertical
   rate would run away); once all are past CPA it returns to course keeping, i.e. to its route. Hysteresis (not in
   BlueSky): a remembered pair counts as a conflict until its predicted CPA clears
   ``clear_factor`` x the zone (or it is past CPA), so the resolution is not dropped the step
   it has put the CPA on the zone edge; and a manoeuvre lasts at least ``min_resolve_s`` (as a
   hold once nothing is left to resolve).
6. **Rooftops** (not in BlueSky, which flies over flat ground): while resolving or holding, the
   vertical rate is kept above ``(roof + min_clearance_m - z) / (obstacle_lookahead_s / 2)``,
   where ``roof`` is ``floor_m`` and, when the plugin has a city (``ctx.city``), the highest
   rooftop within ``obstacle_radius_m`` of the path ahead over ``obstacle_lookahead_s``
   (``City.max_height_along``): resolutions never descend into buildings, and climb over those
   the new path meets. This floor applies even with ``vertical=False``, and for ``recover_s``
   after the last resolution or hold to course keeping too, with the path taken along the
   route velocity: where course keeping would fly below it, the plugin climbs (mode
   ``"recover"``; horizontal stays course keeping).

Each aircraft resolves the full intrusion itself (as in BlueSky), so two MVP aircraft share the
manoeuvre with margin: the cooperative superposition is what makes MVP robust.

**Priority.** With ``priority_rules`` (default) an aircraft gives way only to traffic of higher or
equal priority (``tracks.priority >= batch.priority``): normal traffic resolves conflicts with a
Doctor-heli (priority > 0), the Doctor-heli ignores conflicts with lower-priority traffic and keeps
its course, and equal priorities share the resolution. Without ``priority_rules`` everyone
resolves every conflict.

**Zone and look-ahead.** Unless given, ``r_h_m``, ``h_half_m`` and ``lookahead_s`` are the
scenario's loss-of-separation radius, half height and look-ahead (``ctx.separation``), so the
plugin protects the same cylinder the results count.

**Reference velocity.** By default (``reference: current``, BlueSky's) the velocity change is
added to the aircraft's current velocity, so successive resolutions accumulate. That is what
makes multi-aircraft conflicts resolve (every aircraft keeps the full manoeuvre it has already
made), but in dense traffic an aircraft that is never out of conflict never turns back to its
route: on ``worlds/city.yaml`` (100 aircraft, 300 s, seed 0) about 19 % of the position samples
lie more than 500 m outside the city, against none without avoidance. ``reference: route``
computes the change about the velocity the route asks for (``v_ref_mps`` along
``psi_ref_rad``): nothing accumulates and traffic stays on its routes (0 % outside, 70 arrivals
against 42), but each aircraft then only covers what the intruders' current manoeuvres leave,
so the margin is thinner (124 losses of separation against 24 in the same run, 152 without
avoidance) and an eight-aircraft superconflict is not fully resolved.

**Surveillance.** Tracks whose ``source`` has a bit of ``sources`` are used (default: visual and
cooperative); the conflict prediction is the plugin's own (its zone and look-ahead), not the
engine's ``tracks.conflict``.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from airspace.guidance import (
    SOURCE_COOPERATIVE,
    SOURCE_VISUAL,
    Col,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    SeparationContext,
    col,
    conflicts_for_pairs,
)

__all__ = ["MAX_RESO", "Mvp", "mvp_velocity_change"]

#: Intruders remembered per agent for the resume-after-CPA logic.
MAX_RESO = 4

COURSE, RESOLVE, HOLD, RECOVER = 0, 1, 2, 3


class Mvp:
    """Modified Voltage Potential resolution with resume after CPA; see the module docstring."""

    name = "mvp"
    api_version = 1
    summary = "Modified Voltage Potential conflict resolution (BlueSky's MVP), vectorised"
    modes = ("course", "resolve", "hold", "recover")
    mode_kinds: ClassVar[dict[str, str]] = {"resolve": "resolution", "hold": "resolution", "recover": "resolution"}  # noqa: E501
    state_columns: ClassVar[dict[str, Col]] = {
        "reso_eids": col(np.int64, (MAX_RESO,), default=-1, unit="1"),  # -1: empty slot
        "recover_until_s": col(np.float64, default=-np.inf, unit="s"),  # rooftop guard until
        "steer_t0_s": col(np.float64, default=-np.inf, unit="s"),  # last entry into resolve/hold
        "steering": col(np.bool_, default=False),  # resolve or hold at the previous decision
    }

    class Params(BaseModel):
        """Parameters of :class:`Mvp`; defaults sized for helicopters in a city.

        The protected zone and look-ahead default to the scenario's ``separation`` (given in
        the plugin context, ``ctx.separation``: the loss-of-separation cylinder and look-ahead;
        about twice the NMAC cylinder with the schema's defaults, since MVP puts the CPA on the
        zone edge); BlueSky's resolution factor 1.05; BlueSky's horizontal-only resolution.
        """

        model_config = ConfigDict(frozen=True, extra="forbid")

        r_h_m: float | None = Field(
            None, gt=0.0, description="protected-zone radius [m] (None: the scenario's)"
        )
        h_half_m: float | None = Field(
            None, gt=0.0, description="protected-zone half height [m] (None: the scenario's)"
        )
        lookahead_s: float | None = Field(
            None, gt=0.0, description="conflict look-ahead [s] (None: the scenario's)"
        )
        resolution_factor: float = Field(
            1.05, ge=1.0, description="zone enlargement for the resolution (BlueSky RFACH/RFACV)"
        )
        horizontal: bool = Field(True, description="resolve with speed and heading changes")
        vertical: bool = Field(
            False, description="also resolve with this plugin's vertical law (not BlueSky's)"
        )
        min_speed_mps: float = Field(
            15.0, ge=0.0, description="resolved horizontal speed floor (capped at v_ref) [m/s]"
        )
        tau_response_s: float = Field(3.0, gt=0.0, description="time to reach the new velocity [s]")
        tcpa_min_s: float = Field(1.0, gt=0.0, description="floor of the time left to CPA [s]")
        dcpa_min_m: float = Field(10.0, gt=0.0, description="below this miss: head-on rule [m]")
        min_clearance_m: float = Field(
            50.0, ge=0.0, description="height kept above the rooftops ahead while steering [m]"
        )
        obstacle_lookahead_s: float = Field(
            20.0, gt=0.0, description="rooftops along this much of the path ahead count [s]"
        )
        obstacle_radius_m: float = Field(
            30.0, ge=0.0, description="half width of the corridor ahead searched for roofs [m]"
        )
        recover_s: float = Field(
            60.0, ge=0.0, description="after steering, guard the roofs ahead this long [s]"
        )
        landing_radius_m: float = Field(
            100.0, ge=0.0,
            description="no rooftop floor within this of a target below (final approach) [m]",
        )
        clear_factor: float = Field(
            1.2, ge=1.0,
            description="a pair being resolved stays so until its predicted CPA clears this x "
            "the zone (or it is past CPA)",
        )
        min_resolve_s: float = Field(
            5.0, ge=0.0, description="a resolution lasts at least this long (then: hold) [s]"
        )
        reference: Literal["current", "route"] = Field(
            "current",
            description="own velocity the resolution is computed about: the current velocity "
            "(BlueSky) or the route velocity (no drift, weaker in multi-aircraft conflicts)",
        )
        priority_rules: bool = Field(True, description="give way only to higher or equal priority")
        sources: int = Field(
            SOURCE_VISUAL | SOURCE_COOPERATIVE,
            ge=1,
            le=15,
            description="track sources used (bits: visual 1, cooperative 2, radar 4, Remote ID 8)",
        )

    def __init__(self, params: Params, ctx: PluginContext | None) -> None:
        sep = getattr(ctx, "separation", None) or SeparationContext()
        self.r_h_m = params.r_h_m if params.r_h_m is not None else sep.horizontal_m
        self.h_half_m = params.h_half_m if params.h_half_m is not None else sep.vertical_m
        self.lookahead_s = params.lookahead_s if params.lookahead_s is not None else sep.lookahead_s
        self.p = params
        city = getattr(ctx, "city", None)
        self._roof_along = getattr(city, "max_height_along", None)  # None: floor_m only

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        """Resolve, hold or resume for all m agents at once.

        Parameters
        ----------
        batch : GuidanceBatch
            m agents; tracks in CSR (c entries).
        out : GuidanceOutput
            ``acc_cmd`` (m, 3) body-axis [m/s^2] pre-filled with course keeping, ``mode`` (m,).
        """
        p = self.p
        r_h, h_half, lookahead = self.r_h_m, self.h_half_m, self.lookahead_s
        m = batch.eid.shape[0]
        if m == 0:
            return
        tr = batch.tracks
        o = tr.owner
        use = (tr.source & p.sources) != 0
        if p.priority_rules:
            use &= tr.priority >= batch.priority[o]
        d = tr.pos - batch.pos[o]  # (c, 3) intruder relative to own [m]
        if p.reference == "route":
            # resolve about the velocity the route asks for (course keeping's), so successive
            # resolutions do not accumulate into a drift away from the route
            v_own = np.column_stack([batch.v_ref_mps * np.cos(batch.psi_ref_rad),
                                     batch.v_ref_mps * np.sin(batch.psi_ref_rad),
                                     batch.vel[:, 2]])  # fmt: skip
        else:
            v_own = batch.vel
        vr = tr.vel - v_own[o]  # (c, 3) [m/s]
        det = _detect(d, vr, r_h, h_half, lookahead)
        reso = batch.state["reso_eids"]  # (m, MAX_RESO)
        remembered = (tr.eid[:, None] == reso[o]).any(axis=1) & use
        inside = (det["r2"] < r_h**2) & (np.abs(d[:, 2]) < h_half)
        not_past = (det["closing"] & (det["t_cpa"] > 0.0)) | inside
        # Hysteresis: a pair already being resolved stays in conflict until its predicted CPA
        # clears the zone enlarged by clear_factor (or it is past CPA), not as soon as the
        # resolution has put the CPA just on the zone edge.
        f_c = p.clear_factor
        wide = _detect(d, vr, r_h * f_c, h_half * f_c, lookahead)
        keep = remembered & not_past & wide["conflict"]
        conf = use & (det["conflict"] | keep)
        t_in = np.where(det["conflict"], det["t_in"], wide["t_in"])  # finite on every conflict

        # ---- resolution: one velocity change per conflict, summed per owner ------------------
        k = np.flatnonzero(conf)
        dv = np.zeros((m, 3))
        if k.size:
            own_climbs = batch.eid[o[k]] < tr.eid[k]
            dv_e = mvp_velocity_change(
                d[k], vr[k], det["t_cpa"][k], t_in[k],
                r_m=r_h * p.resolution_factor, h_m=h_half * p.resolution_factor,
                tcpa_min_s=p.tcpa_min_s, dcpa_min_m=p.dcpa_min_m, own_climbs_on_tie=own_climbs,
            )  # fmt: skip
            np.add.at(dv, o[k], dv_e)
        resolve = np.zeros(m, bool)
        resolve[o[k]] = True
        if not p.horizontal:
            dv[:, :2] = 0.0
        if not p.vertical:
            dv[:, 2] = 0.0
        v_t = v_own + dv
        speed = np.hypot(v_t[:, 0], v_t[:, 1])
        v_lo = np.minimum(np.maximum(batch.v_min, np.minimum(p.min_speed_mps, batch.v_ref_mps)),
                          batch.v_max)  # fmt: skip
        lim = np.clip(speed, v_lo, batch.v_max)
        stopped = speed <= 1e-9  # a cancelled velocity keeps the heading's direction
        v_t[stopped, 0] = np.cos(batch.heading_rad[stopped])
        v_t[stopped, 1] = np.sin(batch.heading_rad[stopped])
        speed = np.where(stopped, 1.0, speed)
        v_t[:, :2] *= (lim / speed)[:, None]
        v_t[:, 2] = np.clip(v_t[:, 2], -batch.descent_max, batch.climb_max)
        a_w = (v_t - batch.vel) / p.tau_response_s  # (m, 3) city frame [m/s^2]

        # ---- resume after CPA ----------------------------------------------------------------
        # Resume as soon as flying the route again would not bring the conflict back.
        r = np.flatnonzero(remembered & not_past & ~conf)
        back = np.zeros(tr.eid.shape[0], bool)
        if r.size:
            psi, v_ref = batch.psi_ref_rad[o[r]], batch.v_ref_mps[o[r]]
            v_route = np.column_stack([v_ref * np.cos(psi), v_ref * np.sin(psi), np.zeros(r.size)])
            d_route = d[r].copy()
            d_route[:, 2] = tr.pos[r, 2] - batch.target[o[r], 2]  # back at the route altitude
            f = p.resolution_factor  # the resolution zone: no bounce back into the conflict
            det_r = _detect(d_route, tr.vel[r] - v_route, r_h * f, h_half * f,
                            lookahead)  # fmt: skip
            back[r] = det_r["conflict"]
        active = conf | back
        hold = np.zeros(m, bool)
        np.logical_or.at(hold, o, active)
        hold &= ~resolve
        # minimum resolution time: a manoeuvre started less than min_resolve_s ago is held
        # (the resolved velocity kept) rather than dropped back to course keeping
        state = batch.state
        hold |= state["steering"] & ~resolve & (batch.t_s - state["steer_t0_s"] < p.min_resolve_s)
        _remember(reso, active, det["t_cpa"], tr.eid, o)
        state["steer_t0_s"][:] = np.where((resolve | hold) & ~state["steering"], batch.t_s,
                                       state["steer_t0_s"])  # fmt: skip
        state["steering"][:] = resolve | hold

        # ---- commands ------------------------------------------------------------------------
        steer = np.flatnonzero(resolve | hold)
        if steer.size:
            c, s = np.cos(batch.heading_rad[steer]), np.sin(batch.heading_rad[steer])
            a_h = np.where(hold[steer, None], 0.0, a_w[steer, :2])  # hold: keep the velocity
            if p.horizontal:
                # along-track: no deceleration below the speed floor on the way to the target
                # velocity either (a turn through a large angle would otherwise pass through
                # low speed); the heading change is left to the lateral axis
                v_h = np.hypot(batch.vel[steer, 0], batch.vel[steer, 1])
                a_floor = (v_lo[steer] - v_h) / p.tau_response_s
                out.acc_cmd[steer, 0] = np.maximum(a_h[:, 0] * c + a_h[:, 1] * s, a_floor)
                out.acc_cmd[steer, 1] = -a_h[:, 0] * s + a_h[:, 1] * c
            # Vertical: the resolved rate, level at the resolved altitude while holding, and
            # never below the rooftops ahead (on every axis setting: a safety floor).
            vz = batch.vel[steer, 2]
            vz_des = np.where(hold[steer], 0.0, v_t[steer, 2])
            vz_floor = self._vz_floor(batch, steer, v_t[steer])
            guard = vz_floor > vz_des
            vz_des = np.clip(np.maximum(vz_des, vz_floor), -batch.descent_max[steer],
                             batch.climb_max[steer])  # fmt: skip
            a_z = (vz_des - vz) / p.tau_response_s
            if p.vertical:
                out.acc_cmd[steer, 2] = a_z
            else:
                out.acc_cmd[steer, 2] = np.where(guard, a_z, out.acc_cmd[steer, 2])
        mode = np.where(resolve, RESOLVE, np.where(hold, HOLD, COURSE)).astype(np.int8)

        # Back on course keeping after a manoeuvre, possibly off the planned corridor or
        # altitude: climb where course keeping would fly below the rooftops ahead.
        until = batch.state["recover_until_s"]
        until[resolve | hold] = batch.t_s + p.recover_s
        rec = np.flatnonzero(~(resolve | hold) & (batch.t_s < until))
        if rec.size:
            psi, v_ref = batch.psi_ref_rad[rec], batch.v_ref_mps[rec]
            v_route = np.column_stack(
                [v_ref * np.cos(psi), v_ref * np.sin(psi), np.zeros(rec.size)]
            )
            vz_floor = self._vz_floor(batch, rec, v_route)
            vz = batch.vel[rec, 2]
            low = vz + out.acc_cmd[rec, 2] * p.tau_response_s < vz_floor
            r = rec[low]
            vz_des = np.minimum(vz_floor[low], batch.climb_max[r])
            out.acc_cmd[r, 2] = (vz_des - vz[low]) / p.tau_response_s
            mode[r] = RECOVER
        out.mode[:] = mode

    def _vz_floor(self, batch: GuidanceBatch, rows: np.ndarray, v_path: np.ndarray) -> np.ndarray:
        """Lowest vertical rate (k,) [m/s] that keeps ``min_clearance_m`` over the roofs ahead.

        The roofs are ``floor_m`` and, with a city, the highest rooftop within
        ``obstacle_radius_m`` of the path flown at ``v_path`` (k, 3) for ``obstacle_lookahead_s``;
        the rate reaches the clearance height within half the look-ahead.
        """
        p = self.p
        roof = batch.floor_m[rows]
        if self._roof_along is not None:
            a = batch.pos[rows, :2]
            ahead = self._roof_along(a, a + v_path[:, :2] * p.obstacle_lookahead_s,
                                     p.obstacle_radius_m)  # fmt: skip
            roof = np.maximum(roof, ahead)
        vz = (roof + p.min_clearance_m - batch.pos[rows, 2]) / (0.5 * p.obstacle_lookahead_s)
        # Final approach (the target, below, horizontally within landing_radius_m): no floor.
        # The pad's own building is "the roof ahead" there, and a floor above it kept landing
        # aircraft hovering over their pads until the guard expired.
        to_tgt = batch.target[rows] - batch.pos[rows]
        landing = (np.hypot(to_tgt[:, 0], to_tgt[:, 1]) < p.landing_radius_m) & (to_tgt[:, 2] < 0)
        return np.where(landing, -np.inf, vz)


def _detect(d: np.ndarray, vr: np.ndarray, r: float, h: float, lookahead: float) -> dict:
    """State-based conflict detection per entry (c,): conflict, t_in, t_cpa, r2, closing.

    The cylinder test is airspace's own (:func:`airspace.conflicts_for_pairs`); ``t_cpa`` here
    is not clamped, so a negative value says the closest point is behind.
    """
    zero = np.zeros_like(d)
    c = conflicts_for_pairs(zero, zero, d, vr, r, h, lookahead)
    vv = vr[:, 0] ** 2 + vr[:, 1] ** 2
    dv = d[:, 0] * vr[:, 0] + d[:, 1] * vr[:, 1]
    moving = vv > 1e-12
    t_cpa = np.where(moving, -dv / np.where(moving, vv, 1.0), 0.0)
    return {
        "conflict": c.conflict,
        "t_in": c.t_in_s,
        "t_cpa": t_cpa,
        "r2": d[:, 0] ** 2 + d[:, 1] ** 2,
        "closing": dv < 0.0,
    }


def mvp_velocity_change(
    d: np.ndarray,
    vr: np.ndarray,
    t_cpa: np.ndarray,
    t_in: np.ndarray,
    *,
    r_m: float,
    h_m: float,
    tcpa_min_s: float,
    dcpa_min_m: float,
    own_climbs_on_tie: np.ndarray,
) -> np.ndarray:
    """Own velocity change that moves each conflict's CPA to the zone edge (MVP), (k, 3) [m/s].

    Parameters
    ----------
    d, vr : (k, 3) float64
        Intruder position and velocity relative to the own aircraft [m], [m/s].
    t_cpa : (k,) float64
        Time to horizontal closest approach (may be negative once past) [s].
    t_in : (k,) float64
        Predicted start of the loss of separation (>= 0) [s].
    r_m, h_m : float
        Resolution zone radius and half height (already enlarged) [m].
    tcpa_min_s : float
        Floor of the time left for the manoeuvre [s].
    dcpa_min_m : float
        Below this predicted miss the miss direction is taken perpendicular to the line of
        sight, to the own aircraft's left, so that the own aircraft turns right [m].
    own_climbs_on_tie : (k,) bool
        Vertical tie-break (exactly co-altitude at CPA): True climbs, False descends.
    """
    t_h = np.maximum(np.abs(t_cpa), tcpa_min_s)
    dcpa = d[:, :2] + vr[:, :2] * t_cpa[:, None]
    dabs = np.hypot(dcpa[:, 0], dcpa[:, 1])
    dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    head_on = dabs < dcpa_min_m
    left = np.column_stack([-d[:, 1], d[:, 0]]) / dist[:, None]  # LOS rotated +90 deg
    unit = np.where(head_on[:, None], left, dcpa / np.maximum(dabs, 1e-9)[:, None])
    dabs = np.maximum(dabs, dcpa_min_m)
    outside = (dist > r_m) & (dabs < dist)
    with np.errstate(invalid="ignore"):
        err = np.cos(np.arcsin(np.clip(r_m / dist, 0, 1)) - np.arcsin(np.clip(dabs / dist, 0, 1)))
    reach = np.where(outside & (err > 1e-6), r_m / np.where(err > 1e-6, err, 1.0), r_m)
    push = np.maximum(reach - dabs, 0.0) / t_h  # (k,) [m/s]
    dv = np.zeros((d.shape[0], 3))
    dv[:, :2] = -push[:, None] * unit

    t_v = np.maximum(np.maximum(t_cpa, t_in), tcpa_min_s)
    dz = d[:, 2] + vr[:, 2] * t_v  # intruder's relative altitude then
    tie = np.abs(dz) < 1e-6
    up = np.where(tie, own_climbs_on_tie, dz < 0.0)  # move away from the intruder
    intrusion = np.maximum(h_m - np.abs(dz), 0.0)
    dv[:, 2] = np.where(up, 1.0, -1.0) * intrusion / t_v
    return dv


def _remember(
    reso: np.ndarray, active: np.ndarray, t_cpa: np.ndarray, eid: np.ndarray, owner: np.ndarray
) -> None:
    """Write the eids of each owner's active conflicts, most urgent first, into ``reso``."""
    reso[:] = -1
    idx = np.flatnonzero(active)
    if not idx.size:
        return
    idx = idx[np.lexsort((eid[idx], t_cpa[idx], owner[idx]))]
    own = owner[idx]
    rank = np.arange(idx.size) - np.searchsorted(own, own, side="left")
    keep = rank < reso.shape[1]
    reso[own[keep], rank[keep]] = eid[idx[keep]]
