"""Encounter tests of a plugin on the real engine: a small scenario built from given states.

:func:`simulate` flies ``n`` aircraft from given positions and velocities with one plugin class,
in closed loop, through the engine itself (:class:`airspace.Simulation`: its sensors, conflict
detection, course keeping, flight envelope and integrator), on an open field or a
:class:`~airspace.testing.BoxCity` turned into real buildings. It records, at every decision,
what the plugin saw and what it wrote. There is no second simulator: what a plugin does here is
what it does in a run.

The scenario: ``run.dt_s`` is the decision step ``dt_s`` (every system runs every step), every
aircraft is of one type with the envelope of :data:`BENCH_ENVELOPE` (``envelope`` overrides it)
and near-perfect sensors (visual all round and cooperative without dropouts, both out to
100 km, observed every step), one ``flights`` route each (start state, then one waypoint:
``target`` at ``v_ref_mps``; default 100 km straight ahead at the start altitude and speed),
and the scenario schema's default separation and course-keeping gains.
"""

from __future__ import annotations

import itertools
import json
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel

from airspace.guidance import GuidanceBatch, GuidanceOutput, registry
from airspace.testing.batches import BENCH_ENVELOPE, BoxCity

__all__ = ["BENCH_ENVELOPE", "Trajectory", "simulate"]

_RANGE_M = 1.0e5  # sensor range of the bench's aircraft type [m]
_serial = itertools.count()


@dataclass(frozen=True, slots=True)
class Trajectory:
    """What :func:`simulate` recorded, one row per decision step k (before integrating it).

    Row k is at ``t_s[k] = k dt_s``. An aircraft no longer flying (it hit a building) has NaN
    positions and velocities from then on, and its last mode, intent and state.
    """

    t_s: np.ndarray  # (k,) [s]
    pos: np.ndarray  # (k, n, 3) [m]
    vel: np.ndarray  # (k, n, 3) [m/s]
    acc_cmd: np.ndarray  # (k, n, 3) body-axis command the plugin wrote [m/s^2]
    mode: np.ndarray  # (k, n) int8
    intent: np.ndarray  # (k, n) int16
    state: dict[str, np.ndarray]  # (k, n, ...) plugin state after each decision
    eid: np.ndarray  # (n,) entity id the engine gave each aircraft


class _Log:
    """Per decision: the rows one plugin instance steered, what it saw and what it wrote."""

    def __init__(self) -> None:
        self.calls: list[dict[str, Any]] = []


def _params_dict(cls: Any, params: BaseModel | Mapping[str, Any] | None) -> dict[str, Any]:
    if params is None:
        return {}
    if isinstance(params, BaseModel):
        if not isinstance(params, cls.Params):
            raise TypeError(f"params is a {type(params).__name__}, not a {cls.Params.__name__}")
        return params.model_dump(mode="json", exclude_unset=True)
    return json.loads(json.dumps(dict(params)))


class _Rows:
    """Which simulate() row each engine entity id is: learnt where an aircraft is first seen."""

    def __init__(self, start: np.ndarray) -> None:
        self.start = start  # (n, 3) start positions
        self.eid = np.zeros(0, np.int64)  # known ids, sorted
        self.row = np.zeros(0, np.int64)  # their rows

    def known(self, eid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(found, row)`` for each id (row -1 where unknown)."""
        at = np.minimum(np.searchsorted(self.eid, eid), max(self.eid.size - 1, 0))
        found = (self.eid[at] == eid) if self.eid.size else np.zeros(eid.size, bool)
        return found, np.where(found, self.row[at] if self.eid.size else -1, -1)

    def of(self, eid: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Rows of a batch's aircraft; one seen for the first time must be at its start."""
        found, row = self.known(eid)
        if not found.all():
            new = ~found
            same = (pos[new][:, None, :] == self.start[None]).all(axis=2)  # (u, n)
            if not same.any(axis=1).all():
                lost = eid[new][~same.any(axis=1)]
                raise RuntimeError(f"aircraft {lost.tolist()} first seen away from every start")
            ids = np.concatenate([self.eid, eid[new]])
            rows = np.concatenate([self.row, same.argmax(axis=1)])
            order = np.argsort(ids)
            self.eid, self.row = ids[order], rows[order]
            found, row = self.known(eid)
        return row


def _probe(cls: Any, log: _Log, full: dict[str, Any]) -> type:
    """``cls`` under a name of its own, logging every decision (and its rooftop floor)."""
    name = f"testing-{getattr(cls, 'name', 'plugin')}-{next(_serial)}"

    def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
        rows = full["rows"].of(batch.eid, batch.pos)
        if full["floor"] is not None:
            extra = full["floor"][rows]
            fl = np.maximum(batch.floor_m, extra)
            fl.flags.writeable = False
            batch = replace(batch, floor_m=fl)
        ret = cls.decide(self, batch, out)
        log.calls.append({
            "t": batch.t_s, "eid": batch.eid.copy(), "pos": batch.pos.copy(),
            "vel": batch.vel.copy(), "acc": out.acc_cmd.copy(), "mode": out.mode.copy(),
            "intent": out.intent.copy(),
            "state": {k: np.array(v, copy=True) for k, v in batch.state.items()},
        })  # fmt: skip
        return ret

    probe = type(cls.__name__, (cls,), {"name": name, "decide": decide})
    return probe


def _scripted(log: _Log, acc: Callable | None, full: dict[str, Any]) -> type:
    """The unequipped rows: no plugin, they fly ``acc(t, pos, vel)`` in body axes (or straight)."""
    from airspace.guidance import NoParams

    name = f"testing-scripted-{next(_serial)}"

    class Scripted:
        api_version = 1
        summary = "scripted unequipped traffic of airspace.testing.simulate"
        Params = NoParams
        state_columns: ClassVar[dict] = {}
        modes = ("course",)
        uses_tracks = False

        def __init__(self, params: Any, ctx: Any) -> None:
            pass

        def decide(self, batch: GuidanceBatch, out: GuidanceOutput) -> None:
            rows = full["rows"].of(batch.eid, batch.pos)
            if acc is None:
                out.acc_cmd[:] = 0.0
            else:
                a = np.asarray(acc(batch.t_s, full["pos"], full["vel"]), np.float64)
                out.acc_cmd[:] = a.reshape(-1, 3)[rows]
            log.calls.append({
                "t": batch.t_s, "eid": batch.eid.copy(), "pos": batch.pos.copy(),
                "vel": batch.vel.copy(), "acc": out.acc_cmd.copy(), "mode": out.mode.copy(),
                "intent": out.intent.copy(), "state": {},
            })  # fmt: skip

    Scripted.name = name
    return Scripted


def _city(city: Any, pos: np.ndarray) -> dict[str, Any]:
    lo, hi = pos[:, :2].min(axis=0), pos[:, :2].max(axis=0)
    extent = [float(min(max(hi[0] - lo[0], hi[1] - lo[1]) * 2.0 + 20_000.0, 200_000.0))] * 2
    if city is None:
        return {"kind": "none", "extent_m": extent, "ceiling_m": 20_000.0}
    if not isinstance(city, BoxCity):
        raise TypeError("city must be None or an airspace.testing.BoxCity")
    b = city.boxes
    boxes = [{"center_m": [float((x0 + x1) / 2), float((y0 + y1) / 2)],
              "size_m": [float(x1 - x0), float(y1 - y0)], "height_m": float(h)}
             for x0, y0, x1, y1, h in b.tolist()]  # fmt: skip
    return {"kind": "boxes", "boxes": boxes, "margin_m": 20_000.0, "ceiling_m": 20_000.0}


def simulate(
    cls: Any,
    params: BaseModel | Mapping[str, Any] | None = None,
    *,
    pos: np.ndarray,
    vel: np.ndarray,
    duration_s: float,
    dt_s: float = 0.5,
    seed: int = 0,
    az_max_mps2: float | None = None,
    steered: np.ndarray | None = None,
    unsteered_acc: Callable | None = None,
    city: BoxCity | None = None,
    target: np.ndarray | None = None,
    v_ref_mps: np.ndarray | None = None,
    priority: np.ndarray | None = None,
    cooperative: np.ndarray | None = None,
    floor_m: np.ndarray | None = None,
    eid: np.ndarray | None = None,
    envelope: Mapping[str, float] | None = None,
) -> Trajectory:
    """Fly ``n`` aircraft from given states through the engine, steered by ``cls``.

    Parameters
    ----------
    cls : type
        Plugin class (need not be installed: it is registered in-process for the run).
    params : BaseModel or mapping, optional
        Its parameters (``guidance_params``); default ``cls.Params()``.
    pos, vel : (n, 3) float64
        Initial states [m], [m/s]. Aircraft start level (the engine's start state is a
        horizontal speed and heading); a vertical speed in ``vel`` is dropped.
    duration_s, dt_s : float
        Simulated time and decision step (``run.dt_s``) [s].
    seed : int
        ``run.seed`` (the plugin's ``ctx.rng`` derives from it).
    az_max_mps2 : float, optional
        Vertical acceleration limit (``vz_accel_max_mps2``); default that of
        :data:`BENCH_ENVELOPE`.
    steered : (n,) bool, optional
        Rows the plugin steers (default all). The others are unequipped: no plugin, no intent;
        they fly ``unsteered_acc``.
    unsteered_acc : callable, optional
        ``f(t_s, pos, vel) -> (n, 3)`` body-axis command for the unsteered rows (the truth of
        all n aircraft at the decision; only those rows are used); default zero (straight and
        level at constant speed).
    city : BoxCity, optional
        Buildings (real ones: sensors, ``ctx.city``, the rooftop floor and collisions use them).
    target : (n, 3) float64, optional
        Each aircraft's one waypoint; default 100 km straight ahead at its start altitude.
    v_ref_mps : (n,) float64, optional
        The waypoint's speed; default the start's horizontal speed.
    priority : (n,) int, optional
        Fleet priority of each aircraft (default 0).
    cooperative : (n,) bool, optional
        Whether each aircraft's transponder works (default all): others see a non-cooperative
        one only with their visual sensor.
    floor_m : (n,) float64, optional
        A rooftop floor the plugin is told for each aircraft, on top of what the city gives
        (``batch.floor_m`` is the larger of the two); nothing collides with it.
    eid : (n,) int, optional
        The order of the entity ids (tie-breaks; default row order). The engine numbers
        aircraft itself, in departure order, fleet by fleet; the aircraft of one (steered,
        priority, transponder) group are one fleet and get ids in the order of ``eid``, the
        groups in the order of their first ``eid``. The ids they got are ``Trajectory.eid``.
    envelope : mapping, optional
        Overrides of :data:`BENCH_ENVELOPE` (``accel_max``, ``v_min``, ``v_max``, ``climb_max``,
        ``descent_max``, ``turn_rate_max``, ``vz_accel_max``).

    Returns
    -------
    Trajectory
    """
    import airspace

    pos = np.array(pos, dtype=np.float64).reshape(-1, 3)
    vel = np.array(vel, dtype=np.float64).reshape(-1, 3)
    n = pos.shape[0]
    n_steps = round(duration_s / dt_s)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    heading = np.arctan2(vel[:, 1], vel[:, 0])
    if target is None:
        target = pos + 1e5 * np.column_stack([np.cos(heading), np.sin(heading), np.zeros(n)])
    target = np.asarray(target, np.float64).reshape(n, 3)
    v_ref = speed if v_ref_mps is None else np.broadcast_to(np.asarray(v_ref_mps, float), (n,))
    prio = np.zeros(n, int) if priority is None else np.asarray(priority, int)
    coop = np.ones(n, bool) if cooperative is None else np.asarray(cooperative, bool)
    steer = np.ones(n, bool) if steered is None else np.asarray(steered, bool)
    env = {**BENCH_ENVELOPE, **(envelope or {})}
    if az_max_mps2 is not None:
        env["vz_accel_max"] = az_max_mps2

    if np.unique(pos, axis=0).shape[0] != n:
        raise ValueError("two aircraft start at the same position")
    floors = None if floor_m is None else np.broadcast_to(np.asarray(floor_m, float), (n,))
    log = _Log()
    full = {"rows": _Rows(pos), "pos": pos, "vel": vel, "floor": floors}
    probe = _probe(cls, log, full)
    scripted = _scripted(log, unsteered_acc, full)
    registry.register(probe)
    registry.register(scripted)
    try:
        # The engine numbers aircraft in departure order, fleet by fleet: one fleet per
        # (steered, priority, transponder) group, its aircraft in the order of ``eid``, the
        # groups in the order of their first ``eid``.
        order = np.argsort(np.arange(n) if eid is None else np.asarray(eid), kind="stable")
        groups: dict[tuple, list[int]] = {}
        for r in order.tolist():
            groups.setdefault((bool(steer[r]), int(prio[r]), bool(coop[r])), []).append(r)
        runs = list(groups.values())
        fleets = []
        for g, rows in enumerate(runs):
            st_, pr, co = bool(steer[rows[0]]), int(prio[rows[0]]), bool(coop[rows[0]])
            flights = [{"id": f"row{r}", "t_departure_s": 0.0,
                        "start_m": pos[r].tolist(), "start_speed_mps": float(speed[r]),
                        "start_heading_deg": float(np.rad2deg(heading[r])),
                        "waypoints": [[*target[r].tolist(), float(v_ref[r])]]}
                       for r in rows]  # fmt: skip
            fleets.append({
                "name": f"g{g}", "aircraft": "bench",
                "guidance": probe.name if st_ else scripted.name,
                "guidance_params": _params_dict(cls, params) if st_ else {},
                "priority": pr, "transponder": co, "replace_on_arrival": False,
                "routes": {"kind": "flights", "flights": flights},
            })  # fmt: skip
        sensors = {
            "visual": {"enabled": True, "range_m": _RANGE_M, "fov_deg": 360.0},
            "cooperative": {"range_m": _RANGE_M, "update_every_s": dt_s, "dropout_p": 0.0},
            "track_timeout_s": max(5.0, 4 * dt_s),
        }
        scenario = {
            "city": _city(city, pos),
            "run": {"duration_s": n_steps * dt_s, "dt_s": dt_s, "seed": seed,
                    "record_every_s": n_steps * dt_s},
            "rates": {"sense_every_s": dt_s, "detect_every_s": dt_s, "monitor_every_s": dt_s,
                      "encounter_every_s": dt_s, "clearance_every_s": dt_s},
            "weather": {"visibility_m": _RANGE_M},
            "aircraft_types": {"bench": {
                "accel_max_mps2": env["accel_max"], "accel_limit": "box",
                "v_min_mps": env["v_min"], "v_max_mps": env["v_max"],
                "climb_max_mps": env["climb_max"], "descent_max_mps": env["descent_max"],
                "vz_accel_max_mps2": env["vz_accel_max"],
                "turn_rate_max_dps": float(np.rad2deg(env["turn_rate_max"])),
                "sensors": sensors,
            }},
            "fleets": fleets,
        }  # fmt: skip
        with tempfile.TemporaryDirectory(prefix="airspace-testing-") as tmp:
            path = Path(tmp) / "encounter.yaml"
            path.write_text(json.dumps(scenario))
            sim = airspace.Simulation(airspace.load(path))
        for k in range(n_steps):
            if k > 0 and unsteered_acc is not None:
                full["pos"], full["vel"] = _truth(sim, full, n)
            sim.step(1)
            if k == 0 and full["rows"].eid.size != n:
                missing = n - full["rows"].eid.size
                raise RuntimeError(f"{missing} aircraft did not depart at t = 0")
    finally:
        registry.unregister(probe.name)
        registry.unregister(scripted.name)
    return _assemble(log, full, cls, n, n_steps, dt_s)


def _truth(sim: Any, full: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """All n aircraft's truth now (NaN for those no longer flying)."""
    states = sim.states()
    p, v = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    found, rows = full["rows"].known(states["agent_id"].to_numpy().astype(np.int64))
    cols = [states[c].to_numpy() for c in ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")]
    p[rows[found]] = np.column_stack(cols[:3])[found]
    v[rows[found]] = np.column_stack(cols[3:])[found]
    return p, v


def _assemble(log: _Log, full: dict, cls: Any, n: int, n_steps: int, dt_s: float) -> Trajectory:
    known = full["rows"]
    eid = np.zeros(n, np.int64)
    eid[known.row] = known.eid
    pos = np.full((n_steps, n, 3), np.nan)
    vel = np.full((n_steps, n, 3), np.nan)
    acc = np.zeros((n_steps, n, 3))
    mode = np.zeros((n_steps, n), np.int8)
    intent = np.zeros((n_steps, n), np.int16)
    state = {k: np.empty((n_steps, n, *c.shape), c.dtype) for k, c in cls.state_columns.items()}
    for k, c in cls.state_columns.items():
        state[k][...] = c.default
    seen = np.zeros((n_steps, n), bool)
    for call in log.calls:
        k = round(call["t"] / dt_s)
        if k >= n_steps:
            continue
        rows = known.known(call["eid"])[1]
        pos[k, rows], vel[k, rows], acc[k, rows] = call["pos"], call["vel"], call["acc"]
        mode[k, rows], intent[k, rows] = call["mode"], call["intent"]
        for key, v in call["state"].items():
            state[key][k, rows] = v
        seen[k, rows] = True
    for k in range(1, n_steps):  # gone: keep the last mode, intent and state
        gone = ~seen[k]
        mode[k, gone], intent[k, gone] = mode[k - 1, gone], intent[k - 1, gone]
        for key in state:
            state[key][k, gone] = state[key][k - 1, gone]
    return Trajectory(
        t_s=np.arange(n_steps) * dt_s, pos=pos, vel=vel, acc_cmd=acc, mode=mode,
        intent=intent, state=state, eid=eid,
    )  # fmt: skip
