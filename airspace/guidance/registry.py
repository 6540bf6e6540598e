"""Find, load and validate guidance plugins: entry-point group ``airspace.guidance``.

Listing reads package metadata only and imports nothing; :func:`load` imports exactly the plugin
a scenario names and checks its class-side contract, reporting every problem at once.
"""

from __future__ import annotations

import difflib
import inspect
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from pydantic import BaseModel

from airspace.ecs.column import Col
from airspace.errors import PluginError
from airspace.guidance.protocol import API_VERSION

GROUP = "airspace.guidance"
_local: dict[str, Any] = {}  # in-process plugins: tests, notebooks, experiments


@dataclass(frozen=True, slots=True)
class PluginInfo:
    """One installed plugin, as listed by ``airspace plugins``."""

    name: str
    target: str  # "package.module:Class"
    dist: str  # distribution name
    version: str  # distribution version


def register(cls: Any) -> Any:
    """Register a plugin class in this process without packaging it; usable as a decorator."""
    validate(cls, getattr(cls, "name", "?"))
    _local[cls.name] = cls
    return cls


def unregister(name: str) -> None:
    """Remove an in-process plugin (tests)."""
    _local.pop(name, None)


def available() -> dict[str, PluginInfo]:
    """Every installed plugin, from package metadata alone: nothing is imported."""
    found = {
        n: PluginInfo(n, f"{c.__module__}:{c.__qualname__}", "(local)", "") for n, c in _local.items()
    }
    for ep in entry_points(group=GROUP):
        dist, ver = (ep.dist.name, ep.dist.version) if ep.dist else ("(unknown)", "")
        if ep.name in found and found[ep.name].target != ep.value:
            other = found[ep.name]
            raise PluginError(ep.name, f"provided twice: by {other.dist} {other.version} and by "
                              f"{dist} {ver}; uninstall one")  # fmt: skip
        found[ep.name] = PluginInfo(ep.name, ep.value, dist, ver)
    return dict(sorted(found.items()))


def load(name: str) -> Any:
    """Import and validate exactly the plugin ``name``; no other plugin is imported."""
    if name in _local:
        return _local[name]
    eps = [ep for ep in entry_points(group=GROUP) if ep.name == name]
    if not eps:
        known = sorted(available())
        hint = difflib.get_close_matches(name, known, n=1, cutoff=0.4)
        raise PluginError(
            name,
            f"not installed; did you mean {hint[0]!r}?"
            if hint
            else f"not installed; installed: {', '.join(known) or 'none'}",
        )
    ep = eps[0]
    try:
        cls = ep.load()
    except Exception as exc:  # third-party import code can raise anything
        raise PluginError(name, f"importing {ep.value} failed: {exc!r}") from exc
    validate(cls, name)
    return cls


def validate(cls: Any, name: str) -> None:
    """Check the class-side contract at load time and report every problem at once."""
    problems: list[str] = []

    def has(attr: str) -> bool:
        ok = hasattr(cls, attr)
        if not ok:
            problems.append(f"missing class attribute {attr!r}")
        return ok

    if has("name") and cls.name != name:
        problems.append(f"class says name={cls.name!r} but is registered as {name!r}")
    if has("api_version") and cls.api_version != API_VERSION:
        problems.append(f"api_version={cls.api_version}; this airspace speaks {API_VERSION}")
    has("summary")
    if has("Params") and not (isinstance(cls.Params, type) and issubclass(cls.Params, BaseModel)):
        problems.append("Params must be a pydantic BaseModel subclass")
    if has("state_columns") and not all(isinstance(s, Col) for s in cls.state_columns.values()):
        problems.append("state_columns values must be airspace.ecs.column.Col specs")
    if has("modes") and (
        not isinstance(cls.modes, tuple) or not cls.modes or not all(isinstance(m, str) for m in cls.modes)
    ):
        problems.append("modes must be a non-empty tuple of str (modes[0] is course keeping)")
    if has("decide"):
        params = list(inspect.signature(cls.decide).parameters)
        if params != ["self", "batch", "out"]:
            problems.append(f"decide must be decide(self, batch, out), not decide({', '.join(params)})")
    if problems:
        raise PluginError(name, "invalid plugin:\n  - " + "\n  - ".join(problems))


def describe(name: str) -> dict[str, Any]:
    """Name, version, distribution, summary and parameters (with defaults) of one plugin."""
    info = available()[name]
    cls = load(name)
    params = {
        k: {"type": str(f.annotation), "default": None if f.is_required() else repr(f.default)}
        for k, f in cls.Params.model_fields.items()
    }
    return {
        "name": name,
        "version": info.version,
        "distribution": info.dist,
        "target": info.target,
        "summary": cls.summary,
        "modes": list(cls.modes),
        "params": params,
    }
