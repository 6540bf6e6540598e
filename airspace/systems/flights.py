"""What every feature that flies aircraft shares: plugin shares of demand slots, ending flights.

Used by the traffic systems, timed fleets (``interop.timed``) and the missions.
"""

from __future__ import annotations

import numpy as np

from airspace.components import Agent
from airspace.config.schema import Fleet
from airspace.systems.resources import Demand, Fleets, rng_stream


def assign_shares(fleet: Fleet, seed: int) -> np.ndarray:
    """Slot -> index of the fleet's plugin share: exact counts, deterministic shuffle."""
    shares = fleet.shares()
    n = fleet.count
    want = np.array([s.fraction for s in shares]) * n
    counts = np.floor(want).astype(int)
    rest = n - counts.sum()
    counts[np.argsort(-(want - counts), kind="stable")[:rest]] += 1
    labels = np.repeat(np.arange(len(shares)), counts)
    return rng_stream(seed, "shares", fleet.name).permutation(labels)


#: What ending a flight touches (:func:`end_flights`): systems that call it declare these.
END_FLIGHT_READS = frozenset({Fleets, "agent.fleet", "agent.demand_slot", "agent.flight"})
END_FLIGHT_WRITES = frozenset({Demand, "Commands"})


def end_flights(world, rows: np.ndarray) -> None:
    """Despawn ``rows`` after RECORD and queue the next flight of their demand slots.

    The calling system declares :data:`END_FLIGHT_READS` and :data:`END_FLIGHT_WRITES`."""
    f = world.fleet
    a = f.view(Agent)
    world.commands.despawn_rows(rows)
    fl = a.fleet[rows].astype(np.int64)
    again = np.array(
        [f.replace_on_arrival and f.routes.kind not in ("flights", "replay")
         for f in world.resources[Fleets].specs]
    )  # fmt: skip
    keep = again[fl]
    if keep.any():
        world.resources[Demand].push(
            fl[keep],
            a.demand_slot[rows][keep],
            a.flight[rows][keep] + 1,
            np.zeros(int(keep.sum()), bool),
        )
