"""The three guidance plugins of the paper, entry-point group ``airspace.guidance``.

* ``iafb``: collision avoidance > information gathering (IAFB) > course keeping (Fig. 1);
* ``avoidance``: collision avoidance > course keeping (the paper's "w/o IAFB");
* ``none``: course keeping only, the core's own law (:class:`airspace.guidance.NoGuidance`),
  re-exported here for the entry point this distribution declared before the core had it.

Each decides for all of its agents in one vectorised call. They share one implementation
(:class:`_PaperGuidance`) that differs only by whether the information gathering layer is on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt

from airspace.guidance import (
    Col,
    GuidanceBatch,
    GuidanceOutput,
    NoGuidance,
    NoParams,
    PluginContext,
    SeparationContext,
    col,
)

from ._kernels import any_per_row, recognised_tracks, riskiest, to_body
from .avoidance import min_norm_command, risk, risk_constraints, single_command
from .iafb import iafb_command, next_hold, rearm_threshold
from .information import InfoRate, ray_fan_info, wall_corner_info


class AvoidanceParams(BaseModel):
    """Collision avoidance (Eqs. 16-25).

    ``defaults`` says where the parameters left unset (``None``) take their values:

    * ``scenario`` (the default): from the scenario's separation standards in the plugin
      context (``ctx.separation``): R0 = the loss-of-separation radius, the vertical window =
      its half height, the TCPA horizon = the conflict look-ahead; avoid mode keeps progress
      along the route (``avoid_command: progress``) and has hysteresis (``exit_risk`` 0.4,
      ``min_avoid_s`` 2 s), so that it does not flip in and out at phi = 1/2.
    * ``paper``: the values of the paper's two-aircraft encounter (``experiments/higuchi2011/EQUATIONS.md``
      Section 5):
      R0 = 45 m, no vertical window, no TCPA horizon, Eq. 22 as printed
      (``avoid_command: paper``), no hysteresis (exit at phi = 1/2, no minimum time).
      ``worlds/paper_wall.yaml`` and the reference simulator set it.

    A value given explicitly always wins over either source.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    defaults: Literal["scenario", "paper"] = "scenario"
    r0_m: PositiveFloat | None = None  # safety range R0: phi(R0) = 1/2 (D3) [m]
    risk_form: Literal["exponential", "gaussian", "cauchy"] = "exponential"
    rearm_tcpa_s: float = Field(1.0, ge=0.0)  # re-engage after a pass only if TCPA > this
    multi_intruder: Literal["min_norm", "highest_risk"] = "min_norm"
    max_track_age_s: PositiveFloat = 1.0  # older tracks are no longer "recognised"
    # ignore tracks farther above/below than this [m] (give a large number for "all heights")
    vertical_window_m: PositiveFloat | None = None
    # engage only for a closest approach within this time [s] (a large number: any time ahead)
    tcpa_max_s: PositiveFloat | None = None
    # "paper": Eq. 22, the minimum-norm input; "progress": the input closest to course keeping
    # that meets the same risk-rate constraints, with a speed floor (see the README)
    avoid_command: Literal["paper", "progress"] | None = None
    # "progress" only: avoid mode does not slow below this fraction of the reference speed
    # (nor below the aircraft's v_min)
    progress_speed_ratio: float = Field(0.5, ge=0.0, le=1.0)
    # hysteresis: avoid mode is entered when phi > 1/2 and left only when the risk of every
    # recognised intruder ahead (TCPA > 0) has fallen to this value or below, and every one
    # already passed (TCPA <= 0) is far enough that the risk of its present range has too
    # (1/2: no hysteresis, the paper's switching)
    exit_risk: float | None = Field(None, gt=0.0, le=0.5)
    # ... and once entered it lasts at least this long (on course keeping when nothing is
    # left to avoid, e.g. just past the CPA) [s]
    min_avoid_s: float | None = Field(None, ge=0.0)


#: The paper encounter's values of the parameters that ``defaults`` fills in.
PAPER_DEFAULTS = {"r0_m": 45.0, "vertical_window_m": None, "tcpa_max_s": None,
                  "avoid_command": "paper", "exit_risk": 0.5, "min_avoid_s": 0.0}  # fmt: skip
#: Hysteresis of ``defaults: scenario``: exit risk and minimum time in avoid mode [s].
SCENARIO_EXIT_RISK, SCENARIO_MIN_AVOID_S = 0.4, 2.0
#: Gain pulling the speed back up to the progress floor in avoid mode [1/s].
FLOOR_GAIN_PER_S = 0.5


@dataclass(frozen=True, slots=True)
class Effective:
    """The parameters a plugin instance runs with, after ``defaults`` filled the gaps."""

    r0_m: float  # [m]
    vertical_window_m: float | None  # None: any height [m]
    tcpa_max_s: float | None  # None: any time ahead [s]
    avoid_command: str  # "paper" or "progress"
    exit_risk: float  # avoid mode is left when the risk falls to this (1/2: no hysteresis)
    min_avoid_s: float  # minimum time in avoid mode [s]

    @classmethod
    def resolve(cls, p: AvoidanceParams, ctx: PluginContext | None) -> Effective:
        """Explicit params, else the paper's values or the scenario's separation."""
        if p.defaults == "paper":
            base = dict(PAPER_DEFAULTS)
        else:
            sep = getattr(ctx, "separation", None) or SeparationContext()
            base = {"r0_m": sep.horizontal_m, "vertical_window_m": sep.vertical_m,
                    "tcpa_max_s": sep.lookahead_s, "avoid_command": "progress",
                    "exit_risk": SCENARIO_EXIT_RISK,
                    "min_avoid_s": SCENARIO_MIN_AVOID_S}  # fmt: skip
        for k in base:
            v = getattr(p, k)
            if v is not None:
                base[k] = v
        return cls(**base)


class IafbParams(AvoidanceParams):
    """Avoidance plus information gathering (Eqs. 1-15)."""

    i_r: float = Field(0.9, gt=0.0, le=1.0)  # information acquisition requirement I_R
    k_e_per_s: PositiveFloat = 0.5  # IAFB gain k_E
    focus_time_s: PositiveFloat = 12.0  # Delta t: x_P = V0 * Delta t (Eq. 7)
    theta_p_deg: float = Field(45.0, gt=0.0, lt=90.0)  # half apex angle of the triangle (D2)
    info_model: Literal["rays", "wall_corner"] = "rays"
    wall_corner_m: tuple[float, float] = (0.0, 0.0)  # info_model "wall_corner": corner A
    wall_dir: tuple[float, float] = (0.0, 1.0)  # ... and the direction the wall extends from A
    n_rays: PositiveInt = 128  # info_model "rays": rays per fan
    fd_step_s: PositiveFloat = 0.05  # ... finite-difference step of the rate coefficients
    # ... what I_L is measured against: "focus", the whole focused triangle (the paper's rule,
    # the default of ``defaults: paper``), or "airspace", its part outside buildings (the
    # default of ``defaults: scenario``); see the README, "Information between walls"
    info_basis: Literal["focus", "airspace"] | None = None
    # ... the fan follows the flight path's elevation (False: horizontal at flight altitude)
    fan_follows_path: bool = True


_AVOID_STATE: dict[str, Col] = {
    "risk": col(np.float64, default=0.0),  # perceived risk: max phi over recognised tracks
    "tcpa_s": col(np.float64, default=0.0, unit="s"),  # TCPA of that track
    "ca_hold": col(np.bool_, default=False),  # A-10 re-arm latch
    "last_mode": col(np.int8, default=0),  # mode of the previous decision
    "avoid_t0_s": col(np.float64, default=0.0, unit="s"),  # when avoid mode was last entered
}


class _PaperGuidance:
    """Shared decide(): avoidance, then (optionally) IAFB, else course keeping."""

    name: ClassVar[str]
    api_version: ClassVar[int] = 1
    summary: ClassVar[str]
    Params: ClassVar[type[BaseModel]]
    state_columns: ClassVar[dict[str, Col]]
    modes: ClassVar[tuple[str, ...]]
    uses_iafb: ClassVar[bool]

    def __init__(self, params: Any, ctx: PluginContext) -> None:
        self.p = params
        self.city = ctx.city
        self.eff = Effective.resolve(params, ctx)
        log = getattr(ctx, "log", None)
        if log is not None:
            log.debug("%s runs with %s (defaults: %s)", self.name, self.eff, params.defaults)
        self._avoid_code = self.modes.index("avoid")
        self._iafb_code = self.modes.index("iafb") if self.uses_iafb else -1

    # ---------------------------------------------------------------------------------------
    def _avoidance(
        self, batch: GuidanceBatch, psi: np.ndarray, hold: np.ndarray, was_avoiding: np.ndarray
    ):
        """Risk of every track and the avoidance command per row (Eqs. 16-25).

        Hysteresis: a row already avoiding keeps every recognised track whose risk exceeds
        ``exit_risk`` (any risk during its first ``min_avoid_s``, and it stays in avoid mode
        that long) as a constraint; the others need phi > 1/2 to engage. A kept track with phi <= 1/2 has d >= 0 (Eq. 19 lets its risk
        rise to 1/2 at the CPA), so under ``progress`` course keeping wins as soon as it is safe.
        """
        p, e, tr, m = self.p, self.eff, batch.tracks, batch.pos.shape[0]
        # Only recognised tracks count (an unrecognised one has no risk, constrains nothing and
        # is never the riskiest: a row with none keeps risk 0): the law runs on those alone,
        # in their order, so each value below is what it would be among all the tracks.
        f = np.ascontiguousarray
        window = e.vertical_window_m
        _, own, rel, rel_v, psi_o = recognised_tracks(
            f(tr.pos, np.float64), f(tr.vel, np.float64), f(tr.age_s, np.float64),
            f(tr.owner, np.int64), f(batch.pos, np.float64), f(batch.vel, np.float64),
            f(psi, np.float64), float(p.max_track_age_s), 0.0 if window is None else window,
            window is not None,
        )  # fmt: skip
        cos, sin = np.cos(psi_o), np.sin(psi_o)
        rc = risk_constraints(to_body(rel, cos, sin), to_body(rel_v, cos, sin), e.r0_m,
                              p.risk_form)  # fmt: skip
        in_hold = was_avoiding & (batch.t_s - batch.state["avoid_t0_s"] < e.min_avoid_s)
        thr = np.where(in_hold, 0.0, np.where(was_avoiding, e.exit_risk, 0.5))
        risky = rc.phi > thr[own]
        if e.tcpa_max_s is not None:
            risky &= rc.tcpa <= e.tcpa_max_s
        active = risky & (rc.tcpa > rearm_threshold(hold, p.rearm_tcpa_s)[own])
        passed = any_per_row(own, risky & (rc.tcpa <= 0.0), m)

        # Perceived risk (Fig. 8) and its TCPA: the riskiest recognised track of each row.
        risk_row, tcpa_row = riskiest(own, rc.phi, rc.tcpa, m)

        a = np.flatnonzero(active)
        progress = e.avoid_command == "progress"
        a0 = batch.acc_ck[:, :2] if progress else None  # reference input: course keeping
        d = rc.d
        if not progress:  # Eq. 22 has no "do nothing" candidate: a kept track holds its risk
            d = np.where(rc.phi <= 0.5, np.minimum(d, 0.0), d)
        if p.multi_intruder == "min_norm":
            acc, avoiding = min_norm_command(
                own[a], rc.c[a], d[a], rc.phi[a], rc.tcpa[a], m, a0
            )
        else:  # highest risk first: serve only the riskiest active track
            o = own[a]
            pick = np.lexsort((a, rc.tcpa[a], -rc.phi[a], o))
            top = a[pick[np.r_[True, o[pick][1:] != o[pick][:-1]]]] if a.size else a
            acc, avoiding = np.zeros((m, 2)), np.zeros(m, dtype=bool)
            if progress:
                ref = a0[own[top]]
                d_ref = np.minimum(d[top] - (rc.c[top] * ref).sum(1), 0.0)
                acc[own[top]] = ref + single_command(rc.c[top], d_ref)
            else:
                acc[own[top]] = single_command(rc.c[top], d[top])
            avoiding[own[top]] = True
        # minimum time in avoid mode, and (with hysteresis) an intruder just passed that is
        # still near (the risk of its present range above exit_risk): the row stays in avoid
        # mode on course keeping with nothing left to avoid, so that a pass followed by the
        # turn back to the route is one episode, not a flip per decision
        stay = in_hold
        if e.exit_risk < 0.5:
            near_phi, _ = risk(np.hypot(rel[:, 0], rel[:, 1]), e.r0_m, p.risk_form)
            near = (rc.tcpa <= 0.0) & (near_phi > e.exit_risk)
            lingering = any_per_row(own, near, m)
            stay = stay | (was_avoiding & lingering)
        idle = stay & ~avoiding
        acc[idle] = batch.acc_ck[idle, :2]
        avoiding = avoiding | stay
        if progress:  # never slow below the progress floor while avoiding
            v0 = np.hypot(batch.vel[:, 0], batch.vel[:, 1])
            floor = np.maximum(batch.v_min, p.progress_speed_ratio * batch.v_ref_mps)
            acc[:, 0] = np.maximum(acc[:, 0], FLOOR_GAIN_PER_S * (floor - v0))
        return acc, avoiding, passed, risk_row, tcpa_row

    def _information(self, batch: GuidanceBatch, psi: np.ndarray, v0: np.ndarray) -> InfoRate:
        """I_L and its rate model with the configured information model."""
        p = self.p
        theta = np.deg2rad(p.theta_p_deg)
        if p.info_model == "wall_corner":
            return wall_corner_info(
                batch.pos[:, :2], psi, v0, np.array(p.wall_corner_m), np.array(p.wall_dir),
                p.focus_time_s, theta,
            )
        basis = p.info_basis or ("focus" if p.defaults == "paper" else "airspace")
        return ray_fan_info(
            self.city, batch.pos, psi, v0, p.focus_time_s, theta, p.n_rays, p.fd_step_s,
            vz=batch.vel[:, 2] if p.fan_follows_path else None, basis=basis,
        )  # fmt: skip

    # ---------------------------------------------------------------------------------------
    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        m = batch.pos.shape[0]
        if m == 0:
            return
        state = batch.state
        psi = np.asarray(batch.heading_rad, dtype=float)
        v0 = np.hypot(batch.vel[:, 0], batch.vel[:, 1])
        hold = state["ca_hold"].astype(bool)
        was_avoiding = state["last_mode"] == self._avoid_code

        acc_ca, avoiding, passed, risk_row, tcpa_row = self._avoidance(
            batch, psi, hold, was_avoiding
        )
        acc = batch.acc_ck[:, :2].copy()
        mode = np.zeros(m, dtype=np.int8)
        if self.uses_iafb:
            info = self._information(batch, psi, v0)
            acc_ig, on = iafb_command(info, batch.acc_ck[:, :2], self.p.i_r, self.p.k_e_per_s)
            acc = np.where(on[:, None], acc_ig, acc)
            mode[on] = self._iafb_code
            state["il"][:] = info.il
            state["il_rate_ck"][:] = (
                info.f0 + info.fx * batch.acc_ck[:, 0] + info.fy * batch.acc_ck[:, 1]
            )
        acc = np.where(avoiding[:, None], acc_ca, acc)  # Fig. 1: high risk overrides all
        mode[avoiding] = self._avoid_code

        out.acc_cmd[:, :2] = acc
        out.mode[:] = mode
        state["risk"][:] = risk_row
        state["tcpa_s"][:] = tcpa_row
        state["ca_hold"][:] = next_hold(hold, was_avoiding, avoiding, passed)
        state["last_mode"][:] = mode
        state["avoid_t0_s"][:] = np.where(avoiding & ~was_avoiding, batch.t_s, state["avoid_t0_s"])


class IafbGuidance(_PaperGuidance):
    """Higuchi et al. (2011): avoidance > information amount feedback > course keeping."""

    name: ClassVar[str] = "iafb"
    summary: ClassVar[str] = "Risk-function avoidance with information amount feedback (IAFB)"
    Params: ClassVar[type[BaseModel]] = IafbParams
    state_columns: ClassVar[dict[str, Col]] = {
        **_AVOID_STATE,
        "il": col(np.float64, default=1.0),  # information of localization I_L
        "il_rate_ck": col(np.float64, default=0.0, unit="1/s"),  # dI_L/dt under course keeping
    }
    modes: ClassVar[tuple[str, ...]] = ("course", "iafb", "avoid")
    mode_kinds: ClassVar[dict[str, str]] = {"iafb": "information", "avoid": "resolution"}
    uses_iafb: ClassVar[bool] = True


class AvoidanceGuidance(_PaperGuidance):
    """Higuchi et al. (2011) without IAFB: risk-function avoidance > course keeping."""

    name: ClassVar[str] = "avoidance"
    summary: ClassVar[str] = "Risk-function collision avoidance (paper's 'w/o IAFB')"
    Params: ClassVar[type[BaseModel]] = AvoidanceParams
    state_columns: ClassVar[dict[str, Col]] = dict(_AVOID_STATE)
    modes: ClassVar[tuple[str, ...]] = ("course", "avoid")
    mode_kinds: ClassVar[dict[str, str]] = {"avoid": "resolution"}
    uses_iafb: ClassVar[bool] = False


# ``none`` is the core's own law (airspace.guidance.NoGuidance); it is re-exported here because
# installed copies of this distribution still name it in their ``none`` entry point.
__all__ = ["AvoidanceGuidance", "IafbGuidance", "NoGuidance", "NoParams"]

