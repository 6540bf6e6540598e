"""Pydantic models of a world file's ``city:`` section.

``CitySpec`` is a discriminated union on ``kind``: ``procedural``, ``geojson``, ``mesh``,
``boxes``, ``none`` and ``osm_pbf``. Every model is frozen and forbids unknown keys; every field
with a unit carries it in its name. Paths are relative to the world file. This module only
declares data; it must not import trimesh, embreex or numba.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
    TypeAdapter,
    field_validator,
    model_validator,
)

from airspace.config.base import Frozen as _Model

__all__ = [
    "BoxSpec",
    "BoxesCity",
    "CitySpec",
    "FootprintDist",
    "GeoJsonCity",
    "GeoOrigin",
    "HeightDist",
    "HelipadSpec",
    "HospitalSpec",
    "MeshCity",
    "NoneCity",
    "OsmPbfCity",
    "ProceduralCity",
    "parse_city",
]

#: positions within 1,000 km of the origin; sizes up to 200 km; heights up to 20 km [m]
L_MAX_M = 1e6
Coord = Annotated[float, Field(ge=-L_MAX_M, le=L_MAX_M)]
XY = tuple[Coord, Coord]
Size = Annotated[float, Field(gt=0.0, le=2e5)]
Height = Annotated[float, Field(gt=0.0, le=2e4)]
Z = Annotated[float, Field(ge=-1e4, le=2e4)]


MAX_HOSPITALS = 1000


class GeoOrigin(_Model):
    """Geographic origin of the city frame (WGS84)."""

    lat_deg: float = Field(60.1716, ge=-89.0, le=89.0)
    lon_deg: float = Field(24.9443, ge=-180.0, le=180.0)
    #: Ellipsoidal height of z = 0 [m].
    h_m: float = Field(0.0, ge=-1e4, le=1e5)


class HelipadSpec(_Model):
    """A helipad given in the city frame (``xy_m``) or geographically (``lat_deg``/``lon_deg``).

    ``z_m`` defaults to the roof height under the pad (ground level when there is no building).
    """

    name: str
    xy_m: XY | None = None
    lat_deg: float | None = Field(None, ge=-90.0, le=90.0)
    lon_deg: float | None = Field(None, ge=-180.0, le=180.0)
    z_m: Z | None = None

    @model_validator(mode="after")
    def _one_position(self) -> HelipadSpec:
        has_xy = self.xy_m is not None
        has_ll = self.lat_deg is not None or self.lon_deg is not None
        if has_xy == has_ll:
            raise ValueError("give exactly one of xy_m or (lat_deg, lon_deg)")
        if has_ll and (self.lat_deg is None or self.lon_deg is None):
            raise ValueError("give both lat_deg and lon_deg")
        return self


class _CityBase(_Model):
    origin: GeoOrigin = GeoOrigin()
    helipads: list[HelipadSpec] = Field([], max_length=10_000)
    ground_z_m: float = Field(0.0, ge=-1e4, le=1e4)
    #: Optional (x, y) size of the world extent centred on the origin [m]; by default the
    #: buildings' bounding box plus ``margin_m`` (procedural: its own ``extent_m``).
    extent_m: tuple[Size, Size] | None = None
    margin_m: float = Field(200.0, ge=0.0, le=1e5)
    #: Top of the world's extent above ``ground_z_m`` [m].
    ceiling_m: float = Field(600.0, gt=0.0, le=2e4)
    #: Cell size of the rooftop height grid used by ``max_height_along`` [m].
    height_grid_cell_m: float = Field(5.0, ge=0.1, le=1e4)


class HeightDist(_Model):
    """Building height distribution of a procedural city."""

    distribution: Literal["uniform", "lognormal"] = "uniform"
    min_m: float = Field(10.0, gt=0.0, le=2000.0)
    max_m: float = Field(150.0, gt=0.0, le=2000.0)
    #: Median of the lognormal [m] (ignored for uniform).
    median_m: float = Field(30.0, gt=0.0, le=2000.0)
    #: Shape of the lognormal (sigma of log height).
    sigma: float = Field(0.6, gt=0.0, le=5.0)
    #: 0: no trend; 1: heights fall linearly from the drawn value at the centre to ``min_m``
    #: at the corners (taller buildings towards the centre).
    centre_weight: float = Field(0.0, ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _ordered(self) -> HeightDist:
        if self.max_m < self.min_m:
            raise ValueError("max_m must be >= min_m")
        return self


class FootprintDist(_Model):
    """Side lengths of procedural footprints, uniform in [min_m, max_m] per side."""

    min_m: float = Field(20.0, gt=0.0, le=1e4)
    max_m: float = Field(45.0, gt=0.0, le=1e4)

    @model_validator(mode="after")
    def _ordered(self) -> FootprintDist:
        if self.max_m < self.min_m:
            raise ValueError("max_m must be >= min_m")
        return self


class HospitalSpec(_Model):
    """A hospital block; ``center_m`` None places it automatically on a ring around the centre."""

    name: str
    center_m: XY | None = None
    size_m: tuple[Size, Size] = (60.0, 45.0)
    height_m: Height = 35.0
    helipad: bool = True


def _default_hospitals() -> list[HospitalSpec]:
    return [HospitalSpec(name=f"Hospital {c}") for c in "ABC"]


class ProceduralCity(_CityBase):
    """A seeded street-grid city of extruded boxes.

    Lots of ``block_m`` separated by streets of ``street_m``; a fraction ``built_fraction`` of
    lots gets one box whose sides are drawn from ``footprint`` (capped at ``block_m``), so
    buildings never overlap. The defaults give a 4 km x 4 km city of ~2,000 buildings, 10-150 m
    tall, with three hospitals carrying rooftop helipads.
    """

    kind: Literal["procedural"] = "procedural"
    seed: int = Field(0, ge=0, lt=2**63)
    extent_m: tuple[Size, Size] = (4000.0, 4000.0)
    block_m: float = Field(45.0, ge=1.0, le=1e4)
    street_m: float = Field(20.0, gt=0.0, le=1e4)
    footprint: FootprintDist = FootprintDist()
    height: HeightDist = HeightDist()
    built_fraction: float = Field(0.54, ge=0.0, le=1.0)
    #: Hospitals, or a count of automatically placed ones ("Hospital A", "Hospital B", ...).
    # a list of hospitals, or a count placed automatically (the validator turns it into a list;
    # the int is in the annotation so the published JSON Schema accepts it too)
    hospitals: list[HospitalSpec] | int = Field(default_factory=_default_hospitals)

    @field_validator("hospitals", mode="before")
    @classmethod
    def _count_to_list(cls, v: object) -> object:
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, list) and len(v) > MAX_HOSPITALS:
            raise ValueError(f"at most {MAX_HOSPITALS} hospitals")
        if isinstance(v, int) and not isinstance(v, bool):
            if v < 0:
                raise ValueError("hospital count must be >= 0")
            if v > MAX_HOSPITALS:
                raise ValueError(f"hospital count must be <= {MAX_HOSPITALS}")
            return [{"name": f"Hospital {i + 1}"} for i in range(v)]
        return v


class GeoJsonCity(_CityBase):
    """Polygon footprints in lon/lat (WGS84, RFC 7946), extruded to their height property."""

    kind: Literal["geojson"] = "geojson"
    path: str
    default_height_m: Height = 12.0
    height_property: str = "height_m"
    min_height_property: str | None = "min_height_m"
    #: Keep only features whose ``kind_property`` is in ``kinds`` (features without the
    #: property are kept). OSM extracts mark ``building:part`` features that duplicate their
    #: building's volume.
    kind_property: str | None = "kind"
    kinds: list[str] = ["building"]


class MeshCity(_CityBase):
    """A triangle mesh (OBJ/STL/GLB/PLY/OFF) loaded with ``trimesh.load(..., force="mesh")``."""

    kind: Literal["mesh"] = "mesh"
    path: str
    up_axis: Literal["z", "y"] = "z"
    #: Multiply file coordinates by this to get metres.
    units: float = Field(1.0, ge=1e-6, le=1e4)
    #: Added after scaling and axis swap [m].
    offset_m: tuple[Coord, Coord, Z] = (0.0, 0.0, 0.0)


class BoxSpec(_Model):
    """One extruded box: centre and size in the ground plane, height, yaw (from x towards y)."""

    center_m: XY
    size_m: tuple[Size, Size]
    height_m: Height
    yaw_deg: float = Field(0.0, ge=-3600.0, le=3600.0)
    base_m: Z = 0.0


class BoxesCity(_CityBase):
    """An explicit list of boxes (test worlds, the wall world)."""

    kind: Literal["boxes"] = "boxes"
    boxes: list[BoxSpec] = Field(max_length=1_000_000)


class NoneCity(_CityBase):
    """An open field without buildings."""

    kind: Literal["none"] = "none"


class OsmPbfCity(_CityBase):
    """OSM PBF buildings through the optional ``osmium`` package (``pip install airspace[osm]``)."""

    kind: Literal["osm_pbf"] = "osm_pbf"
    path: str
    default_height_m: Height = 12.0
    #: Metres per storey for ``building:levels``.
    level_height_m: float = Field(3.0, gt=0.0, le=100.0)


CitySpec = Annotated[
    ProceduralCity | GeoJsonCity | MeshCity | BoxesCity | NoneCity | OsmPbfCity,
    Field(discriminator="kind"),
]

_ADAPTER: TypeAdapter[CitySpec] = TypeAdapter(CitySpec)


def parse_city(data: object) -> CitySpec:
    """Validate a ``city:`` mapping into a ``CitySpec`` (raises pydantic ``ValidationError``).

    Parameters
    ----------
    data : mapping
        The ``city:`` section of a world file, already parsed from YAML.
    """
    return _ADAPTER.validate_python(data)
