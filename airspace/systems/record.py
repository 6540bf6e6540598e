"""RECORD: trajectories into buffered column chunks, flushed as large Parquet row groups.

Runs after the clock advanced, so a row's ``t_s`` is the time of the state it holds. Agent rows
for ``agents.parquet`` are taken when agents are despawned (their final state) and at the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from airspace.components import Agent, Kinematics, Route
from airspace.ecs.schedule import Phase, system
from airspace.results.tables import TRAJECTORIES, AtomicParquet, dict_array
from airspace.systems.resources import AgentRows

FLUSH_ROWS = 500_000


@dataclass
class Recorder:
    """Trajectory buffer and writer of one run (``writer`` is None when not writing files)."""

    writer: AtomicParquet | None
    fleet_names: list[str]
    guidance_names: list[str]
    mode_names: list[str]
    phase_names: list[str]
    #: extra trajectory columns a feature adds (the wind's air and ground speeds): name ->
    #: (its Parquet field, fn(kinematics view) -> (n,) array), after the core columns
    extra: dict[str, tuple[pa.Field, Callable[[Any], np.ndarray]]] = field(default_factory=dict)
    chunks: dict[str, list[np.ndarray]] = field(default_factory=dict)
    rows: int = 0
    total_rows: int = 0

    @property
    def schema(self) -> pa.Schema:
        """The trajectories' schema: the core columns and the features' extra ones."""
        return pa.schema([*TRAJECTORIES, *(fld for fld, _ in self.extra.values())])

    def add(self, cols: dict[str, np.ndarray]) -> None:
        for k, v in cols.items():
            self.chunks.setdefault(k, []).append(v)
        self.rows += len(cols["t_s"])
        if self.rows >= FLUSH_ROWS:
            self.flush()

    def flush(self) -> None:
        if not self.rows:
            return
        cat = {k: np.concatenate(v) for k, v in self.chunks.items()}
        cols = {
            **{
                k: cat[k]
                for k in (
                    "t_s",
                    "agent_id",
                    "x_m",
                    "y_m",
                    "z_m",
                    "vx_mps",
                    "vy_mps",
                    "vz_mps",
                    "heading_deg",
                )
            },
            "fleet": dict_array(cat["fleet"], self.fleet_names),
            "guidance": dict_array(cat["guidance"], self.guidance_names),
            "mode": dict_array(cat["mode"], self.mode_names),
            "phase": dict_array(cat["phase"], self.phase_names),
            **{k: cat[k] for k in self.extra},
        }
        if self.writer is not None:
            self.writer.write(cols)
        self.total_rows += self.rows
        self.chunks.clear()
        self.rows = 0


@system(Phase.RECORD, reads={"kinematics.*", "agent.*"}, writes={Recorder})
def record_trajectories(world) -> None:
    """One row per live agent: state, fleet, guidance plugin and its mode."""
    f = world.fleet
    if f.n == 0:
        return
    k, a = f.view(Kinematics), f.view(Agent)
    f32 = np.float32
    rec = world.resources[Recorder]
    rec.add(
        {
            "t_s": np.full(f.n, world.clock.t_s),
            "agent_id": f.eid.copy(),
            "fleet": a.fleet.astype(np.int16),
            "x_m": k.pos[:, 0].astype(f32),
            "y_m": k.pos[:, 1].astype(f32),
            "z_m": k.pos[:, 2].astype(f32),
            "vx_mps": k.vel[:, 0].astype(f32),
            "vy_mps": k.vel[:, 1].astype(f32),
            "vz_mps": k.vel[:, 2].astype(f32),
            "heading_deg": np.rad2deg(k.heading).astype(f32),
            "guidance": a.slot.astype(np.int16),
            "mode": a.mode.astype(np.int16),
            "phase": a.phase.astype(np.int16),
            **{name: fn(k) for name, (_, fn) in rec.extra.items()},
        }
    )


def agent_rows(world, rows: np.ndarray, t_end: float) -> None:
    """Append the agents.parquet rows of ``rows`` (called before they are despawned)."""
    f = world.fleet
    a, r = f.view(Agent), f.view(Route)
    flight = t_end - a.t_spawn[rows]
    cols = {
        "agent_id": f.eid[rows].copy(),
        "fleet": a.fleet[rows].astype(np.int16),
        "aircraft": a.actype[rows].astype(np.int16),
        "guidance": a.slot[rows].astype(np.int16),
        "priority": a.priority[rows].copy(),
        "cooperative": a.cooperative[rows].copy(),
        "t_departure_s": a.t_spawn[rows].copy(),
        "t_end_s": np.full(rows.size, t_end),
        "flight_time_s": flight,
        "route_length_m": r.length[rows].copy(),
        "flown_m": a.flown[rows].copy(),
        # against the unimpeded flight, computed for all arrived flights at once when the
        # tables are written (results.writer, traffic.unimpeded_flights)
        "extra_distance_m": np.full(rows.size, np.nan),
        "delay_s": np.full(rows.size, np.nan),
        "time_avoiding_s": a.t_avoid[rows].copy(),
        "min_separation_m": a.min_sep[rows].copy(),
        "min_clearance_m": a.min_clearance[rows].copy(),
        "arrived": a.arrived[rows].copy(),
        "collided": a.collided[rows].copy(),
    }
    done = world.resources[AgentRows]
    for k, v in cols.items():
        done.setdefault(k, []).append(v)


def time_per_mode_kind(
    ev_agent: np.ndarray,
    ev_t: np.ndarray,
    ev_mode: np.ndarray,
    agent_id: np.ndarray,
    slot: np.ndarray,
    t_departure: np.ndarray,
    t_end: np.ndarray,
    mode_kind: np.ndarray,
) -> np.ndarray:
    """Time each flight spent in each mode kind, (flights, len(MODE_KINDS)) [s].

    From the ``mode_change`` events (``ev_*``: agent id, time, new global mode id): every flight
    starts in course keeping at departure and holds a mode until its next change or its end.
    ``mode_kind`` is ``GuidanceSlots.mode_kind`` (plugin instance x global mode -> kind
    index); ``slot`` is each flight's plugin instance. Vectorised: one sort, no loop over flights.
    """
    n, nk = agent_id.size, mode_kind.shape[1] if mode_kind.ndim == 2 else 1
    from airspace.guidance.protocol import MODE_KINDS

    out = np.zeros((n, len(MODE_KINDS)))
    if n == 0:
        return out
    order = np.argsort(agent_id)
    at = np.minimum(np.searchsorted(agent_id, ev_agent, sorter=order), n - 1)
    ok = agent_id[order[at]] == ev_agent
    row = np.concatenate([np.arange(n), order[at[ok]]])
    t = np.concatenate([t_departure, np.asarray(ev_t, float)[ok]])
    mode = np.concatenate([np.zeros(n, np.int64), np.asarray(ev_mode, np.int64)[ok]])
    first = np.concatenate([np.zeros(n, np.int8), np.ones(int(ok.sum()), np.int8)])
    o = np.lexsort((first, t, row))  # by flight, then time; the departure before a change
    row, t, mode = row[o], t[o], mode[o]
    last = np.concatenate([row[1:] != row[:-1], [True]])
    nxt = np.where(last, t_end[row], np.concatenate([t[1:], [0.0]]))
    kind = mode_kind[slot[row].astype(np.int64), np.clip(mode, 0, nk - 1)]
    np.add.at(out, (row, kind.astype(np.int64)), np.maximum(nxt - t, 0.0))
    return out
