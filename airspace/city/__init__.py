"""Worlds and their buildings: config models, world sources, the ``City`` geometry service.

``build_city(spec, base_dir, backend=...)`` turns a validated ``CitySpec`` (the ``city:`` section
of a world file) into a :class:`City`, which implements :class:`protocol.Geometry`. Names are
imported lazily: importing this package must not load trimesh, embreex or numba.
"""

from __future__ import annotations

__all__ = ["City", "CitySpec", "build_city", "load_city", "parse_city"]


def __getattr__(name: str):
    if name == "City":
        from airspace.city.city import City

        return City
    if name in ("CitySpec", "parse_city"):
        from airspace.city import config

        return getattr(config, name)
    if name == "build_city":
        from airspace.city.build import build_city

        return build_city
    if name == "load_city":
        from airspace.city.loader import load_city

        return load_city
    raise AttributeError(f"module 'airspace.city' has no attribute {name!r}")
