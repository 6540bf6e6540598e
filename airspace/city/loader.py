"""Read the ``city:`` section of a scenario YAML file into a ``CitySpec`` and a ``City``.

A stop-gap until the project's YAML loader (with line:col marks) takes over: errors already read
``file: dotted.path: message`` and are :class:`~airspace.errors.ConfigError`.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from airspace.city.build import build_city
from airspace.city.city import Backend, City
from airspace.city.config import CitySpec
from airspace.errors import ConfigError

__all__ = ["load_city", "load_city_spec", "spec_error"]


def spec_error(path: Path | str, exc: ValidationError, prefix: str = "city") -> ConfigError:
    """Turn a pydantic error on the ``city:`` mapping into one ``ConfigError`` listing all issues.

    Parameters
    ----------
    path : Path
        World file, named in the message.
    exc : ValidationError
        From validating the mapping under ``prefix``.
    prefix : str
        Dotted location of the mapping inside the file.
    """
    lines = []
    kinds = {"procedural", "geojson", "mesh", "boxes", "none", "osm_pbf"}
    for err in exc.errors():
        parts = list(err["loc"])
        if parts and parts[0] in kinds:  # the discriminated union's tag, not a key of the file
            parts = parts[1:]
        loc = ".".join(str(p) for p in (prefix, *parts))
        got = f" (got {err['input']!r})" if "input" in err and err["type"] != "missing" else ""
        lines.append(f"{path}: {loc}: {err['msg']}{got}")
    return ConfigError("\n".join(lines))


def load_city_spec(path: Path | str) -> tuple[CitySpec, Path]:
    """Validate the ``city:`` section of a scenario file.

    Parameters
    ----------
    path : Path
        YAML scenario file.

    Returns
    -------
    spec : CitySpec
    base_dir : Path
        The file's folder, against which the spec's relative paths resolve.
    """
    from airspace.config import yamlio

    p = Path(path)
    doc = yamlio.load_yaml(p)  # file:line:col errors for syntax, like every other command
    if "city" not in doc.data:
        raise ConfigError(f"{p}:1:1: city: missing section (add `city: {{kind: procedural}}`)")
    from airspace.config.schema import Scenario

    part = {"city": doc.data["city"]}
    try:
        spec = Scenario.model_validate(part).city
    except ValidationError as exc:
        raise ConfigError(yamlio.explain(doc, exc, Scenario, (), part)) from None
    return spec, p.resolve().parent


def load_city(path: Path | str, backend: Backend = "embree") -> City:
    """Build the city of a scenario file (see :func:`airspace.city.build.build_city`).

    Errors in the city's own files (GeoJSON, meshes) are located at ``city.path``.
    """
    import re

    from airspace.config import yamlio
    from airspace.errors import AssetError

    spec, base = load_city_spec(path)
    try:
        return build_city(spec, base, backend=backend)
    except (AssetError, ConfigError) as exc:
        msg = str(exc)
        if re.match(r"^\S+:\d+:\d+: ", msg):
            raise
        doc = yamlio.load_yaml(Path(path))
        m = re.match(r"^([A-Za-z_]\w*(?:\.\w+)*): ", msg)
        if m:
            loc = tuple(int(p) if p.isdigit() else p for p in m[1].split("."))
            raise ConfigError(f"{doc.where(loc)}: {msg}") from None
        raise ConfigError(f"{doc.where(('city', 'path'))}: city.path: {msg}") from None
