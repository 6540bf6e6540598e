"""Command-line overrides: ``--set`` items and the shorthand options, as scenario overrides.

``--agents N`` scales the fleets with random routes to ``N`` aircraft in total (in proportion to
their counts), ``--seed`` and ``--duration`` set ``run.seed`` and ``run.duration_s``. Shared by
``airspace run``, ``compare`` and ``sweep``.
"""

from __future__ import annotations

from pathlib import Path


def cli_overrides(
    overrides: list[str] | None,
    agents: int | None,
    duration: float | None,
    seed: int | None,
    path: Path,
) -> list[str]:
    """``--set`` items plus what ``--seed``, ``--duration`` and ``--agents`` mean for the
    scenario at ``path``, each tagged with its option (so an error names the option)."""
    out = list(overrides or [])
    if seed is not None:
        out.append((f"run.seed={seed}", "--seed"))
    if duration is not None:
        out.append((f"run.duration_s={duration}", "--duration"))
    if agents is not None:
        from airspace.config import yamlio

        doc = yamlio.load_yaml(path)
        fleets = doc.data.get("fleets") or [{"name": "traffic", "count": 200}]
        if not isinstance(fleets, list):
            fleets = []
        counts = [_count(f.get("count")) if isinstance(f, dict) else 0 for f in fleets]
        scalable = [
            i
            for i, f in enumerate(fleets)
            if isinstance(f, dict)
            and isinstance(f.get("routes") or {}, dict)
            and (f.get("routes") or {}).get("kind", "random") == "random"
        ]
        if not scalable:
            from airspace.errors import ConfigError

            raise ConfigError(f"{path}:1:1: --agents: no fleet with random routes to scale")
        total = sum(counts[i] for i in scalable) or len(scalable)
        new = [round(agents * (counts[i] or 1) / total) for i in scalable]
        new[0] += agents - sum(new)
        if "fleets" not in doc.data:
            out.insert(0, ("fleets.0.name=traffic", "--agents"))
        out.extend(
            (f"fleets.{i}.count={n}", "--agents") for i, n in zip(scalable, new, strict=True)
        )
    return out


def _count(v: object) -> int:
    """A fleet count for scaling by --agents; the schema reports a bad one later."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= 1e9:
        return 0
    return int(v)
