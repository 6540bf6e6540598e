"""A standalone reference simulator of the paper's scenario (Sec. 4, ``experiments/higuchi2011/EQUATIONS.md`` Sec. 5).

It drives the *plugin classes* through the plugin contract (it builds ``GuidanceBatch``,
``Tracks`` and ``GuidanceOutput`` by hand), so the code path is the one the engine uses; only
the world around the plugin is simplified to the paper's: point-mass evaders (RK4, inputs held
for one step, dt = 0.02 s), constant-velocity intruders, a thin wall on the positive y axis, a
visual sensor that needs a clear line of sight and the intruder in the forward half-plane, and
the course-keeping law (Eq. 13) computed here as the engine would pre-fill it.

All initial conditions of a study run side by side as rows of one batch: evader ``r`` only
ever tracks intruder ``r``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from airspace.guidance import (
    SOURCE_VISUAL,
    GuidanceBatch,
    GuidanceOutput,
    PluginContext,
    Tracks,
)

from .information import wall_corner_info
from .plugins import AvoidanceGuidance, IafbGuidance, NoGuidance
from .wallworld import WallGeometry

F64 = NDArray[np.float64]
PLUGINS = {c.name: c for c in (IafbGuidance, AvoidanceGuidance, NoGuidance)}


@dataclass(frozen=True)
class Scenario:
    """The paper's encounter; defaults from ``experiments/higuchi2011/EQUATIONS.md`` Section 5."""

    y0_m: tuple[float, ...] = (0.0, -10.0, -20.0, -30.0, -40.0)  # evader start y
    x0_m: float = -150.0  # evader start x
    v0_mps: float = 10.0  # evader start speed (heading 0)
    intruder_start_m: tuple[float, float] = (40.0, 50.0)
    intruder_speed_mps: float = 2.5  # D1: the paper prints 10 m/s
    intruder_heading_rad: float = -np.pi / 2  # flying towards -y
    altitude_m: float = 50.0  # both aircraft; the wall is taller
    wall_length_m: float = 1000.0
    wall_height_m: float = 200.0
    v_ref_mps: float = 10.0  # course keeping V_R
    psi_ref_rad: float = 0.0  # course keeping psi_R
    k_v_per_s: float = 0.2
    k_psi_per_s: float = 0.2
    acc_limit_mps2: float = 1.0  # component-wise box
    v_min_mps: float = 1.0
    dt_s: float = 0.02
    t_end_s: float = 40.0


@dataclass
class Run:
    """Time histories of one study, (steps,) or (steps, m, ...) arrays."""

    scenario: Scenario
    guidance: str
    t: F64  # (s,) [s]
    pos: F64  # (s, m, 2) evader [m]
    speed: F64  # (s, m) [m/s]
    psi: F64  # (s, m) [rad]
    acc: F64  # (s, m, 2) applied body inputs (after the envelope clip) [m/s^2]
    mode: NDArray[np.int8]  # (s, m) mode index into the plugin's modes
    modes: tuple[str, ...]
    il: F64  # (s, m) I_L (the plugin's own; analytic trapezoid for plugins without one)
    risk: F64  # (s, m) perceived risk
    visible: NDArray[np.bool_]  # (s, m) intruder recognised
    intruder: F64  # (s, m, 2) [m]
    summary: list[dict] = field(default_factory=list)


def _course_keeping(sc: Scenario, speed: F64, psi: F64) -> F64:
    """Eq. 13 in body axes, (m,) -> (m, 3) [m/s^2]; the engine pre-fills the same."""
    dpsi = np.angle(np.exp(1j * (sc.psi_ref_rad - psi)))
    acc = np.zeros((speed.size, 3))
    acc[:, 0] = sc.k_v_per_s * (sc.v_ref_mps - speed)
    acc[:, 1] = speed * sc.k_psi_per_s * dpsi
    return acc


def _deriv(state: F64, acc: F64) -> F64:
    """Point mass (x, y, V, psi) with body inputs, (m, 4) -> (m, 4)."""
    v, psi = state[:, 2], state[:, 3]
    return np.stack(
        [v * np.cos(psi), v * np.sin(psi), acc[:, 0], acc[:, 1] / np.maximum(v, 1e-6)], 1
    )


def _rk4(state: F64, acc: F64, dt: float) -> F64:
    k1 = _deriv(state, acc)
    k2 = _deriv(state + 0.5 * dt * k1, acc)
    k3 = _deriv(state + 0.5 * dt * k2, acc)
    k4 = _deriv(state + dt * k3, acc)
    return state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _ro(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def simulate(guidance: str, params: dict | None = None, scenario: Scenario | None = None) -> Run:
    """Run the scenario for every y0 with one guidance plugin.

    Parameters
    ----------
    guidance : {"iafb", "avoidance", "none"}
        Plugin name.
    params : dict, optional
        Plugin parameters (validated by the plugin's ``Params``); unless given, ``defaults`` is
        ``paper`` (the paper's R0, no vertical window, no TCPA horizon, Eq. 22) and, for
        ``iafb``, the information model is the paper's ``wall_corner`` trapezoid.
    scenario : Scenario, optional
        Defaults to the paper's (with the 2.5 m/s intruder, D1).

    Returns
    -------
    Run
    """
    sc = scenario or Scenario()
    cls = PLUGINS[guidance]
    kw = dict(params or {})
    if guidance != "none":  # the paper's values, not a scenario's separation
        kw.setdefault("defaults", "paper")
    if guidance == "iafb":
        kw.setdefault("info_model", "wall_corner")
    plugin_params = cls.Params(**kw)
    wall = WallGeometry.paper_wall(sc.wall_length_m, sc.wall_height_m)
    ctx = PluginContext(
        rng=np.random.default_rng(0), city=wall, log=logging.getLogger(__name__), dt_s=sc.dt_s
    )
    plugin = cls(plugin_params, ctx)

    m = len(sc.y0_m)
    rows = np.arange(m)
    state = np.zeros((m, 4))
    state[:, 0] = sc.x0_m
    state[:, 1] = sc.y0_m
    state[:, 2] = sc.v0_mps
    cols = {k: np.full(m, c.default, dtype=c.dtype) for k, c in cls.state_columns.items()}
    vi = sc.intruder_speed_mps * np.array(
        [np.cos(sc.intruder_heading_rad), np.sin(sc.intruder_heading_rad)]
    )
    p_i0 = np.array(sc.intruder_start_m, dtype=float)

    n = round(sc.t_end_s / sc.dt_s) + 1
    t = np.arange(n) * sc.dt_s
    rec = {
        "pos": np.zeros((n, m, 2)), "speed": np.zeros((n, m)), "psi": np.zeros((n, m)),
        "acc": np.zeros((n, m, 2)), "mode": np.zeros((n, m), np.int8), "il": np.ones((n, m)),
        "risk": np.zeros((n, m)), "visible": np.zeros((n, m), bool),
        "intruder": np.zeros((n, m, 2)),
    }
    z = np.full(m, sc.altitude_m)
    ones = np.ones(m)
    for k in range(n):  # time steps; everything inside is vectorised over the rows
        p_int = np.broadcast_to(p_i0 + vi * t[k], (m, 2))
        pos3 = np.column_stack([state[:, :2], z])
        int3 = np.column_stack([p_int, z])
        heading = state[:, 3]
        fwd = np.column_stack([np.cos(heading), np.sin(heading)])
        ahead = ((p_int - state[:, :2]) * fwd).sum(1) > 0.0
        seen = ahead & ~wall.occluded(pos3, int3)
        c = int(seen.sum())
        tracks = Tracks(
            ptr=np.r_[0, np.cumsum(seen)].astype(np.int64),
            owner=rows[seen].astype(np.int64),
            eid=(1000 + rows[seen]).astype(np.int64),
            pos=_ro(int3[seen].copy()),
            vel=_ro(np.tile(np.r_[vi, 0.0], (c, 1))),
            age_s=_ro(np.zeros(c)),
            source=np.full(c, SOURCE_VISUAL, np.int8),
            cooperative=np.zeros(c, bool),
            priority=np.zeros(c, np.int8),
            intent=np.zeros(c, np.int16),
        )
        vel3 = np.column_stack([state[:, 2, None] * fwd, np.zeros(m)])
        acc_ck = _course_keeping(sc, state[:, 2], heading)
        batch = GuidanceBatch(
            t_s=float(t[k]), dt_s=sc.dt_s, eid=rows.astype(np.int64), pos=_ro(pos3),
            vel=_ro(vel3), heading_rad=_ro(heading.copy()),
            target=_ro(np.column_stack([np.full(m, 1e4), state[:, 1], z])),
            psi_ref_rad=_ro(np.full(m, sc.psi_ref_rad)), v_ref_mps=_ro(sc.v_ref_mps * ones),
            acc_ck=_ro(acc_ck.copy()), accel_max=_ro(sc.acc_limit_mps2 * ones),
            v_min=_ro(sc.v_min_mps * ones), v_max=_ro(30.0 * ones), climb_max=_ro(5.0 * ones),
            descent_max=_ro(5.0 * ones), turn_rate_max=_ro(np.ones(m)), floor_m=_ro(0.0 * ones),
            priority=np.zeros(m, np.int8), cooperative=np.zeros(m, bool), tracks=tracks,
            state=cols,
        )
        out = GuidanceOutput(
            acc_cmd=acc_ck.copy(), mode=np.zeros(m, np.int8), intent=np.zeros(m, np.int16)
        )
        plugin.decide(batch, out)
        if not np.isfinite(out.acc_cmd).all():
            raise FloatingPointError(f"{guidance}: non-finite command at t={t[k]:.2f} s")
        # Envelope: component-wise box, and never decelerate below v_min.
        acc = np.clip(out.acc_cmd[:, :2], -sc.acc_limit_mps2, sc.acc_limit_mps2)
        acc[:, 0] = np.maximum(acc[:, 0], np.minimum(0.0, (sc.v_min_mps - state[:, 2]) / sc.dt_s))

        rec["pos"][k], rec["speed"][k], rec["psi"][k] = state[:, :2], state[:, 2], state[:, 3]
        rec["acc"][k], rec["mode"][k], rec["visible"][k] = acc, out.mode, seen
        rec["intruder"][k] = p_int
        rec["risk"][k] = cols.get("risk", np.zeros(m))
        if "il" in cols:
            rec["il"][k] = cols["il"]
        state = _rk4(state, acc, sc.dt_s)

    if "il" not in cols:  # diagnostic: the analytic I_L along the flown path
        flat = rec["pos"].reshape(-1, 2)
        rec["il"] = wall_corner_info(
            flat, rec["psi"].ravel(), rec["speed"].ravel(), np.zeros(2), np.array([0.0, 1.0]),
            12.0, np.deg2rad(45.0),
        ).il.reshape(n, m)
    run = Run(sc, guidance, t, modes=cls.modes, **rec)
    run.summary = summarize(run)
    return run


def summarize(run: Run) -> list[dict]:
    """One row per y0: minimum distance, group, detection time, I_L before detection."""
    d = np.linalg.norm(run.pos - run.intruder, axis=2)  # (s, m)
    k_min = d.argmin(0)
    m = d.shape[1]
    cols = np.arange(m)
    vi = run.intruder[1] - run.intruder[0]
    ahead = ((run.pos[k_min, cols] - run.intruder[k_min, cols]) * vi).sum(1)
    seen_any = run.visible.any(0)
    k_det = np.where(seen_any, run.visible.argmax(0), run.t.size)
    before = np.arange(run.t.size)[:, None] < k_det[None, :]
    il_before = np.where(before, run.il, np.inf).min(0)
    turn = np.sign(np.angle(np.exp(1j * run.psi[k_min, cols])))
    # Flying through the wall (nothing in the paper's laws, or here, prevents it; D8).
    sc = run.scenario
    wall = WallGeometry.paper_wall(sc.wall_length_m, sc.wall_height_m)
    z = np.full((run.t.size - 1) * m, sc.altitude_m)
    a = np.column_stack([run.pos[:-1].reshape(-1, 2), z])
    b = np.column_stack([run.pos[1:].reshape(-1, 2), z])
    hit = wall.occluded(a, b).reshape(-1, m)
    k_hit = np.where(hit.any(0), hit.argmax(0) + 1, -1)
    return [
        {
            "y0_m": run.scenario.y0_m[r],
            "guidance": run.guidance,
            "min_distance_m": float(d[k_min[r], r]),
            "t_min_s": float(run.t[k_min[r]]),
            "group": "B" if ahead[r] > 0.0 else "A",
            "t_detect_s": float(run.t[k_det[r]]) if seen_any[r] else float("nan"),
            "min_il_before_detect": float(il_before[r]),
            "speed_at_detect_mps": float(run.speed[min(k_det[r], run.t.size - 1), r]),
            "x_at_detect_m": float(run.pos[min(k_det[r], run.t.size - 1), r, 0]),
            "range_at_detect_m": float(d[min(k_det[r], run.t.size - 1), r]),
            "min_speed_mps": float(run.speed[:, r].min()),
            "heading_at_cpa_deg": float(np.rad2deg(run.psi[k_min[r], r])),
            "t_through_wall_s": float(run.t[k_hit[r]]) if k_hit[r] >= 0 else float("nan"),
            "turn_at_cpa": "left" if turn[r] > 0 else "right",
            "avoid_time_s": float(
                (run.mode[:, r] == run.modes.index("avoid")).sum() * run.scenario.dt_s
            )
            if "avoid" in run.modes
            else 0.0,
        }
        for r in range(m)
    ]


def literal(scenario: Scenario | None = None) -> Scenario:
    """The scenario with the paper's printed 10 m/s intruder (D1)."""
    return replace(scenario or Scenario(), intruder_speed_mps=10.0)
