"""Mission metrics: ``missions.parquet`` (one row per dispatch) and the run summary's ``missions``.

Safety counts involve the Doctor-heli *while airborne* (lift-off to landing on scene, scene to
hospital, hospital to base): loss-of-separation starts (``los_start``) and NMACs of the run's
event log in which either aircraft is a mission helicopter, at a time inside one of its airborne
intervals. They are split by the other aircraft's kind (drone = no transponder, else
helicopter). Encounters between two mission helicopters are counted apart (``*_dh_*``), since
they say nothing about the background traffic. Rates are per Doctor-heli airborne flight hour.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from airspace.config.schema import Resolved
from airspace.missions.controller import AT_HOSPITAL, ON_SCENE, STATUS, TIMES, MissionState
from airspace.results import tables
from airspace.systems.resources import AgentRows, EventLog

_U = {"s": "s", "m": "m", "h": "h"}


def _f(name: str, typ: pa.DataType, unit: str = "", doc: str = "") -> pa.Field:
    meta = {"unit": unit, "doc": doc} if unit else {"doc": doc}
    return pa.field(name, typ, metadata=meta)


F64, I64, I32 = pa.float64(), pa.int64(), pa.int32()
DICT = pa.dictionary(pa.int16(), pa.string())

MISSIONS = pa.schema([
    _f("mission_id", I64, doc="dispatch number, in dispatch-time order"),
    _f("t_dispatch_s", F64, "s", "dispatch (call) time"),
    _f("site_x_m", F64, "m", "incident site, city frame x"),
    _f("site_y_m", F64, "m", "incident site, city frame y"),
    _f("status", DICT, doc="pending | assigned | airborne | done | lost at the end of the run"),
    _f("base", DICT, doc="helipad of the base whose aircraft flew it (null: never assigned)"),
    _f("hospital", DICT, doc="receiving hospital helipad"),
    _f("aircraft", I32, doc="aircraft number (-1: never assigned)"),
    _f("agent_id", I64, doc="entity id of the helicopter in the other tables (-1: never flew)"),
    *[_f(k, F64, "s", "time of the event (null: did not happen)") for k in TIMES],
    _f("wait_s", F64, "s", "dispatch to aircraft assignment (no free aircraft)"),
    _f("response_time_s", F64, "s", "dispatch to landing on scene"),
    _f("flight_to_scene_s", F64, "s", "lift-off to landing on scene"),
    _f("nominal_to_scene_s", F64, "s", "traffic-free flight time of the same leg (model)"),
    _f("delay_to_scene_s", F64, "s", "flight_to_scene_s - nominal_to_scene_s"),
    _f("distance_to_scene_m", F64, "m", "horizontal distance base pad to site"),
    _f("time_avoiding_s", F64, "s", "airborne time in a resolution-kind guidance mode "
       "overriding course keeping (agents.parquet time_avoiding_s)"),
    _f("airborne_s", F64, "s", "airborne time (to the end of the run if still flying)"),
    _f("los_events", I64, doc="losses of separation involving it while airborne"),
    _f("nmac_events", I64, doc="NMACs involving it while airborne"),
    _f("los_drone_events", I64, doc="of los_events, with non-cooperative aircraft (drones)"),
    _f("nmac_drone_events", I64, doc="of nmac_events, with non-cooperative aircraft"),
    _f("los_dh_events", I64, doc="losses of separation with another mission helicopter "
       "(not in los_events; counted once by each of the two)"),
    _f("nmac_dh_events", I64, doc="NMACs with another mission helicopter (not in nmac_events)"),
])  # fmt: skip


def _airborne_intervals(state: MissionState, t_end: float) -> np.ndarray:
    """(M, 3, 2) airborne [start, end) intervals of each mission (NaN-free; empty = [x, x])."""
    tt = state.times
    starts = np.stack([tt["t_liftoff_s"], tt["t_leave_scene_s"], tt["t_leave_hospital_s"]], 1)
    ends = np.stack([tt["t_on_scene_s"], tt["t_at_hospital_s"], tt["t_end_s"]], 1)
    # a hospital that is the base: t_end_s follows the handover without a flight
    ends = np.where(np.isnan(ends) & ~np.isnan(starts), t_end, ends)
    lost = state.status == 4
    ends = np.where(np.isnan(ends), starts, ends)
    ends[lost] = np.minimum(ends[lost], tt["t_end_s"][lost, None])
    starts = np.where(np.isnan(starts), 0.0, starts)
    ends = np.where(np.isnan(ends), 0.0, ends)
    return np.stack([starts, np.maximum(ends, starts)], axis=2)


def compute(world) -> dict[str, np.ndarray]:
    """Per-mission metric columns (numpy, aligned with the missions)."""
    state: MissionState = world.resources[MissionState]
    events = world.resources[EventLog]
    t_end = world.clock.t_s
    tt = state.times
    m = state.n
    iv = _airborne_intervals(state, t_end)
    airborne = (iv[:, :, 1] - iv[:, :, 0]).sum(axis=1)
    ev = events.columns()
    kinds = events.kinds
    counts = {k: np.zeros(m, np.int64)
              for k in ("los", "nmac", "los_drone", "nmac_drone", "los_dh", "nmac_dh")}
    if m and ev["t_s"].size:
        coop = _cooperative_by_eid(world)
        eids = state.eid
        order = np.argsort(eids)
        se = eids[order]
        for kind, key in (("los_start", "los"), ("nmac", "nmac")):
            if kind not in kinds:
                continue
            sel = ev["kind"] == kinds.index(kind)
            t, ea, eb = ev["t_s"][sel], ev["agent_a"][sel], ev["agent_b"][sel]
            for own, other in ((ea, eb), (eb, ea)):  # the two ends of each pair
                pos = np.minimum(np.searchsorted(se, own), max(se.size - 1, 0))
                hit = (se.size > 0) & (se[pos] == own) & (own >= 0)
                mi = order[pos[hit]]
                th = t[hit]
                inside = ((th[:, None] >= iv[mi, :, 0]) & (th[:, None] <= iv[mi, :, 1])).any(1)
                mi, oth = mi[inside], other[hit][inside]
                p2 = np.minimum(np.searchsorted(se, oth), max(se.size - 1, 0))
                dh = se[p2] == oth  # the other one is a mission helicopter too
                np.add.at(counts[key + "_dh"], mi[dh], 1)
                mi, oth = mi[~dh], oth[~dh]
                np.add.at(counts[key], mi, 1)
                drone = ~coop(oth)
                np.add.at(counts[key + "_drone"], mi[drone], 1)
    avoid = state.avoid_s.copy()
    f = world.fleet
    mis = f.column("missions.mission")
    stages = f.column("missions.stage")
    live = np.flatnonzero((mis >= 0) & (stages != ON_SCENE) & (stages != AT_HOSPITAL))
    if live.size:  # still airborne at the end: add the current leg's avoiding time
        np.add.at(avoid, mis[live], f.column("agent.t_avoid")[live]
                  - f.column("missions.avoid_mark")[live])  # fmt: skip
    resp = tt["t_on_scene_s"] - state.t_dispatch
    fly = tt["t_on_scene_s"] - tt["t_liftoff_s"]
    return {
        "mission_id": np.arange(m, dtype=np.int64),
        "t_dispatch_s": state.t_dispatch.copy(),
        "site_x_m": state.site[:, 0].copy(), "site_y_m": state.site[:, 1].copy(),
        "status": state.status.astype(np.int16),
        "base": state.base.copy(), "hospital": state.hospital.astype(np.int64),
        "aircraft": state.aircraft.astype(np.int32), "agent_id": state.eid.copy(),
        **{k: tt[k].copy() for k in TIMES},
        "wait_s": tt["t_assigned_s"] - state.t_dispatch,
        "response_time_s": resp,
        "flight_to_scene_s": fly,
        "nominal_to_scene_s": state.nominal_to_scene_s.copy(),
        "delay_to_scene_s": fly - state.nominal_to_scene_s,
        "distance_to_scene_m": state.dist_to_scene_m.copy(),
        "time_avoiding_s": avoid,
        "airborne_s": airborne,
        "los_events": counts["los"], "nmac_events": counts["nmac"],
        "los_drone_events": counts["los_drone"], "nmac_drone_events": counts["nmac_drone"],
        "los_dh_events": counts["los_dh"], "nmac_dh_events": counts["nmac_dh"],
    }  # fmt: skip


def _cooperative_by_eid(world):
    """eid -> transponder on, from the finished agents' rows (and the live table)."""
    done = world.resources[AgentRows]
    e = [np.concatenate(done["agent_id"])] if done.get("agent_id") else []
    c = [np.concatenate(done["cooperative"])] if done.get("cooperative") else []
    f = world.fleet
    e.append(f.eid.copy())
    c.append(f.column("agent.cooperative").copy())
    eid, coop = np.concatenate(e), np.concatenate(c)
    eid, first = np.unique(eid, return_index=True)
    coop = coop[first]

    def lookup(q: np.ndarray) -> np.ndarray:
        if eid.size == 0:
            return np.ones(q.size, bool)
        pos = np.minimum(np.searchsorted(eid, q), eid.size - 1)
        return np.where(eid[pos] == q, coop[pos], True)

    return lookup


def _null_nan(x: np.ndarray) -> pa.Array:
    return pa.array(x, mask=~np.isfinite(x), type=F64)


def write_results(out_dir: Path, world) -> None:
    """``missions.parquet`` and ``missions_summary.json`` (atomic)."""
    state: MissionState = world.resources[MissionState]
    resolved = world.resources[Resolved]
    cols: dict[str, Any] = compute(world)
    cols["status"] = tables.dict_array(cols["status"], list(STATUS))
    base = cols["base"]
    cols["base"] = pa.DictionaryArray.from_arrays(
        pa.array(np.maximum(base, 0).astype(np.int16), mask=base < 0), pa.array(state.base_names))
    cols["hospital"] = tables.dict_array(cols["hospital"], state.recv_names)
    for fld in MISSIONS:
        if fld.type == F64:
            cols[fld.name] = _null_nan(np.asarray(cols[fld.name], float))
    meta = {"config": resolved.to_json(), "config_sha256": resolved.sha256,
            "seed": str(resolved.scenario.run.seed)}  # fmt: skip
    tables.write_table(Path(out_dir) / "missions.parquet", tables.with_meta(MISSIONS, meta), cols)
    tables.write_json_atomic(Path(out_dir) / "missions_summary.json", summary(world))


def _stat(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": None, "median": None, "p90": None}
    return {"mean": float(x.mean()), "median": float(np.median(x)),
            "p90": float(np.percentile(x, 90))}  # fmt: skip


def summary(world) -> dict[str, Any]:
    """Run-level mission metrics (JSON-ready), units in the keys."""
    state: MissionState = world.resources[MissionState]
    c = compute(world)
    status = state.status
    fh = float(c["airborne_s"].sum()) / 3600.0
    los, nmac = int(c["los_events"].sum()), int(c["nmac_events"].sum())
    served = np.isfinite(c["response_time_s"])
    out = {
        "dispatched": int(state.n),
        "dispatched_by_now": int((state.t_dispatch <= world.clock.t_s).sum()),
        "on_scene": int(served.sum()),
        "completed": int((status == 3).sum()),
        "lost": int((status == 4).sum()),
        "doctor_heli_flight_hours": fh,
        "los_events": los,
        "nmac_events": nmac,
        "los_drone_events": int(c["los_drone_events"].sum()),
        "nmac_drone_events": int(c["nmac_drone_events"].sum()),
        "los_dh_pairs": int(c["los_dh_events"].sum()) // 2,
        "nmac_dh_pairs": int(c["nmac_dh_events"].sum()) // 2,
        "los_per_flight_hour": los / fh if fh > 0 else None,
        "nmac_per_flight_hour": nmac / fh if fh > 0 else None,
        "time_avoiding_s_total": float(c["time_avoiding_s"].sum()),
        "loop_aircraft": int(state.loop_count),
    }
    if state.approach is not None:  # missions.approach: legs to the scene flown below the roofs
        out["approach_low"] = int(state.approach.low.sum())
        out["approach_no_link"] = int((state.approach.scene_node < 0).sum())
    for key in ("response_time_s", "wait_s", "flight_to_scene_s", "delay_to_scene_s"):
        for stat, v in _stat(np.asarray(c[key], float)).items():
            out[f"{key[:-2]}_{stat}_s"] = v
    return json.loads(json.dumps(out))
