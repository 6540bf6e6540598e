"""The one base of every validated spec model (scenario, city, missions): frozen and strict.

Imports pydantic only, so that any spec module (the city's, a feature's) can use it without
pulling in the scenario schema.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__ = ["Frozen"]


class Frozen(BaseModel):
    """Base of every config model: immutable, unknown keys and non-finite numbers refused."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
