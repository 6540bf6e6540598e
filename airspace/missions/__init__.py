"""Urban Doctor-heli (HEMS) missions and loop traffic, driven by a scenario's ``missions:``.

One feature (:class:`airspace.missions.feature.Missions`), wired like any other: see
:mod:`airspace.missions.spec` for its section, :mod:`airspace.missions.controller` for the
phases and systems, :mod:`airspace.missions.results` for the metrics.
"""

from __future__ import annotations

from airspace.missions.spec import MissionsSpec

__all__ = ["MissionsSpec"]
