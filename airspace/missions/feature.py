"""The Doctor-heli (HEMS) missions feature: on when the scenario has a ``missions:`` section.

It adds the ``missions.*`` columns, the :class:`~airspace.missions.controller.MissionState`
resource (dispatches drawn at build time), its flight phases, three systems
(``dispatch_missions`` in SPAWN after ``spawn_flights``, ``approach_and_park`` in DECIDE after
``run_guidance``, ``mission_step`` in INTEGRATE after ``update_phase``), and, for a complete
run, ``missions.parquet``, ``missions_summary.json`` and the summary's ``missions`` entry.
"""

from __future__ import annotations

from airspace.city.city import City
from airspace.missions import controller, results
from airspace.missions.spec import MissionsSpec
from airspace.systems.resources import PhaseNames, TypeTable


class Missions:
    """Doctor-heli missions and loop traffic (``missions:``)."""

    name = "missions"
    section = "missions"
    spec = MissionsSpec

    def build(self, b) -> None:
        spec: MissionsSpec = b.spec(self.section)
        res = b.resources
        b.insert(controller.setup(spec, b.scenario, res[City], res[TypeTable], res[PhaseNames],
                                  b.resolved))  # fmt: skip
        cols = dict(controller.COLUMNS)
        if spec.approach is not None:  # legs with a low part (missions.approach)
            cols.update(controller.LOW_COLUMNS)
        b.add_columns("missions", cols)
        for fn in (controller.dispatch_missions, controller.approach_and_park,
                   controller.mission_step):  # fmt: skip
            b.add_system(fn)
        b.hooks.outputs.append(results.write_results)
        b.hooks.summaries["missions"] = results.summary
