"""``tcas``: TCAS II version 7.1-like collision avoidance, vectorised over all agents.

What it does, per decision, for all agents at once (no loop over agents or tracks):

**Surveillance.** Only tracks with ``SOURCE_COOPERATIVE`` in ``tracks.source`` are used (TCAS
interrogates transponders; it cannot see a non-cooperative aircraft). An agent whose own
transponder is off (``batch.cooperative`` False) is in standby: no advisories, no intent.

**Detection** (TCAS II v7.1 range and vertical tests, as NASA DAIDALUS ``TCAS3D``). The thresholds
are those of ``sensitivity``: ``"urban"`` (default) is this plugin's own level for layered urban
traffic (:data:`airspace_guidance_tcas.tables.URBAN`, justified there and in the README: RA ZTHR
60 m below the 75 m cruise-layer step, ALIM 40 m, RA tau 15 s, DMOD and HMD 200 m), the same at
every altitude; ``"standard"`` gives the TCAS II sensitivity levels (SL) from the own altitude
``z`` (the city frame has the ground at ``z = 0``, so ``z`` stands for the radar altitude). With
relative position ``s = p_own - p_int`` and velocity ``v``, range ``r = |s_h|``:

* horizontal test: ``r <= DMOD`` or (closing and ``tau_mod <= TAU``), with the modified tau
  ``tau_mod = (DMOD^2 - r^2) / (s_h . v_h)``;
* vertical test: ``|dz| <= ZTHR`` or ``0 <= tcoa <= TAU`` with ``tcoa = -dz / dvz``;
* TA = both tests with the TA thresholds; RA = both tests with the RA thresholds, the HMD filter
  (straight-line horizontal miss distance <= HMD) and an intruder vertical rate below 10 000 ft/min;
  moving apart in range, an intruder stays a threat only inside DMOD (as DAIDALUS's
  ``horizontal_RA``).

**Resolution.** A new RA is chosen against the most urgent threat (smallest time to horizontal
CPA; multi-threat logic is not modelled). Both senses are modelled with the standard response
(5 s, 0.25 g, 1500 ft/min) against a straight-line intruder, the separation judged at the
horizontal CPA, or, in a vertical chase (horizontal relative speed below ``MIN_REL_SPEED_MPS``),
as the smallest over the next RA tau (a sense that crosses the intruder's altitude on the way
counts as crossing). Off co-altitude the non-crossing sense
is chosen, unless it misses ALIM at CPA and the crossing sense predicts ``crossing_bias_alim`` x
ALIM more (the non-crossing bias: a crossing RA for a marginal gain is never issued, and an exact
tie never crosses); at co-altitude the sense with the larger predicted separation, an exact tie
climbing (the master's choice; an unequipped intruder gets the climb too). The strength is the least
disruptive that achieves ALIM: "level off" (vertical rate 0; v7.1's replacement of "adjust vertical
speed"), else climb / descend at 1500 ft/min. While the RA is on, once the response has started,
the predicted separation is re-checked every decision, each prediction flying the demand being
flown (its target rate at its acceleration, also through the pilot delay of a new demand): an
RA that no longer achieves ALIM is strengthened (level off -> climb/descend -> increase to
2500 ft/min, 2.5 s and 0.35 g) and, at full strength, reversed (``max_reversals``, 1500 ft/min,
2.5 s, 0.35 g) only if the current sense misses ALIM, the reversed one ends on the right side
with at least ``reversal_min_gain_alim`` x ALIM more separation, and CPA is at least
``reversal_min_time_s`` away; a corrective RA whose level-off would still keep
``weaken_alim_factor`` x ALIM is weakened to "level off" (``weaken``; 2.5 s, 0.35 g). The RA
ends ("clear of conflict") as soon as its threat, still tracked, no longer meets the RA test
above (closing within tau or inside DMOD, within ZTHR or co-altitude within tau, HMD) and no
other track does, the vertical test taking ZTHR + ALIM for the threat of an RA in progress
(hysteresis: the RA opens the gap itself, and clearing at ZTHR before CPA would let course
keeping return to its altitude onto the intruder): after CPA once the range is beyond DMOD, and
at any time once the aircraft are more than ZTHR + ALIM apart and not converging vertically
(not, as a range-only test would, while they merely keep closing or stay inside DMOD at any
vertical separation). Inside DMOD a diverging intruder stays a threat: clearing there lets
course keeping return to its altitude onto an intruder that is still close horizontally (in a
slow tail chase that gave an NMAC after CPA); by then the RA has weakened to "level off". A
threat missing from the tracks (or that lost its cooperative source) is coasted for
``coast_s``: the RA is flown on unchanged, then cleared.

**Response.** Until the delay of the current demand has passed, the pilot keeps flying the
previous demand (or course keeping, for the initial RA); then the vertical command is
``a_z = clip((vz_des - vz) / dt, -a_resp, a_resp)`` toward ``vz_des = max(vz, target)`` for an
upward sense and ``min(vz, target)`` for a downward one ("maintain" if already beyond the
target; "level off" asks for exactly 0). A level off whose rate is not against its sense is
preventive ("don't descend" for an upward sense, "don't climb" downward): the vertical command
is course keeping's, clipped so that the rate never goes against the sense. The horizontal
command stays course keeping.

**Coordination** (over the cooperative link: ``out.intent`` -> ``tracks.intent`` of the others at
their next decision). Each agent broadcasts ``INTENT_EQUIPPED`` (0x5400), or ``INTENT_RA_UP``
(0x5401) / ``INTENT_RA_DOWN`` (0x5402) while in an RA of that sense (a level-off after a descent
is an upward sense), with the RA strength in bits 2-3 (:func:`decode_intent`); an RA against a
coordinated intruder is re-checked assuming the intruder flies the RA it broadcasts. Of two
equipped aircraft the *master* is the one with the higher priority, then (tie-break,
deterministic) the lower eid; the other is the *slave*:

* an intruder that already broadcasts an RA sense gets the complementary sense;
* otherwise the master chooses by geometry and the slave takes the complement of what it predicts
  the master chooses (the same computation with the roles swapped, on its track of the master);
  on an exact geometric tie the master climbs;
* if both nevertheless fly the same sense (simultaneous first RAs on stale intents), the slave
  reverses at its next decision; only the master (or an agent against an unequipped intruder)
  makes geometric reversals, which the slave then follows.

So two equipped aircraft never keep the same sense for longer than one decision step.

**Priority.** Doctor-heli flights (``batch.priority`` / ``tracks.priority`` > 0) still get RAs
(collision avoidance is never switched off), but in a coordinated encounter the higher-priority
aircraft is the master: its geometric choice stands and the other aircraft adapts, reverses and
gives way in sense. With ``priority_first=False`` the master is simply the lower eid.

**Modes.** ``"ta"`` marks a traffic advisory (no manoeuvre: the command stays course keeping);
as for every mode but ``"course"`` the engine holds that command until the next decision, so with
``decide_every_s`` longer than the engine step ``report_ta=False`` keeps course keeping fresh.
The RA modes name the sense and strength being flown (``"ra_level_off"`` for both senses).

**Deviations for urban helicopters** (TCAS gives only TAs below 1000 ft AGL, where they fly):

* the urban sensitivity level (above), the default;
* with ``sensitivity="standard"``, ``ra_below_1000ft_agl`` (default True): below 1000 ft the RA
  thresholds of SL3 are used (RA tau 15 s, DMOD 0.20 NM, ZTHR 600 ft, ALIM 300 ft, HMD 1215 ft),
  TA thresholds stay SL2's. False gives real TCAS behaviour there: TAs only.
* Rooftop clearance instead of the 1100 ft / 1450 ft AGL descend inhibits. The *roof* is
  ``floor_m`` (highest rooftop within the aircraft's clearance radius, from the engine) and, when
  the plugin has a city (``ctx.city.max_height_along``), the highest rooftop within
  ``obstacle_radius_m`` of the ground track over the next ``obstacle_lookahead_s``. No descend RA
  (new, coordinated, or by reversal) when ``z - roof < descend_inhibit_clearance_m``; no increase
  descent below ``increase_descent_inhibit_clearance_m``; a coordinated downward sense that cannot
  descend becomes a downward "level off" (no climb, no descent). An active descent stops (vertical
  rate clamped to >= 0) when ``z - roof``, less the stopping distance and one decision step of
  descent, falls below ``descend_stop_clearance_m``, and an RA below that height climbs at
  ``(clearance - (z - roof)) / (obstacle_lookahead_s / 2)``: it never descends into rooftops
  and climbs over the roofs ahead, whatever the sense.
* The vertical command is an acceleration the engine clips into the helicopter's envelope
  (climb and descent rates below 2500 ft/min are common: an increase RA may be flown slower).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from airspace.guidance import (
    FPM,
    G0,
    SOURCE_COOPERATIVE,
    Col,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    col,
)
from airspace_guidance_tcas.tables import thresholds

__all__ = ["INTENT_EQUIPPED", "INTENT_RA_DOWN", "INTENT_RA_UP", "Tcas", "decode_intent"]

#: Intent codes on the cooperative link: high byte 0x54 ("T"), bits 0-1 the RA sense
#: (1 up, 2 down, 0 none), bits 2-3 the RA strength (1 level off, 2 climb/descend, 3 increase).
INTENT_EQUIPPED = 0x5400
INTENT_RA_UP = 0x5401
INTENT_RA_DOWN = 0x5402

#: Below this horizontal relative speed the pair is in a vertical chase: no horizontal CPA.
MIN_REL_SPEED_MPS = 0.5

# RA strengths (state column ``ra_strength``).
NONE, LEVEL_OFF, CORRECTIVE, INCREASE = 0, 1, 2, 3

_MODES = (
    "course",
    "ta",
    "ra_climb",
    "ra_descend",
    "ra_level_off",
    "ra_increase_climb",
    "ra_increase_descent",
)
_MODE = {name: np.int8(i) for i, name in enumerate(_MODES)}


class Tcas:
    """TCAS II v7.1-like TAs and vertical RAs with coordination; see the module docstring."""

    name = "tcas"
    api_version = 1
    summary = "TCAS II v7.1-like TA/RA logic with coordinated vertical RAs (helicopter deviation)"
    modes = _MODES
    mode_kinds: ClassVar[dict[str, str]] = {m: "advisory" if m == "ta" else "resolution" for m in _MODES[1:]}  # noqa: E501
    state_columns: ClassVar[dict[str, Col]] = {
        "ra_sense": col(np.int8, default=0, unit="1"),  # +1 up, -1 down, 0 no RA
        "ra_strength": col(np.int8, default=0, unit="1"),  # 1 level off, 2 climb/descend, 3 incr.
        "ra_t0_s": col(np.float64, default=np.nan, unit="s"),  # RA start
        "threat_eid": col(np.int64, default=-1, unit="1"),  # eid of the threat (-1: none)
        "threat_seen_s": col(np.float64, default=np.nan, unit="s"),  # threat last on a track
        "reversals": col(np.int8, default=0, unit="1"),
        "resp_t0_s": col(np.float64, default=np.nan, unit="s"),  # current demand issued at
        "resp_delay_s": col(np.float64, default=0.0, unit="s"),  # its pilot delay
        "resp_accel_mps2": col(np.float64, default=0.0, unit="m/s^2"),  # its acceleration
        "vz_target_mps": col(np.float64, default=0.0, unit="m/s"),  # its target vertical rate
        "prev_sense": col(np.int8, default=0, unit="1"),  # previous demand, flown during delay
        "prev_vz_target_mps": col(np.float64, default=0.0, unit="m/s"),
        "prev_accel_mps2": col(np.float64, default=0.0, unit="m/s^2"),
    }

    class Params(BaseModel):
        """Parameters of :class:`Tcas` (defaults: TCAS II v7.1 and its standard pilot)."""

        model_config = ConfigDict(frozen=True, extra="forbid")

        sensitivity: Literal["urban", "standard"] = Field(
            "urban",
            description="thresholds: 'urban' (one level for layered urban traffic, see the "
            "README) or 'standard' (the TCAS II sensitivity levels by altitude)",
        )
        ra_below_1000ft_agl: bool = Field(
            True, description="standard levels: issue RAs below 1000 ft with SL3 thresholds"
        )
        delay_s: float = Field(5.0, ge=0.0, description="pilot delay, initial RA [s]")
        accel_g: float = Field(0.25, gt=0.0, description="response acceleration, initial RA [g]")
        rate_fpm: float = Field(1500.0, gt=0.0, description="climb/descend RA rate [ft/min]")
        delay_strengthen_s: float = Field(2.5, ge=0.0, description="delay, increase/reversal [s]")
        accel_strengthen_g: float = Field(0.35, gt=0.0, description="accel., increase/reversal [g]")
        rate_increase_fpm: float = Field(2500.0, gt=0.0, description="increase RA rate [ft/min]")
        max_reversals: int = Field(1, ge=0, description="sense reversals per RA")
        reversal_min_gain_alim: float = Field(
            0.5, ge=0.0, description="a reversal must gain this multiple of ALIM at CPA"
        )
        reversal_min_time_s: float = Field(
            6.0, ge=0.0, description="no reversal with less time than this to CPA [s]"
        )
        crossing_bias_alim: float = Field(
            0.5,
            ge=0.0,
            description="non-crossing bias: a crossing sense is chosen only if the non-crossing "
            "one misses ALIM and the crossing one gains this multiple of ALIM more",
        )
        coast_s: float = Field(
            3.0, ge=0.0, description="an RA is kept this long while its threat is not tracked [s]"
        )
        max_intruder_vz_fpm: float = Field(
            10000.0, gt=0.0, description="no RA against intruders climbing/descending faster"
        )
        lookahead_s: float = Field(60.0, gt=0.0, description="cap on the time to CPA modelled [s]")
        descend_inhibit_clearance_m: float = Field(
            100.0, ge=0.0, description="no descend RA below this height above rooftops [m]"
        )
        increase_descent_inhibit_clearance_m: float = Field(
            150.0, ge=0.0, description="no increase-descent RA below this clearance [m]"
        )
        descend_stop_clearance_m: float = Field(
            50.0, ge=0.0, description="an active descent stops below this clearance [m]"
        )
        priority_first: bool = Field(
            True, description="the higher-priority aircraft is the coordination master"
        )
        report_ta: bool = Field(True, description='report TAs as mode "ta" (else "course")')
        obstacle_lookahead_s: float = Field(
            20.0, gt=0.0, description="rooftops along this much of the track ahead count [s]"
        )
        obstacle_radius_m: float = Field(
            30.0, ge=0.0, description="half width of the corridor ahead searched for roofs [m]"
        )
        weaken: bool = Field(True, description="weaken a corrective RA to level off when safe")
        weaken_alim_factor: float = Field(
            1.25, ge=1.0, description="level off must keep this multiple of ALIM to weaken"
        )

    def __init__(self, params: Params, ctx: PluginContext | None) -> None:
        self.p = params
        city = getattr(ctx, "city", None)
        self._roof_along = getattr(city, "max_height_along", None)  # None: floor_m only

    def _roofs(self, batch: GuidanceBatch, rows: np.ndarray) -> np.ndarray:
        """Highest rooftop under and ahead of ``rows`` (k,) [m].

        ``floor_m`` and, with a city, the highest roof within ``obstacle_radius_m`` of the
        ground track over the next ``obstacle_lookahead_s`` at the current velocity.
        """
        roof = batch.floor_m[rows]
        if self._roof_along is not None and rows.size:
            a = batch.pos[rows, :2]
            b = a + batch.vel[rows, :2] * self.p.obstacle_lookahead_s
            roof = np.maximum(roof, self._roof_along(a, b, self.p.obstacle_radius_m))
        return roof

    # ----------------------------------------------------------------------------------------

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        """One TCAS cycle for all m agents; writes ``out.acc_cmd[:, 2]``, mode, intent, state.

        Parameters
        ----------
        batch : GuidanceBatch
            m agents and their tracks (CSR, c entries).
        out : GuidanceOutput
            ``acc_cmd`` (m, 3) body axes [m/s^2], pre-filled with course keeping; ``mode`` (m,)
            int8; ``intent`` (m,) int16.
        """
        p = self.p
        m = batch.eid.shape[0]
        state = batch.state
        if m == 0:
            return
        tr = batch.tracks
        o = tr.owner
        z = batch.pos[:, 2]
        th = thresholds(z, ra_below_1000ft_agl=p.ra_below_1000ft_agl, sensitivity=p.sensitivity)
        active = batch.cooperative.astype(bool)  # own transponder off: standby

        # ---- per-entry detection -------------------------------------------------------------
        use = ((tr.source & SOURCE_COOPERATIVE) != 0) & active[o]
        s = batch.pos[o] - tr.pos  # (c, 3) own minus intruder [m]
        v = batch.vel[o] - tr.vel  # (c, 3) [m/s]
        r2 = s[:, 0] ** 2 + s[:, 1] ** 2
        sv = s[:, 0] * v[:, 0] + s[:, 1] * v[:, 1]  # < 0: closing
        vv = v[:, 0] ** 2 + v[:, 1] ** 2
        closing = sv < 0.0
        safe_sv = np.where(closing, sv, -1.0)
        dz, dvz = s[:, 2], v[:, 2]
        conv_z = dz * dvz < 0.0
        tcoa = np.where(conv_z, -dz / np.where(conv_z, dvz, 1.0), np.inf)

        def hit(tau: np.ndarray, dmod: np.ndarray, zthr: np.ndarray) -> np.ndarray:
            tau_mod = (dmod**2 - r2) / safe_sv  # valid where closing and r > dmod
            horiz = (r2 <= dmod**2) | (closing & (tau_mod <= tau))
            vert = (np.abs(dz) <= zthr) | ((tcoa >= 0.0) & (tcoa <= tau))
            return horiz & vert

        ta_e = use & hit(th["ta_tau_s"][o], th["ta_dmod_m"][o], th["ta_zthr_m"][o])
        moving = vv > MIN_REL_SPEED_MPS**2  # else no horizontal closure: judged at the RA tau
        t_cpa = np.where(closing & moving, -sv / np.where(moving, vv, 1.0), 0.0)  # (c,) [s]
        hmd = np.sqrt(np.maximum(r2 - t_cpa**2 * vv, 0.0))
        ra_on = th["ra_enabled"][o]
        with np.errstate(invalid="ignore"):  # NaN thresholds where RAs are disabled
            gate = (
                use
                & ra_on
                & (hmd <= th["hmd_m"][o])
                & (np.abs(tr.vel[:, 2]) <= p.max_intruder_vz_fpm * FPM)
            )
            ra_e = gate & hit(th["ra_tau_s"][o], th["ra_dmod_m"][o], th["ra_zthr_m"][o])
            # The threat of an RA in progress keeps it while within ZTHR + ALIM (hysteresis: the
            # RA itself opens the vertical gap; clearing at ZTHR before CPA would let course
            # keeping return to its altitude onto the intruder).
            ra_cont = gate & hit(th["ra_tau_s"][o], th["ra_dmod_m"][o],
                                 th["ra_zthr_m"][o] + th["alim_m"][o])  # fmt: skip
        # Time at which the vertical separation is judged: horizontal CPA (now, at CPA), or the
        # RA tau if the aircraft hardly move horizontally relative to each other (vertical chase).
        t_eval = np.where(moving, t_cpa, th["ra_tau_s"][o])
        t_eval = np.clip(np.nan_to_num(t_eval, nan=0.0), 0.0, p.lookahead_s)

        any_ta = np.zeros(m, bool)
        np.logical_or.at(any_ta, o, ta_e)

        # ---- threat per row ------------------------------------------------------------------
        # The threat of an RA stays the threat while it still meets the RA test and closes in
        # range; it is clear of conflict when it fails the test (tau, DMOD, ZTHR, HMD) or the
        # range diverges. A threat missing from the tracks (or without its cooperative source)
        # is coasted for coast_s: the RA is flown on, unchanged.
        t = batch.t_s
        sense = state["ra_sense"]
        in_ra = sense != 0
        same = use & (tr.eid == state["threat_eid"][o]) & in_ra[o]
        present = np.zeros(m, bool)
        np.logical_or.at(present, o, same)
        kept = _first_per_owner(same & ra_cont, t_eval, tr.eid, o, m)
        newest = _first_per_owner(ra_e, t_eval, tr.eid, o, m)
        threat = np.where(kept >= 0, kept, newest)  # (m,) entry index, -1: none

        coasting = in_ra & ~present & (threat < 0) & (t - state["threat_seen_s"] <= p.coast_s)
        cleared = in_ra & (threat < 0) & ~coasting
        _reset(state, cleared)
        new = ~in_ra & (threat >= 0)
        cont = in_ra & (threat >= 0)
        state["threat_seen_s"][threat >= 0] = t

        rows = np.flatnonzero(threat >= 0)
        if rows.size:
            self._resolve(batch, rows, threat[rows], new[rows], cont[rows], t_eval, ~moving, th)

        # ---- commands, modes, intents --------------------------------------------------------
        sense = state["ra_sense"]
        ra_rows = np.flatnonzero(sense != 0)
        if ra_rows.size:
            out.acc_cmd[ra_rows, 2] = self._vertical_command(
                batch, ra_rows, out.acc_cmd[ra_rows, 2]
            )
        strength = state["ra_strength"]
        ta = any_ta & active & p.report_ta
        mode = np.where(ta, _MODE["ta"], _MODE["course"]).astype(np.int8)
        up, down = sense > 0, sense < 0
        mode[strength == LEVEL_OFF] = _MODE["ra_level_off"]
        mode[up & (strength == CORRECTIVE)] = _MODE["ra_climb"]
        mode[down & (strength == CORRECTIVE)] = _MODE["ra_descend"]
        mode[up & (strength == INCREASE)] = _MODE["ra_increase_climb"]
        mode[down & (strength == INCREASE)] = _MODE["ra_increase_descent"]
        out.mode[:] = mode
        intent = np.where(up, INTENT_RA_UP, np.where(down, INTENT_RA_DOWN, INTENT_EQUIPPED))
        intent = intent | (strength.astype(np.int64) << 2)
        out.intent[:] = np.where(active, intent, 0).astype(np.int16)

    # ----------------------------------------------------------------------------------------

    def _resolve(
        self,
        batch: GuidanceBatch,
        rows: np.ndarray,
        e: np.ndarray,
        new: np.ndarray,
        cont: np.ndarray,
        t_eval_all: np.ndarray,
        chase_all: np.ndarray,
        th: dict[str, np.ndarray],
    ) -> None:
        """Choose, coordinate, strengthen or reverse the RA of ``rows`` against threats ``e``."""
        p, state, tr, t = self.p, batch.state, batch.tracks, batch.t_s
        z, vz = batch.pos[rows, 2], batch.vel[rows, 2]
        zi, vzi = tr.pos[e, 2], tr.vel[e, 2]
        te = t_eval_all[e]
        ch = chase_all[e]  # vertical chase: separations are the minimum over the horizon
        alim = th["alim_m"][rows]
        clearance = z - self._roofs(batch, rows)
        desc_ok = clearance >= p.descend_inhibit_clearance_m
        inc_desc_ok = clearance >= p.increase_descent_inhibit_clearance_m

        own_key_prio = batch.priority[rows].astype(np.int64) if p.priority_first else 0
        int_key_prio = tr.priority[e].astype(np.int64) if p.priority_first else 0
        own_eid, int_eid = batch.eid[rows], tr.eid[e]
        master = (own_key_prio > int_key_prio) | (
            (own_key_prio == int_key_prio) & (own_eid < int_eid)
        )
        equipped, int_sense, int_strength = decode_intent(tr.intent[e])

        init = (p.delay_s, p.accel_g * G0)
        quick = (p.delay_strengthen_s, p.accel_strengthen_g * G0)
        rate, rate_inc = p.rate_fpm * FPM, p.rate_increase_fpm * FPM
        rate_i = np.where(int_strength == LEVEL_OFF, 0.0,
                          np.where(int_strength == INCREASE, rate_inc, rate))  # fmt: skip

        # ---- new RAs -------------------------------------------------------------------------
        if new.any():
            k = np.flatnonzero(new)
            # The own choice is made by a master or against an unequipped intruder: it climbs on
            # an exact tie at co-altitude; the slave predicts the master's choice.
            bias = p.crossing_bias_alim
            own_choice = _choose_sense(z[k], vz[k], zi[k], vzi[k], te[k], alim[k], desc_ok[k],
                                       np.ones(k.size, bool), rate, *init, bias,
                                       ch[k])  # fmt: skip
            master_choice = _choose_sense(zi[k], vzi[k], z[k], vz[k], te[k], alim[k],
                                          np.ones(k.size, bool), np.ones(k.size, bool), rate,
                                          *init, bias, ch[k])  # fmt: skip
            sn = np.where(
                int_sense[k] != 0,
                -int_sense[k],
                np.where(equipped[k] & ~master[k], -master_choice, own_choice),
            ).astype(np.int8)
            strength = _choose_strength(sn, z[k], vz[k], zi[k], vzi[k], te[k], alim[k], rate, *init,
                                        ch[k])  # fmt: skip
            strength = np.where((sn < 0) & ~desc_ok[k], LEVEL_OFF, strength)
            r = rows[k]
            state["ra_sense"][r] = sn
            state["ra_strength"][r] = strength
            state["ra_t0_s"][r] = t
            state["reversals"][r] = 0
            state["resp_t0_s"][r] = t
            state["resp_delay_s"][r] = init[0]
            state["resp_accel_mps2"][r] = init[1]
            state["vz_target_mps"][r] = sn * np.where(strength == LEVEL_OFF, 0.0, rate)
            state["prev_sense"][r] = 0

        # ---- continuing RAs ------------------------------------------------------------------
        if cont.any():
            k = np.flatnonzero(cont)
            r = rows[k]
            sn = state["ra_sense"][r].astype(np.int64)
            strength = state["ra_strength"][r].astype(np.int64)
            started = t >= state["resp_t0_s"][r] + state["resp_delay_s"][r]

            # Coordination clash: the slave takes the complement.
            flip = (int_sense[k] == sn) & ~master[k]
            # Re-check the separation once the response has started.
            check = started & ~flip
            cur_rate = np.where(strength == LEVEL_OFF, 0.0, np.where(strength == INCREASE,
                                                                     rate_inc, rate))  # fmt: skip
            # A coordinated intruder (complementary RA) is modelled flying its own RA.
            coord = equipped[k] & (int_sense[k] == -sn)
            # Predictions fly the demand being flown (its target at its acceleration) now, and
            # through the pilot delay of any new demand.
            flown = (_goal(vz[k], state["vz_target_mps"][r], sn), state["resp_accel_mps2"][r])
            sep_cur = _separation(sn, z[k], vz[k], zi[k], vzi[k], te[k], cur_rate, 0.0,
                                  state["resp_accel_mps2"][r], coord, rate_i[k], init[1],
                                  chase=ch[k])  # fmt: skip
            short = check & (sep_cur < alim[k])
            can_inc = (sn > 0) | inc_desc_ok[k]
            sep_cor = _separation(sn, z[k], vz[k], zi[k], vzi[k], te[k], rate, *quick, coord,
                                  rate_i[k], init[1], first=flown, chase=ch[k])  # fmt: skip
            to_cor = short & (strength == LEVEL_OFF)
            to_inc = short & (strength == CORRECTIVE) & can_inc
            to_inc |= to_cor & (sep_cor < alim[k]) & can_inc
            to_cor &= ~to_inc
            may_reverse = short & ((strength == INCREASE) | ((strength == CORRECTIVE) & ~can_inc))
            may_reverse &= (state["reversals"][r] < p.max_reversals) & (master[k] | ~equipped[k])
            may_reverse &= (sn < 0) | desc_ok[k]  # reversing an up sense means descending
            may_reverse &= te[k] >= p.reversal_min_time_s  # not too late before CPA (t_eval)
            sep_rev = _separation(-sn, z[k], vz[k], zi[k], vzi[k], te[k], rate, *quick,
                                  first=flown, chase=ch[k])  # fmt: skip
            # Only for a real gain: the current sense misses ALIM (short) and the reversed one
            # is predicted to end on the right side with reversal_min_gain_alim x ALIM more.
            reverse = (
                may_reverse
                & (sep_rev > 0.0)
                & (sep_rev - sep_cur >= p.reversal_min_gain_alim * alim[k])
            )

            # Weaken to level off once that still keeps ALIM with margin (the coordinated
            # intruder assumed to level off too; an unequipped one keeps its vertical rate).
            sep_lvl = _separation(sn, z[k], vz[k], zi[k], vzi[k], te[k], 0.0, quick[0], init[1],
                                  coord, 0.0, init[1], first=flown, chase=ch[k])  # fmt: skip
            weaken = (
                p.weaken
                & check
                & ~short
                & (strength >= CORRECTIVE)
                & (sep_lvl >= p.weaken_alim_factor * alim[k])
            )

            new_sense = np.where(flip | reverse, -sn, sn)
            new_strength = np.where(to_inc, INCREASE, np.where(to_cor, CORRECTIVE, strength))
            new_strength = np.where(weaken, LEVEL_OFF, new_strength)
            if flip.any():
                kf = np.flatnonzero(flip)
                s_f = _choose_strength(-sn[kf], z[k][kf], vz[k][kf], zi[k][kf], vzi[k][kf],
                                       te[k][kf], alim[k][kf], rate, *init,
                                       ch[k][kf])  # fmt: skip
                new_strength[kf] = s_f
            new_strength = np.where(reverse, CORRECTIVE, new_strength)
            new_strength = np.where((new_sense < 0) & ~desc_ok[k] & (flip | reverse), LEVEL_OFF,
                                    new_strength)  # fmt: skip
            changed = (new_sense != sn) | (new_strength != strength)
            # A change before the pilot responded just replaces the pending demand (same timers);
            # after, it is a new demand with the quick response, the old one flown meanwhile.
            demand = changed & started
            rd = r[demand]
            state["prev_sense"][rd] = sn[demand]
            state["prev_vz_target_mps"][rd] = state["vz_target_mps"][rd]
            state["prev_accel_mps2"][rd] = state["resp_accel_mps2"][rd]
            state["resp_t0_s"][rd] = t
            state["resp_delay_s"][rd] = quick[0]
            state["resp_accel_mps2"][rd] = quick[1]
            tgt_rate = np.where(new_strength == LEVEL_OFF, 0.0,
                                np.where(new_strength == INCREASE, rate_inc, rate))  # fmt: skip
            state["vz_target_mps"][r] = new_sense * tgt_rate
            state["ra_sense"][r] = new_sense
            state["ra_strength"][r] = new_strength
            state["reversals"][r] += reverse.astype(np.int8)
        state["threat_eid"][rows] = tr.eid[e]

    def _vertical_command(
        self, batch: GuidanceBatch, rows: np.ndarray, a_ck: np.ndarray
    ) -> np.ndarray:
        """Vertical acceleration (k,) [m/s^2] for RA ``rows``, from the pilot-response model."""
        p, state, t = self.p, batch.state, batch.t_s
        vz = batch.vel[rows, 2]
        started = t >= state["resp_t0_s"][rows] + state["resp_delay_s"][rows]
        prev = ~started & (state["prev_sense"][rows] != 0)
        sense = np.where(started, state["ra_sense"][rows], state["prev_sense"][rows])
        target = np.where(started, state["vz_target_mps"][rows], state["prev_vz_target_mps"][rows])
        acc = np.where(started, state["resp_accel_mps2"][rows], state["prev_accel_mps2"][rows])
        vz_des = _goal(vz, target, sense)
        # A level off with a rate not against its sense is preventive ("don't descend" for an
        # upward sense, "don't climb" downward): course keeping, but never against the sense.
        dt = max(batch.dt_s, 1e-3)
        preventive = (target == 0.0) & (vz * sense >= 0.0)
        free = vz + a_ck * dt
        free = np.where(sense > 0, np.maximum(free, 0.0), np.minimum(free, 0.0))
        vz_des = np.where(preventive, free, vz_des)
        # Stop descending where the stopping distance would take us below the clearance over
        # the roofs under and ahead, and climb where we already are below it.
        clear = batch.pos[rows, 2] - self._roofs(batch, rows)
        stop_acc = np.maximum(acc, p.accel_g * G0)
        brake = np.where(vz < 0.0, vz**2 / (2.0 * stop_acc) - vz * batch.dt_s, 0.0)
        low = clear - brake < p.descend_stop_clearance_m
        vz_des = np.where(low, np.maximum(vz_des, 0.0), vz_des)
        climb = (p.descend_stop_clearance_m - clear) / (0.5 * p.obstacle_lookahead_s)
        vz_des = np.maximum(vz_des, climb)
        a = np.clip((vz_des - vz) / dt, -acc, acc)
        return np.where(started | prev, a, a_ck)


# --------------------------------------------------------------------------------------------
# Vectorised helpers
# --------------------------------------------------------------------------------------------


def decode_intent(code: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode TCAS intent codes (k,) int16.

    Returns
    -------
    equipped : (k,) bool
        The sender runs this TCAS logic.
    sense : (k,) int64
        Its RA sense: +1 up, -1 down, 0 none (0 too where not equipped).
    strength : (k,) int64
        Its RA strength: 0 none, 1 level off, 2 climb/descend, 3 increase.
    """
    code = np.asarray(code).astype(np.int64)
    equipped = (code >> 8) == (INTENT_EQUIPPED >> 8)
    bits = np.where(equipped, code & 3, 0)
    sense = np.where(bits == 1, 1, np.where(bits == 2, -1, 0))
    return equipped, sense, np.where(equipped, (code >> 2) & 3, 0)


def _first_per_owner(
    mask: np.ndarray, key: np.ndarray, eid: np.ndarray, owner: np.ndarray, m: int
) -> np.ndarray:
    """Per owner, the entry with the smallest ``key`` (then eid) among ``mask``; -1 if none."""
    res = np.full(m, -1, dtype=np.int64)
    idx = np.flatnonzero(mask)
    if idx.size:
        idx = idx[np.lexsort((eid[idx], key[idx], owner[idx]))]
        own = owner[idx]
        first = np.ones(idx.size, bool)
        first[1:] = own[1:] != own[:-1]
        res[own[first]] = idx[first]
    return res


def _goal(vz: np.ndarray, target: np.ndarray, sense: np.ndarray) -> np.ndarray:
    """Vertical rate a demand asks for (k,) [m/s]: 0 to level off, else at least ``target``."""
    keep = np.where(sense > 0, np.maximum(vz, target), np.minimum(vz, target))
    return np.where(target == 0.0, 0.0, keep)


def _ramp(v0: np.ndarray, goal: np.ndarray, acc, t) -> tuple[np.ndarray, np.ndarray]:
    """Displacement [m] and final rate [m/s] after ``t`` changing rate ``v0`` toward ``goal``
    at ``acc`` (then held). All arrays (k,)."""
    dv = goal - v0
    ta = np.minimum(t, np.abs(dv) / acc)
    step = np.sign(dv) * acc * ta
    return v0 * ta + 0.5 * step * ta + goal * (t - ta), v0 + step


def _climb(
    vz0: np.ndarray,
    target: np.ndarray,
    sense: np.ndarray,
    delay: float,
    acc: float,
    t: np.ndarray,
    first: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Own vertical displacement after ``t`` [m] flying the standard response.

    During the pilot ``delay`` the rate ``vz0`` is kept, or, with ``first = (goal, acc)``, the
    demand being flown goes on (rate toward ``goal`` at that acceleration); then the rate changes
    at ``acc`` toward ``max(v, target)`` (upward sense) or ``min(v, target)`` (downward), ``v``
    the rate at the end of the delay, or exactly 0 for a zero target (level off), and is held.
    All arrays (k,).
    """
    t1 = np.minimum(t, delay)
    if first is None:
        d1, v1 = vz0 * t1, vz0
    else:
        d1, _ = _ramp(vz0, first[0], first[1], t1)
        _, v1 = _ramp(vz0, first[0], first[1], delay)
    d2, _ = _ramp(v1, _goal(v1, target, sense), acc, np.maximum(t - delay, 0.0))
    return d1 + d2


def _separation(
    sense,
    z,
    vz,
    zi,
    vzi,
    t,
    rate,
    delay,
    acc,
    coordinated=None,
    rate_i=0.0,
    acc_i=1.0,
    first=None,
    chase=None,
) -> np.ndarray:
    """Predicted vertical separation at ``t`` in the direction of ``sense`` [m] (k,).

    Where ``chase`` (a vertical chase: no horizontal closure, the aircraft stay close
    horizontally), the smallest separation over ``(0, t]`` instead (sampled at ``t / 8``
    steps), so that a sense crossing the intruder's altitude on the way counts as crossing.

    The own aircraft flies the response (``rate``, ``delay``, ``acc``; ``first``: the demand
    flown during the delay, see :func:`_climb`); the intruder keeps its vertical rate, or, where
    ``coordinated``, flies the complementary RA (the strength it broadcasts: target rate
    ``rate_i``) at ``acc_i`` from now.
    """
    sense = np.asarray(sense, dtype=np.float64)

    def at(tt):
        own = z + _climb(vz, sense * rate, sense, delay, acc, tt, first)
        intruder = zi + vzi * tt
        if coordinated is not None and np.any(coordinated):
            resp = zi + _climb(vzi, -sense * rate_i, -sense, 0.0, acc_i, tt)
            intruder = np.where(coordinated, resp, intruder)
        return sense * (own - intruder)

    sep = at(t)
    if chase is not None and np.any(chase):
        for f in (0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875):  # samples in time, not agents
            sep = np.where(chase, np.minimum(sep, at(t * f)), sep)
    return sep


def _choose_sense(
    z, vz, zi, vzi, t, alim, desc_ok, climbs_on_tie, rate, delay, acc, bias=0.5, chase=None
) -> np.ndarray:
    """Geometric sense choice (k,) int8: +1 up, -1 down (see the module docstring).

    Off co-altitude the non-crossing sense (up when above the intruder) is kept unless it misses
    ALIM and the crossing one predicts at least ``bias`` x ALIM more; at co-altitude the sense
    with the larger predicted separation, ``climbs_on_tie`` deciding exact ties.
    """
    k = np.shape(z)[0]
    up, down = np.ones(k), -np.ones(k)
    sep_up = _separation(up, z, vz, zi, vzi, t, rate, delay, acc, chase=chase)
    sep_dn = _separation(down, z, vz, zi, vzi, t, rate, delay, acc, chase=chase)
    dz = z - zi
    nc = np.where(dz > 0.5, 1, np.where(dz < -0.5, -1, 0))
    sep_nc = np.where(nc > 0, sep_up, sep_dn)
    sep_cx = np.where(nc > 0, sep_dn, sep_up)
    cross = (sep_nc < alim) & (sep_cx >= sep_nc + bias * alim)
    best = np.where(np.abs(sep_up - sep_dn) < 1e-6, np.where(climbs_on_tie, 1, -1),
                    np.where(sep_up > sep_dn, 1, -1))  # fmt: skip
    sense = np.where(nc != 0, np.where(cross, -nc, nc), best)
    return np.where(desc_ok, sense, 1).astype(np.int8)


def _choose_strength(sense, z, vz, zi, vzi, t, alim, rate, delay, acc, chase=None) -> np.ndarray:
    """Least disruptive strength achieving ALIM (k,): level off, else climb/descend."""
    sep_lvl = _separation(sense, z, vz, zi, vzi, t, 0.0, delay, acc, chase=chase)
    return np.where(sep_lvl >= alim, LEVEL_OFF, CORRECTIVE).astype(np.int8)


def _reset(state, rows: np.ndarray) -> None:
    """Clear of conflict: back to the column defaults."""
    if not rows.any():
        return
    for key, spec in Tcas.state_columns.items():
        state[key][rows] = spec.default
