"""Find, load and validate guidance plugins: entry-point group ``airspace.guidance``.

Listing reads package metadata only and imports nothing; :func:`load` imports exactly the plugin
a scenario names and checks its class-side contract, reporting every problem at once.

The core's own laws (:mod:`airspace.guidance.builtin`: ``none``) are registered here without an
entry point and take precedence over an entry point of the same name (an older plugin
distribution that still declares ``none`` is shadowed, not an error).
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from pydantic import BaseModel

from airspace.ecs.column import Col
from airspace.errors import PluginError
from airspace.guidance.builtin import BUILTINS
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


def _core_version() -> str:
    from airspace import __version__

    return __version__


def available() -> dict[str, PluginInfo]:
    """Every installed plugin, from package metadata alone: nothing is imported."""
    found = {
        n: PluginInfo(n, f"{c.__module__}:{c.__qualname__}", "airspace", _core_version())
        for n, c in BUILTINS.items()
    }
    found.update({
        n: PluginInfo(n, f"{c.__module__}:{c.__qualname__}", "(local)", "")
        for n, c in _local.items()
    })  # fmt: skip
    for ep in entry_points(group=GROUP):
        if ep.name in BUILTINS:
            continue  # the core's own law wins
        dist, ver = (ep.dist.name, ep.dist.version) if ep.dist else ("(unknown)", "")
        if ep.name in found and found[ep.name].target != ep.value:
            other = found[ep.name]
            raise PluginError(
                ep.name,
                f"provided twice: by {other.dist} {other.version} and by "
                f"{dist} {ver}; uninstall one",
            )
        found[ep.name] = PluginInfo(ep.name, ep.value, dist, ver)
    return dict(sorted(found.items()))


def load(name: str) -> Any:
    """Import and validate exactly the plugin ``name``; no other plugin is imported."""
    if name in _local:
        return _local[name]
    if name in BUILTINS:
        return BUILTINS[name]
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
    problems = class_problems(cls)
    if isinstance(cls, type) and isinstance(getattr(cls, "name", None), str) and cls.name != name:
        problems.append(f"class says name={cls.name!r} but is registered as {name!r}")
    if problems:
        raise PluginError(name, "invalid plugin:\n  - " + "\n  - ".join(problems))


def class_problems(cls: Any) -> list[str]:
    """Every class-side contract problem of ``cls`` (empty list: fine).

    Shared by :func:`validate` (at load time) and the conformance suite
    (:func:`airspace.testing.check_guidance`).
    """
    problems: list[str] = []

    def has(attr: str) -> bool:
        ok = hasattr(cls, attr)
        if not ok:
            problems.append(f"missing class attribute {attr!r}")
        return ok

    if not isinstance(cls, type):
        return [f"the entry point must resolve to a class, got {type(cls).__name__}"]
    if has("name") and (not isinstance(cls.name, str) or not cls.name):
        problems.append(f"name must be a non-empty str (the entry-point name), got {cls.name!r}")
    if has("api_version") and cls.api_version != API_VERSION:
        problems.append(f"api_version={cls.api_version!r}; this airspace speaks {API_VERSION}")
    if has("summary") and (
        not isinstance(cls.summary, str) or not cls.summary.strip() or "\n" in cls.summary.strip()
    ):
        problems.append("summary must be one non-empty line of text")
    if has("Params"):
        p = cls.Params
        if not (isinstance(p, type) and issubclass(p, BaseModel)):
            problems.append("Params must be a pydantic BaseModel subclass")
        else:
            cfg = p.model_config
            if not cfg.get("frozen", False) or cfg.get("extra") != "forbid":
                problems.append(
                    'Params needs model_config = ConfigDict(frozen=True, extra="forbid") '
                    f"(has frozen={cfg.get('frozen', False)}, extra={cfg.get('extra')!r})"
                )
    if has("state_columns"):
        sc = cls.state_columns
        if not isinstance(sc, Mapping):
            problems.append("state_columns must be a mapping of column name to Col")
        else:
            for key, spec in sc.items():
                if not (isinstance(key, str) and key.isidentifier()):
                    problems.append(f"state column name {key!r} is not an identifier")
                if not isinstance(spec, Col):
                    problems.append(
                        f"state_columns[{key!r}] must be an airspace.guidance.Col "
                        f"(use col(dtype, shape, default=..., unit=...)), got {type(spec).__name__}"
                    )
    if has("modes"):
        modes = cls.modes
        if not (isinstance(modes, tuple) and modes and all(isinstance(x, str) for x in modes)):
            problems.append("modes must be a non-empty tuple of str")
        else:
            if modes[0] != "course":
                problems.append(f'modes[0] must be "course" (course keeping), got {modes[0]!r}')
            if len(set(modes)) != len(modes):
                problems.append(f"modes has duplicate names: {modes}")
            if len(modes) > 127:
                problems.append(f"at most 127 modes fit in the int8 out.mode, got {len(modes)}")
            problems += _mode_kind_problems(cls, modes)
    if has("decide"):
        if not callable(cls.decide):
            problems.append("decide must be a method")
        else:
            try:
                names = list(inspect.signature(cls.decide).parameters)
            except (TypeError, ValueError):
                names = ["?"]
            if names != ["self", "batch", "out"]:
                problems.append(
                    f"decide must be decide(self, batch, out), not decide({', '.join(names)})"
                )
    try:
        inspect.signature(cls).bind(object(), object())
    except TypeError:
        problems.append("the constructor must accept (params, ctx): __init__(self, params, ctx)")
    except ValueError:
        pass  # signature unavailable (builtins): let construction tell
    return problems


def describe(name: str) -> dict[str, Any]:
    """Name, version, distribution, summary and parameters (with defaults) of one plugin."""
    info = available()[name]
    cls = load(name)
    props = cls.Params.model_json_schema().get("properties", {})
    params = {}
    for k, f in cls.Params.model_fields.items():
        p = props.get(k, {})
        unit = next((u for suf, u in _UNITS if k.endswith(suf)), "")
        params[k] = {
            "type": p.get("type") or [a.get("type") for a in p.get("anyOf", []) if "type" in a],
            "default": None if f.is_required() else _json(f.default),
            "required": f.is_required(),
            "unit": unit,
            "description": f.description or "",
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


_UNITS = (("_mps2", "m/s^2"), ("_mps", "m/s"), ("_per_s", "1/s"), ("_fpm", "ft/min"),
          ("_deg", "deg"), ("_m", "m"), ("_s", "s"), ("_g", "g"))  # fmt: skip


def _json(v: Any) -> Any:
    """A JSON-ready default value."""
    import json

    try:
        json.dumps(v)
        return v
    except TypeError:
        return list(v) if isinstance(v, tuple) else repr(v)


def _mode_kind_problems(cls: Any, modes: tuple[str, ...]) -> list[str]:
    from collections.abc import Mapping

    from airspace.guidance.protocol import MODE_KINDS

    kinds = getattr(cls, "mode_kinds", None)
    if kinds is None:
        return []
    if not isinstance(kinds, Mapping):
        return [f"mode_kinds must be a mapping of mode name to kind, got {type(kinds).__name__}"]
    out = [f"mode_kinds[{m!r}]: not one of modes {modes}" for m in kinds if m not in modes]
    out += [f"mode_kinds[{m!r}]: unknown kind {k!r}; kinds: {', '.join(MODE_KINDS)}"
            for m, k in kinds.items() if k not in MODE_KINDS]  # fmt: skip
    if kinds.get(modes[0], "course") != "course":
        out.append(f"mode_kinds[{modes[0]!r}]: modes[0] is course keeping, kind 'course'")
    return out


def mode_kinds(cls: Any) -> tuple[str, ...]:
    """The kind (:data:`~airspace.guidance.protocol.MODE_KINDS`) of each of ``cls.modes``.

    Undeclared modes: ``modes[0]`` is ``"course"``, every other one ``"resolution"``.
    """
    declared = getattr(cls, "mode_kinds", None) or {}
    return tuple(
        declared.get(m, "course" if i == 0 else "resolution") for i, m in enumerate(cls.modes)
    )
