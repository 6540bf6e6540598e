"""Provenance of a run: what ``manifest.json`` records besides the run's status and summary.

The resolved config and its sha256, the seed and how streams derive from it, input-file
hashes, the city, the plugins' distributions, package versions, the platform, argv and the git
commit (with a hash of the diff when the work tree is dirty).
"""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from airspace import __version__
from airspace.city.city import City
from airspace.config.schema import Resolved
from airspace.ecs.world import World
from airspace.systems.slots import GuidanceSlots


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parents[1],
            timeout=5,
            check=False,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parents[1],
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + ("-dirty" if dirty else "")


def git_diff_sha() -> str | None:
    """sha256 of ``git diff HEAD`` when the work tree is dirty (so a dirty run is identifiable)."""
    try:
        here = Path(__file__).parents[1]
        out = subprocess.run(["git", "diff", "HEAD"], capture_output=True, cwd=here, timeout=10,
                             check=False)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0 or not out.stdout:
        return None
    return hashlib.sha256(out.stdout).hexdigest()


def manifest(resolved: Resolved, world: World, argv: list[str] | None) -> dict[str, Any]:
    """The provenance part of ``manifest.json`` for a built World."""
    city = world.resources[City]
    slots = world.resources[GuidanceSlots]
    inputs = {str(Path(resolved.path).resolve()): sha256_file(resolved.path)}
    city_path = getattr(resolved.scenario.city, "path", None)
    if city_path:
        p = (resolved.base_dir / city_path).resolve()
        if p.exists():
            inputs[str(p)] = sha256_file(p)
    versions = {}
    for dist in (
        "airspace",
        "numpy",
        "numba",
        "pyarrow",
        "pydantic",
        "trimesh",
        "embreex",
        "python-fcl",
        "rtree",
        "shapely",
        "pyyaml",
        "typer",
    ):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    return {
        "airspace_version": __version__,
        "config": json.loads(resolved.to_json()),
        "config_sha256": resolved.sha256,
        "seed": resolved.scenario.run.seed,
        "seed_sequence": {
            "entropy": resolved.scenario.run.seed,
            "streams": "SeedSequence(seed, spawn_key=crc32(names))",
        },
        "scenario_file": str(resolved.path),
        "input_sha256": inputs,
        "city": {
            "backend": getattr(city, "backend", None),
            "content_sha256": getattr(city, "content_hash", None),
            "buildings": getattr(city, "building_count", None),
            # the world's box [[x, y, z] low, high] in the city frame [m]
            "bounds_m": np.asarray(city.bounds).tolist() if hasattr(city, "bounds") else None,
        },
        "plugins": {p.label: p.dist for p in slots.plugins},
        "versions": versions,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "argv": argv if argv is not None else sys.argv,
        "git_commit": git_commit(),
        "git_diff_sha256": git_diff_sha(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
