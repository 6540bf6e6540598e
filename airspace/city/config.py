"""Pydantic models of a world file's ``city:`` section.

``CitySpec`` is a discriminated union on ``kind``: ``procedural``, ``geojson``, ``mesh``,
``boxes``, ``none`` and ``osm_pbf``. Every model is frozen and forbids unknown keys; every field
with a unit carries it in its name. Paths are relative to the world file. This module only
declares data; it must not import trimesh, embreex or numba.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    TypeAdapter,
    field_validator,
    model_validator,
)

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

XY = tuple[float, float]


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class GeoOrigin(_Model):
    """Geographic origin of the city frame (WGS84)."""

    lat_deg: float = Field(60.1716, ge=-89.0, le=89.0)
    lon_deg: float = Field(24.9443, ge=-180.0, le=180.0)
    #: Ellipsoidal height of z = 0 [m].
    h_m: float = 0.0


class HelipadSpec(_Model):
    """A helipad given in the city frame (``xy_m``) or geographically (``lat_deg``/``lon_deg``).

    ``z_m`` defaults to the roof height under the pad (ground level when there is no building).
    """

    name: str
    xy_m: XY | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    z_m: float | None = None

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
    helipads: list[HelipadSpec] = []
    ground_z_m: float = 0.0
    #: Optional (x, y) size of the world extent centred on the origin [m]; by default the
    #: buildings' bounding box plus ``margin_m`` (procedural: its own ``extent_m``).
    extent_m: XY | None = None
    margin_m: float = Field(200.0, ge=0.0)
    #: Top of the world's extent above ``ground_z_m`` [m].
    ceiling_m: PositiveFloat = 600.0
    #: Cell size of the rooftop height grid used by ``max_height_along`` [m].
    height_grid_cell_m: PositiveFloat = 5.0


class HeightDist(_Model):
    """Building height distribution of a procedural city."""

    distribution: Literal["uniform", "lognormal"] = "uniform"
    min_m: PositiveFloat = 10.0
    max_m: PositiveFloat = 150.0
    #: Median of the lognormal [m] (ignored for uniform).
    median_m: PositiveFloat = 30.0
    #: Shape of the lognormal (sigma of log height).
    sigma: PositiveFloat = 0.6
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

    min_m: PositiveFloat = 20.0
    max_m: PositiveFloat = 45.0

    @model_validator(mode="after")
    def _ordered(self) -> FootprintDist:
        if self.max_m < self.min_m:
            raise ValueError("max_m must be >= min_m")
        return self


class HospitalSpec(_Model):
    """A hospital block; ``center_m`` None places it automatically on a ring around the centre."""

    name: str
    center_m: XY | None = None
    size_m: tuple[PositiveFloat, PositiveFloat] = (60.0, 45.0)
    height_m: PositiveFloat = 35.0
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
    seed: int = 0
    extent_m: XY = (4000.0, 4000.0)
    block_m: PositiveFloat = 45.0
    street_m: PositiveFloat = 20.0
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
        if isinstance(v, int) and not isinstance(v, bool):
            if v < 0:
                raise ValueError("hospital count must be >= 0")
            return [{"name": f"Hospital {i + 1}"} for i in range(v)]
        return v


class GeoJsonCity(_CityBase):
    """Polygon footprints in lon/lat (WGS84, RFC 7946), extruded to their height property."""

    kind: Literal["geojson"] = "geojson"
    path: str
    default_height_m: PositiveFloat = 12.0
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
    units: PositiveFloat = 1.0
    #: Added after scaling and axis swap [m].
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


class BoxSpec(_Model):
    """One extruded box: centre and size in the ground plane, height, yaw (from x towards y)."""

    center_m: XY
    size_m: tuple[PositiveFloat, PositiveFloat]
    height_m: PositiveFloat
    yaw_deg: float = 0.0
    base_m: float = 0.0


class BoxesCity(_CityBase):
    """An explicit list of boxes (test worlds, the wall world)."""

    kind: Literal["boxes"] = "boxes"
    boxes: list[BoxSpec]


class NoneCity(_CityBase):
    """An open field without buildings."""

    kind: Literal["none"] = "none"


class OsmPbfCity(_CityBase):
    """OSM PBF buildings through the optional ``osmium`` package (``pip install airspace[osm]``)."""

    kind: Literal["osm_pbf"] = "osm_pbf"
    path: str
    default_height_m: PositiveFloat = 12.0
    #: Metres per storey for ``building:levels``.
    level_height_m: PositiveFloat = 3.0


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
