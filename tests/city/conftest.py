"""Shared city fixtures: the default procedural city (both backends) and a two-box city."""

from __future__ import annotations

import pytest

from airspace.city.build import build_city
from airspace.city.config import parse_city

TWO_BOX = {
    "kind": "boxes",
    "boxes": [
        # A: x in [-10, 10], y in [-5, 5], z in [0, 30]
        {"center_m": [0, 0], "size_m": [20, 10], "height_m": 30},
        # B: x in [45, 55], y in [-5, 5], z in [0, 60]
        {"center_m": [50, 0], "size_m": [10, 10], "height_m": 60},
    ],
}


@pytest.fixture(scope="session")
def procedural_spec():
    return parse_city({"kind": "procedural", "seed": 7})


@pytest.fixture(scope="session")
def procedural_embree(procedural_spec):
    return build_city(procedural_spec, ".", backend="embree")


@pytest.fixture(scope="session")
def procedural_numpy(procedural_spec):
    return build_city(procedural_spec, ".", backend="numpy")


@pytest.fixture(scope="session", params=["embree", "numpy"])
def two_box(request):
    return build_city(parse_city(TWO_BOX), ".", backend=request.param)


WORLDS = __import__("pathlib").Path(__file__).resolve().parents[2] / "worlds"


@pytest.fixture(scope="session")
def helsinki():
    from airspace.city.loader import load_city

    return load_city(WORLDS / "helsinki.yaml")


@pytest.fixture(scope="session")
def helsinki_numpy():
    from airspace.city.loader import load_city

    return load_city(WORLDS / "helsinki.yaml", backend="numpy")
