"""What the ``import-scn`` and ``export`` commands do, kept out of the thin CLI module."""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from airspace.errors import ConfigError
from airspace.interop.io import atomic_write_text


def import_scn(scn: Path, out: Path | None, *, strict: bool = False,
               duration_s: float | None = None) -> Path:  # fmt: skip
    """Read a BlueSky scenario, report what was not understood, write the scenario YAML."""
    from airspace.config import schema
    from airspace.interop.bluesky import to_scenario

    if duration_s is not None and not duration_s > 0:
        raise ConfigError(f"--duration: must be > 0, got {duration_s}")
    imp = to_scenario(Path(scn), duration_s=duration_s)
    for line in imp.report:
        print(line, file=sys.stderr)
    if strict and imp.report:
        raise ConfigError(f"{scn}:1:1: --strict: {len(imp.report)} command(s) not understood "
                          "(listed above); nothing written")  # fmt: skip
    out = Path(out) if out else Path(scn).with_suffix(".yaml")
    text = f"# {imp.scenario['description']}: {imp.n_aircraft} aircraft\n" + yaml.safe_dump(
        imp.scenario, sort_keys=False, default_flow_style=None, width=100
    )
    tmp = out.with_name(out.name + ".check.yaml")
    atomic_write_text(tmp, text)
    try:
        schema.load(tmp)  # the output must be a valid scenario
    finally:
        tmp.unlink(missing_ok=True)
    return atomic_write_text(out, text)
