"""``airspace world`` commands: ``info`` and ``export``. Mounted by the main CLI as ``world``.

stdout carries machine output only (``--json``: one JSON object); messages go to stderr.
``AirspaceError`` becomes one line on stderr and its exit code.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer

from airspace.errors import AirspaceError

if TYPE_CHECKING:
    from airspace.city.city import City

__all__ = ["export_glb", "world_app"]

world_app = typer.Typer(
    help="Inspect and export the city (buildings) of a world file.", no_args_is_help=True
)


def _fail(exc: AirspaceError) -> typer.Exit:
    from airspace.errors import ConfigError

    msg = str(exc)
    typer.echo(msg if isinstance(exc, ConfigError) else f"error: {msg}", err=True)
    return typer.Exit(code=exc.exit_code)


def export_glb(city: City, out: Path, *, y_up: bool = True) -> int:
    """Write the city mesh to a GLB file, with its georeference in the scene ``extras``.

    Parameters
    ----------
    city : City
        The city to export.
    out : Path
        Output file.
    y_up : bool
        Rotate to glTF's y-up convention ((x, y, z) -> (x, z, -y)); ``False`` keeps z-up.

    Returns
    -------
    int
        Bytes written.
    """
    import trimesh

    v = city.vertices
    if y_up:
        v = np.column_stack([v[:, 0], v[:, 2], -v[:, 1]])
    scene = trimesh.Scene()
    if len(city.faces):
        scene.add_geometry(trimesh.Trimesh(v, city.faces, process=False), geom_name="buildings")
    lat, lon, h = city.origin
    scene.metadata["airspace"] = {
        "frame": "transverse Mercator centred on the origin (x east, y north), z height [m]",
        "up_axis": "y" if y_up else "z",
        "origin": {"lat_deg": lat, "lon_deg": lon, "h_m": h},
        "building_count": city.building_count,
        "helipads": [
            {"name": n, "xyz_m": [float(v) for v in p]}
            for n, p in zip(city.helipad_names, city.helipads, strict=True)
        ],
        "content_hash": city.content_hash,
        "source": city.source,
        "attribution": "© OpenStreetMap contributors (ODbL 1.0)"
        if city.kind in ("geojson", "osm_pbf")
        else "",
    }
    import os

    from airspace.results.tables import temp_name

    data = scene.export(file_type="glb")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(out)
    try:
        tmp.write_bytes(data)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return len(data)


@world_app.command("info")
def info(
    file: Annotated[Path, typer.Argument(help="Scenario YAML file with a city: section.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    backend: Annotated[str, typer.Option(help="Ray backend: embree or numpy.")] = "embree",
) -> None:
    """Show building count, extent, height statistics, helipads, triangles and content hash."""
    from airspace.city.loader import load_city

    try:
        city = load_city(file, backend=backend)  # type: ignore[arg-type]
    except AirspaceError as exc:
        raise _fail(exc) from None
    d = city.info()
    if as_json:
        sys.stdout.write(json.dumps(d) + "\n")
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{file}", show_header=False)
    t.add_column(no_wrap=True)
    t.add_column(overflow="fold")
    t.add_row("kind", f"{d['kind']} ({d['source']})")
    o = d["origin"]
    t.add_row("origin", f"{o['lat_deg']:.6f} N, {o['lon_deg']:.6f} E, h {o['h_m']:g} m")
    t.add_row("buildings", str(d["building_count"]))
    ex = d["extent_m"]
    t.add_row("extent", f"{ex[0]:.0f} m x {ex[1]:.0f} m, ceiling {d['bounds_m'][1][2]:.0f} m")
    hs = d["height_m"]
    if hs["min"] is not None:
        t.add_row(
            "height",
            f"min {hs['min']:.1f}, median {hs['median']:.1f}, p90 {hs['p90']:.1f}, "
            f"max {hs['max']:.1f} m",
        )
    t.add_row("defaults applied", str(d["defaults_applied"]))
    pads = ", ".join(
        f"{p['name']} ({p['xyz_m'][0]:.0f}, {p['xyz_m'][1]:.0f}, {p['xyz_m'][2]:.0f})"
        for p in d["helipads"]
    )
    t.add_row("helipads", f"{len(d['helipads'])}: {pads}" if pads else "0")
    t.add_row("triangles", str(d["triangle_count"]))
    t.add_row("content hash", d["content_hash"])
    Console().print(t)


@world_app.command("export")
def export(
    file: Annotated[Path, typer.Argument(help="Scenario YAML file with a city: section.")],
    glb: Annotated[Path, typer.Option("--glb", help="Output GLB file.")],
    z_up: Annotated[bool, typer.Option("--z-up", help="Keep z up instead of glTF y-up.")] = False,
) -> None:
    """Export the city mesh as GLB (origin lat/lon in the scene extras)."""
    from airspace.city.loader import load_city

    if glb.is_dir():
        typer.echo(f"--glb: {glb} is a folder; give a file path such as {glb / 'city.glb'}",
                   err=True)  # fmt: skip
        raise typer.Exit(2)
    try:
        city = load_city(file)
    except AirspaceError as exc:
        raise _fail(exc) from None
    try:
        n = export_glb(city, glb, y_up=not z_up)
    except OSError as exc:
        typer.echo(f"--glb: cannot write {glb}: {exc.strerror or exc}", err=True)
        raise typer.Exit(1) from None
    typer.echo(f"wrote {glb} ({n} bytes, {city.triangle_count} triangles)", err=True)
