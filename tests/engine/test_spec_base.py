"""Every validated spec model (scenario, city, missions) shares the one frozen, strict base."""

from __future__ import annotations

import inspect

import pytest
from pydantic import ValidationError

from airspace.city import config as city_config
from airspace.config import schema
from airspace.config.base import Frozen
from airspace.missions import spec as missions_spec


@pytest.mark.parametrize("module", [schema, city_config, missions_spec])
def test_spec_models_derive_from_the_one_base(module):
    models = [c for _, c in inspect.getmembers(module, inspect.isclass)
              if c.__module__ == module.__name__ and hasattr(c, "model_config")]  # fmt: skip
    assert models
    for cls in models:
        assert issubclass(cls, Frozen), cls.__name__


def test_the_base_is_frozen_strict_and_finite():
    with pytest.raises(ValidationError, match="Extra inputs"):
        schema.Weather(visibility_m=1000.0, fog=True)
    with pytest.raises(ValidationError):
        schema.Run(duration_s=float("inf"))
    w = schema.Weather()
    with pytest.raises(ValidationError):
        w.visibility_m = 5.0
