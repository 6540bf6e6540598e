"""Urban Doctor-heli (HEMS) missions and loop traffic, driven by a scenario's ``missions:``.

The runner calls, when ``resolved.missions`` is set:

* :func:`systems` -> the ``@system`` functions added to the schedule: ``dispatch_missions``
  (SPAWN, after ``spawn_flights``), ``approach_and_park`` (DECIDE, after ``run_guidance``) and
  ``mission_step`` (INTEGRATE, after ``update_phase``);
* :func:`setup` once the World is built (adds the ``missions.*`` columns, the phase names and
  draws the dispatches into ``sim.missions``);
* :func:`write_results` at the end of a complete run (``missions.parquet``,
  ``missions_summary.json``), and :func:`summary` (the run summary's ``missions``).

See :mod:`airspace.missions.spec` for the schema, :mod:`airspace.missions.controller` for the
phases, :mod:`airspace.missions.results` for the metrics.
"""

from __future__ import annotations

from airspace.missions.spec import MissionsSpec

__all__ = ["MissionsSpec", "setup", "summary", "systems", "write_results"]


def systems(resolved) -> list:
    """The mission systems to schedule (the same three for every scenario with missions)."""
    from airspace.missions.controller import approach_and_park, dispatch_missions, mission_step

    return [dispatch_missions, approach_and_park, mission_step]


def setup(world, sim) -> None:
    """Once after the World is built; see :func:`airspace.missions.controller.setup`."""
    from airspace.missions.controller import setup as _setup

    _setup(world, sim)


def write_results(out_dir, sim, world) -> None:
    """Mission tables of a complete run."""
    from airspace.missions.results import write_results as _write

    _write(out_dir, sim, world)


def summary(sim, world) -> dict:
    """Mission metrics for the run summary."""
    from airspace.missions.results import summary as _summary

    return _summary(sim, world)
