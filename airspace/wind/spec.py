"""The ``wind:`` section of a scenario: the air mass the aircraft fly in.

Validated by :func:`airspace.config.schema.load` as a feature section (``config.sections``);
imports pydantic and ``airspace.config`` only. Without the section (or with a calm one) the air
is still and a run is the same as without the feature.

Example::

    wind:
      speed_mps: 8            # at the reference height
      from_deg: 270           # blowing from the west (meteorological, clockwise from north)
      profile: power          # uniform | power | log
      ref_height_m: 10
      exponent: 0.14
      gusts: {std_mps: 1.5, length_m: 300}
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from airspace.config.base import Frozen


class Gusts(Frozen):
    """Frozen turbulence: a sum of ``waves`` plane waves of the horizontal wind, random
    directions and phases (the run's ``wind`` stream), wavelengths round ``length_m``,
    carried along with the mean wind. ``std_mps`` is the standard deviation of each
    horizontal component; 0 turns gusts off."""

    std_mps: float = Field(0.0, ge=0.0, le=30.0)
    length_m: float = Field(300.0, gt=0.0, le=1e5)
    waves: int = Field(8, ge=1, le=64)


class WindSpec(Frozen):
    """Horizontal wind over the city: a direction, a speed at a reference height, a height
    profile, optional gusts.

    ``profile``: ``uniform`` (the same speed at every height), ``power``
    (``speed (z / ref_height)^exponent``), ``log``
    (``speed ln(z / roughness) / ln(ref_height / roughness)``, zero below ``roughness_m``).
    Heights are ``z`` in the city frame (metres above the ground plane); sheared profiles are
    zero at and below the ground.
    """

    speed_mps: float = Field(0.0, ge=0.0, le=60.0)
    from_deg: float = Field(270.0, ge=0.0, lt=360.0)
    profile: Literal["uniform", "power", "log"] = "uniform"
    ref_height_m: float = Field(10.0, gt=0.0, le=2000.0)
    exponent: float = Field(1.0 / 7.0, ge=0.0, le=1.0)
    roughness_m: float = Field(0.3, gt=0.0, le=100.0)
    gusts: Gusts = Gusts()

    @model_validator(mode="after")
    def _roughness_below_ref(self) -> WindSpec:
        if self.profile == "log" and self.roughness_m >= self.ref_height_m:
            raise ValueError("log profile: roughness_m must be below ref_height_m")
        return self

    @property
    def calm(self) -> bool:
        """No wind at all: the air is still."""
        return self.speed_mps == 0.0 and self.gusts.std_mps == 0.0
