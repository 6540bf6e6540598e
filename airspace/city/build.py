"""World sources: turn a validated ``CitySpec`` into a :class:`~airspace.city.city.City`.

One function per ``kind`` produces :class:`~airspace.city.city.CityData` arrays (procedural and
boxes fully vectorised; GeoJSON loops over polygons only for earcut); ``build_city`` dispatches
and picks the ray backend. Paths in the spec are relative to ``base_dir`` (the world file's
folder). Missing or malformed inputs raise ``AssetError``; inconsistent specs ``ConfigError``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import re
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from airspace.city.city import Backend, City, CityData
from airspace.city.config import (
    BoxesCity,
    CitySpec,
    GeoJsonCity,
    MeshCity,
    NoneCity,
    OsmPbfCity,
    ProceduralCity,
)
from airspace.city.extrude import box_corners, boxes_mesh, prisms_mesh
from airspace.city.geodesy import LocalProjection
from airspace.city.procedural import generate_procedural
from airspace.errors import AssetError, ConfigError

__all__ = ["build_city", "city_data"]

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]


def build_city(spec: CitySpec, base_dir: Path | str = ".", backend: Backend = "embree") -> City:
    """Build the city of a world file.

    Parameters
    ----------
    spec : CitySpec
        The validated ``city:`` section.
    base_dir : Path
        Folder that relative paths in ``spec`` are resolved against (the world file's folder).
    backend : {"embree", "numpy"}
        Ray backend; ``"embree"`` falls back to numpy with a warning when embreex is missing.

    Returns
    -------
    City
    """
    return City(city_data(spec, Path(base_dir)), backend=backend)


def city_data(spec: CitySpec, base_dir: Path) -> CityData:
    """Produce the arrays of a city without building any index (see :func:`build_city`)."""
    builders = {
        "procedural": _procedural,
        "boxes": _boxes,
        "none": _none,
        "geojson": _geojson,
        "mesh": _mesh,
        "osm_pbf": _osm_pbf,
    }
    parts = builders[spec.kind](spec, Path(base_dir))
    return _finish(spec, **parts)


# ---------------------------------------------------------------------------- common tail


def _extent_bounds(spec: CitySpec, vertices: F64) -> F64:
    z0 = spec.ground_z_m
    top = z0 + spec.ceiling_m
    if spec.extent_m is not None:
        half = 0.5 * np.asarray(spec.extent_m, dtype=np.float64)
        lo, hi = -half, half
    elif len(vertices):
        lo = vertices[:, :2].min(axis=0) - spec.margin_m
        hi = vertices[:, :2].max(axis=0) + spec.margin_m
    else:
        lo, hi = np.array([-2000.0, -2000.0]), np.array([2000.0, 2000.0])
    if len(vertices):
        top = max(top, float(vertices[:, 2].max()) + 50.0)
    return np.array([[lo[0], lo[1], z0], [hi[0], hi[1], top]])


def _finish(
    spec: CitySpec,
    *,
    source: str,
    vertices: F64,
    faces: NDArray[np.int64],
    face_building: NDArray[np.int64],
    base_m: F64,
    heights_m: F64,
    footprints: list[shapely.Polygon],
    extruded: bool,
    names: tuple[str, ...] = (),
    helipads: F64 | None = None,
    helipad_names: tuple[str, ...] = (),
    defaults_applied: int = 0,
) -> CityData:
    o = spec.origin
    data = CityData(
        kind=spec.kind,
        source=source,
        vertices=np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3),
        faces=np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3),
        face_building=np.ascontiguousarray(face_building, dtype=np.int64),
        base_m=np.asarray(base_m, dtype=np.float64),
        heights_m=np.asarray(heights_m, dtype=np.float64),
        footprints=footprints,
        extruded=extruded,
        bounds=_extent_bounds(spec, np.asarray(vertices).reshape(-1, 3)),
        origin=(o.lat_deg, o.lon_deg, o.h_m),
        helipads=np.zeros((0, 3)) if helipads is None else helipads,
        helipad_names=helipad_names,
        names=names or ("",) * len(heights_m),
        defaults_applied=defaults_applied,
        ground_z_m=spec.ground_z_m,
        height_grid_cell_m=spec.height_grid_cell_m,
    )
    if not spec.helipads:
        return data
    # Spec helipads: z defaults to the roof under the pad (needs the footprint index).
    proj = LocalProjection(o.lat_deg, o.lon_deg)
    xy = np.array(
        [
            hp.xy_m if hp.xy_m is not None else proj.from_latlon(hp.lat_deg, hp.lon_deg)
            for hp in spec.helipads
        ],
        dtype=np.float64,
    ).reshape(-1, 2)
    roof = np.full(len(xy), spec.ground_z_m)
    if len(data.heights_m):
        tree = shapely.STRtree(np.asarray(data.footprints, dtype=object))
        pi, bi = tree.query(shapely.points(xy), predicate="intersects")
        np.maximum.at(roof, pi, data.heights_m[bi])
    z = np.array([hp.z_m if hp.z_m is not None else roof[i] for i, hp in enumerate(spec.helipads)])
    pads = np.concatenate([data.helipads, np.column_stack([xy, z])])
    names = data.helipad_names + tuple(hp.name for hp in spec.helipads)
    return dataclasses.replace(data, helipads=pads, helipad_names=names)


def _box_parts(center: F64, size: F64, yaw_rad: F64, base: F64, top: F64) -> dict[str, Any]:
    corners = box_corners(center, size, yaw_rad)
    v, f, fb = boxes_mesh(corners, base, top)
    return {
        "vertices": v,
        "faces": f,
        "face_building": fb,
        "base_m": base,
        "heights_m": top,
        "footprints": list(shapely.polygons(corners)),
        "extruded": True,
    }


# ---------------------------------------------------------------------------- kinds


def _procedural(spec: ProceduralCity, base_dir: Path) -> dict[str, Any]:
    boxes = generate_procedural(spec)
    parts = _box_parts(boxes.center, boxes.size, boxes.yaw_rad, boxes.base, boxes.top)
    return {
        **parts,
        "source": f"procedural(seed={spec.seed})",
        "names": boxes.names,
        "helipads": boxes.helipads,
        "helipad_names": boxes.helipad_names,
    }


def _boxes(spec: BoxesCity, base_dir: Path) -> dict[str, Any]:
    n = len(spec.boxes)
    center = np.array([b.center_m for b in spec.boxes], dtype=np.float64).reshape(n, 2)
    size = np.array([b.size_m for b in spec.boxes], dtype=np.float64).reshape(n, 2)
    yaw = np.radians([b.yaw_deg for b in spec.boxes]).astype(np.float64).reshape(n)
    base = spec.ground_z_m + np.array([b.base_m for b in spec.boxes], dtype=np.float64)
    top = spec.ground_z_m + np.array([b.height_m for b in spec.boxes], dtype=np.float64)
    bad = np.flatnonzero(top <= base)
    if len(bad):
        raise ConfigError(f"city.boxes.{bad[0]}.height_m: must be above base_m")
    return {**_box_parts(center, size, yaw, base.reshape(n), top.reshape(n)), "source": "boxes"}


def _none(spec: NoneCity, base_dir: Path) -> dict[str, Any]:
    return {
        "source": "none",
        "vertices": np.zeros((0, 3)),
        "faces": np.zeros((0, 3), dtype=np.int64),
        "face_building": np.zeros(0, dtype=np.int64),
        "base_m": np.zeros(0),
        "heights_m": np.zeros(0),
        "footprints": [],
        "extruded": True,
    }


def _resolve(path: str, base_dir: Path, what: str) -> Path:
    p = Path(path)
    if not p.is_absolute():
        p = base_dir / p
    if not p.is_file():
        raise AssetError(f"city.path: {what} file not found: {p}")
    return p


def _as_float(v: object) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return float(v) if np.isfinite(v) else None
    m = re.search(r"[-+]?\d+(?:\.\d+)?", str(v).replace(",", "."))
    return float(m.group()) if m else None


def _explode_valid(geom: shapely.Geometry) -> list[shapely.Polygon]:
    """Valid polygons of a (multi)polygon, repairing invalid rings."""
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    polys = [
        g
        for g in shapely.get_parts(geom)
        if g.geom_type == "Polygon" and not g.is_empty and g.area > 0
    ]
    out: list[shapely.Polygon] = []
    for g in polys:
        out.extend(p for p in shapely.get_parts(g) if p.geom_type == "Polygon")
    return out


def _extruded_polygons(
    spec: CitySpec,
    polys: list[shapely.Polygon],
    base: F64,
    top: F64,
    names: list[str],
    source: str,
    defaults: int,
) -> dict[str, Any]:
    v, f, fb = prisms_mesh(polys, base, top)
    return {
        "source": source,
        "vertices": v,
        "faces": f,
        "face_building": fb,
        "base_m": base,
        "heights_m": top,
        "footprints": polys,
        "extruded": True,
        "names": tuple(names),
        "defaults_applied": defaults,
    }


#: a footprint farther than this from the city origin is not part of the city [m]
MAX_FOOTPRINT_DISTANCE_M = 1e6


def _polygon_rings(gj: dict) -> list[list] | None:
    """The rings of a GeoJSON (Multi)Polygon as lists, or None when malformed."""
    coords = gj.get("coordinates")
    if not isinstance(coords, list):
        return None
    polys = [coords] if gj.get("type") == "Polygon" else coords
    rings = []
    for poly in polys:
        if not isinstance(poly, list):
            return None
        rings.extend(poly)
    return rings


def _check_feature(gj: dict, i: int, path: Path, proj: LocalProjection) -> str | None:
    """Why feature ``i`` is skipped (None: keep it); coordinates off the globe raise."""
    rings = _polygon_rings(gj)
    if rings is None:
        return "malformed coordinates"
    if not rings:
        return "empty polygon"
    pts = []
    for ring in rings:
        try:
            a = np.asarray(ring, dtype=np.float64)
        except (TypeError, ValueError):
            return "malformed coordinates"
        if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] not in (2, 3):
            return "empty ring" if a.size == 0 else "malformed coordinates"
        if a.shape[0] < 4:
            return "a ring of fewer than 4 positions"
        pts.append(a[:, :2])
    ll = np.concatenate(pts)
    if not np.isfinite(ll).all():
        raise AssetError(f"{path}: features[{i}]: coordinates are not finite numbers")
    bad_lon = np.abs(ll[:, 0]) > 180.0
    bad_lat = np.abs(ll[:, 1]) > 90.0
    if bad_lon.any() or bad_lat.any():
        k = int(np.flatnonzero(bad_lon | bad_lat)[0])
        raise AssetError(
            f"{path}: features[{i}]: position [{ll[k, 0]:g}, {ll[k, 1]:g}] is not "
            "[longitude, latitude] in degrees (|lon| <= 180, |lat| <= 90)"
        )
    if np.ptp(ll[:, 0]) > 180.0:
        return "spans more than half the globe"
    xy = proj.from_latlon(ll[:, 1], ll[:, 0])
    if not np.isfinite(xy).all() or np.abs(xy).max() > MAX_FOOTPRINT_DISTANCE_M:
        return f"farther than {MAX_FOOTPRINT_DISTANCE_M / 1e3:.0f} km from the city origin"
    return None


def _geojson(spec: GeoJsonCity, base_dir: Path) -> dict[str, Any]:
    path = _resolve(spec.path, base_dir, "GeoJSON")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise AssetError(f"{path}: not readable as GeoJSON: nested too deeply") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AssetError(f"{path}: not readable as GeoJSON: {exc}") from exc
    if not isinstance(doc, dict):
        raise AssetError(f"{path}: not a GeoJSON object")
    if doc.get("type") == "FeatureCollection":
        features = doc.get("features")
    elif doc.get("type") == "Feature":
        features = [doc]
    else:
        raise AssetError(f"{path}: expected a FeatureCollection, got type {doc.get('type')!r}")
    if not isinstance(features, list):
        raise AssetError(f"{path}: 'features' must be a list")
    proj = LocalProjection(spec.origin.lat_deg, spec.origin.lon_deg)
    geoms: list[shapely.Geometry] = []
    props: list[dict[str, Any]] = []
    skipped: dict[str, int] = {}
    noted: dict[str, int] = {}
    for i, feat in enumerate(features):  # per feature: parse and filter (build time only)
        gj = feat.get("geometry") if isinstance(feat, dict) else None
        if not isinstance(gj, dict) or gj.get("type") not in ("Polygon", "MultiPolygon"):
            continue
        p = feat.get("properties") or {}
        if not isinstance(p, dict):  # kept, without properties (default height)
            noted["properties not an object"] = noted.get("properties not an object", 0) + 1
            p = {}
        kind = p.get(spec.kind_property) if spec.kind_property is not None else None
        if kind is not None and kind not in spec.kinds:
            continue
        why = _check_feature(gj, i, path, proj)
        if why is not None:
            skipped[why] = skipped.get(why, 0) + 1
            continue
        try:
            geoms.append(shapely.from_geojson(json.dumps(gj)))
        except (shapely.errors.GEOSException, ValueError, TypeError):
            skipped["bad geometry"] = skipped.get("bad geometry", 0) + 1
            continue
        props.append(p)
    if skipped:
        log.warning("%s: skipped %d features: %s", path, sum(skipped.values()),
                    ", ".join(f"{n} {why}" for why, n in sorted(skipped.items())))  # fmt: skip
    if noted:
        log.warning("%s: %s (used without properties)", path,
                    ", ".join(f"{n} with {why}" for why, n in sorted(noted.items())))  # fmt: skip
    heights = [_as_float(p.get(spec.height_property)) for p in props]
    mins = [
        (_as_float(p.get(spec.min_height_property)) if spec.min_height_property else None) or 0.0
        for p in props
    ]
    names = [str(p.get("name") or "") for p in props]
    return _lonlat_prisms(spec, proj, geoms, heights, mins, names, path)


def _lonlat_prisms(spec, proj, geoms, heights, mins, names, path) -> dict[str, Any]:
    """Extrude lon/lat footprints into the city frame, with the default height where unknown.

    ``heights`` entries that are None or <= 0 get ``spec.default_height_m`` (counted per
    polygon part); a minimum height is used only when it is below the building's top.
    """
    # Project every coordinate at once: footprints are lon, lat.
    projected = shapely.transform(
        np.asarray(geoms, dtype=object), lambda c: proj.from_latlon(c[:, 1], c[:, 0])
    )
    polys: list[shapely.Polygon] = []
    base: list[float] = []
    top: list[float] = []
    nm: list[str] = []
    defaults = 0
    for g, h, mh, name in zip(projected, heights, mins, names, strict=True):
        used_default = h is None or h <= 0 or h > 2e4  # no building is 20 km tall
        hh = spec.default_height_m if used_default else float(h)
        parts = _explode_valid(g)
        if not parts:
            continue
        defaults += int(used_default) * len(parts)
        for poly in parts:
            polys.append(poly)
            base.append(spec.ground_z_m + (mh if 0 <= mh < hh else 0.0))
            top.append(spec.ground_z_m + hh)
            nm.append(name)
    if defaults:
        log.info("%s: default height %.1f m applied to %d buildings", path,
                 spec.default_height_m, defaults)  # fmt: skip
    return _extruded_polygons(spec, polys, np.array(base), np.array(top), nm, str(path), defaults)


def _mesh(spec: MeshCity, base_dir: Path) -> dict[str, Any]:
    import trimesh

    path = _resolve(spec.path, base_dir, "mesh")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise AssetError(f"{path}: not readable as a mesh: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise AssetError(f"{path}: no triangles found")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if spec.up_axis == "y":  # glTF convention: y up, -z north
        v = np.column_stack([v[:, 0], -v[:, 2], v[:, 1]])
    if not np.isfinite(v).all():
        raise AssetError(f"{path}: vertex coordinates are not finite numbers")
    v = v * spec.units + np.asarray(spec.offset_m) + np.array([0.0, 0.0, spec.ground_z_m])
    far = float(np.abs(v).max()) if len(v) else 0.0
    if far > MAX_FOOTPRINT_DISTANCE_M:
        raise AssetError(
            f"{path}: a vertex lies {far:.3g} m from the origin (after units and "
            f"offset_m), beyond {MAX_FOOTPRINT_DISTANCE_M:.0e} m; check city.units"
        )
    faces = np.asarray(mesh.faces, dtype=np.int64)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(faces))
    order = np.argsort(labels, kind="stable")
    faces, labels = faces[order], labels[order].astype(np.int64)
    n_b = int(labels.max()) + 1
    fz = v[faces][:, :, 2]
    top = np.full(n_b, -np.inf)
    base = np.full(n_b, np.inf)
    np.maximum.at(top, labels, fz.max(axis=1))
    np.minimum.at(base, labels, fz.min(axis=1))
    vlabel = np.full(len(v), -1, dtype=np.int64)
    vlabel[faces.ravel()] = np.repeat(labels, 3)
    used = vlabel >= 0
    hulls = shapely.convex_hull(shapely.multipoints(v[used, :2], indices=vlabel[used]))
    return {
        "source": str(path),
        "vertices": v,
        "faces": faces,
        "face_building": labels,
        "base_m": base,
        "heights_m": top,
        "footprints": list(hulls),
        "extruded": False,
    }


def _osm_pbf(spec: OsmPbfCity, base_dir: Path) -> dict[str, Any]:
    try:
        import osmium
    except ImportError as exc:
        raise ConfigError(
            "city.kind: 'osm_pbf' needs the optional package osmium "
            "(pip install 'airspace[osm]'), or convert the file to GeoJSON first"
        ) from exc
    path = _resolve(spec.path, base_dir, "OSM PBF")
    proj = LocalProjection(spec.origin.lat_deg, spec.origin.lon_deg)
    fab = osmium.geom.WKBFactory()
    geoms: list[shapely.Geometry] = []
    hs: list[float | None] = []
    mins: list[float] = []
    names: list[str] = []
    part_geoms: list[shapely.Geometry] = []
    part_hs: list[float] = []

    def tag_heights(tags: dict[str, str]) -> tuple[float | None, float]:
        h = _as_float(tags.get("height")) or _as_float(tags.get("building:height"))
        if h is None and tags.get("building:levels") is not None:
            lv = _as_float(tags.get("building:levels"))
            rl = _as_float(tags.get("roof:levels")) or 0.0
            h = None if lv is None else (lv + rl) * spec.level_height_m
        mh = _as_float(tags.get("min_height"))
        if mh is None and tags.get("building:min_level") is not None:
            mh = (_as_float(tags.get("building:min_level")) or 0.0) * spec.level_height_m
        return h, mh or 0.0

    try:
        fp = (
            osmium.FileProcessor(str(path))
            .with_areas()
            .with_filter(osmium.filter.KeyFilter("building", "building:part"))
        )
        for o in fp:  # OSM objects at build time
            if not o.is_area():
                continue
            tags = dict(o.tags)
            try:
                g = shapely.from_wkb(bytes.fromhex(fab.create_multipolygon(o)))
            except (RuntimeError, shapely.errors.GEOSException):
                continue
            h, mh = tag_heights(tags)
            if "building" not in tags:  # a building:part: only lends its height
                if h:
                    part_geoms.append(shapely.make_valid(g).representative_point())
                    part_hs.append(h)
                continue
            geoms.append(g)
            hs.append(h)
            mins.append(mh)
            names.append(tags.get("name") or "")
    except RuntimeError as exc:
        raise AssetError(f"{path}: not readable as OSM PBF: {exc}") from exc
    # Buildings without a height of their own take their tallest contained part's (same rule
    # as the shipped GeoJSON extract).
    missing = [i for i, h in enumerate(hs) if not h]
    if part_geoms and missing:
        tree = shapely.STRtree(part_geoms)
        bi, pi = tree.query(
            shapely.make_valid(np.asarray([geoms[i] for i in missing], dtype=object)),
            predicate="contains",
        )
        best = np.zeros(len(missing))
        np.maximum.at(best, bi, np.asarray(part_hs)[pi])
        for k, i in enumerate(missing):
            if best[k] > 0:
                hs[i] = float(best[k])
    return _lonlat_prisms(spec, proj, geoms, hs, mins, names, path)
