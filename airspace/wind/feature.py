"""The wind feature: on when the scenario has a ``wind:`` section that is not calm.

It replaces the still :class:`~airspace.systems.air.AirMass` of the run by the
:class:`~airspace.wind.field.WindField` of its spec (gusts from the run's ``wind`` RNG stream)
and adds four columns to ``trajectories.parquet``: ``airspeed_mps`` (through the air, 3-D),
``ground_speed_mps`` (horizontal, over the ground), ``wind_x_mps`` and ``wind_y_mps`` (the air's
velocity at the aircraft). It adds no system: the core's INTEGRATE flies every aircraft through
the air mass resource (``airspace.systems.air.fly``), course keeping corrects for the wind it
reads in ``kinematics.wind``, and the manifest holds the section with the resolved scenario.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from airspace.results.tables import field
from airspace.systems.air import AirMass
from airspace.systems.record import Recorder
from airspace.systems.resources import Streams
from airspace.wind.field import WindField
from airspace.wind.spec import WindSpec

F32 = np.float32


def _airspeed(k) -> np.ndarray:
    return np.linalg.norm(k.vel - k.wind, axis=1).astype(F32)


def _ground_speed(k) -> np.ndarray:
    return np.hypot(k.vel[:, 0], k.vel[:, 1]).astype(F32)


def _field(name: str, doc: str) -> pa.Field:
    return field(name, pa.float32(), "m/s", doc)


#: trajectory columns of a windy run: name -> (field, fn(kinematics view))
COLUMNS = {
    "airspeed_mps": (_field("airspeed_mps", "speed through the air, 3-D"), _airspeed),
    "ground_speed_mps": (_field("ground_speed_mps", "horizontal speed over the ground"),
                         _ground_speed),  # fmt: skip
    "wind_x_mps": (_field("wind_x_mps", "the air's velocity at the aircraft, east"),
                   lambda k: k.wind[:, 0].astype(F32)),  # fmt: skip
    "wind_y_mps": (_field("wind_y_mps", "the air's velocity at the aircraft, north"),
                   lambda k: k.wind[:, 1].astype(F32)),  # fmt: skip
}


class Wind:
    """A wind field (``wind:``): air-relative flight, ground and air speeds in the tables."""

    name = "wind"
    section = "wind"
    spec = WindSpec

    def build(self, b) -> None:
        spec: WindSpec = b.spec(self.section)
        if spec.calm:  # still air: the run is the run without the section
            return
        b.insert(WindField(spec, b.resources[Streams].stream("wind")), AirMass)
        b.resources[Recorder].extra.update(COLUMNS)
