"""Feature sections of a scenario: top-level keys that an optional feature validates.

The core schema (:mod:`airspace.config.schema`) knows the core sections only. A feature with a
section of its own (the Doctor-heli missions: ``missions:``) names it here with the spec model
that validates it, as ``"module:Model"``. The model module must depend on pydantic and
``airspace.config`` only (it is imported when a scenario that has the section is loaded), so
the config layer never imports the engine. The feature's ``section`` and ``spec`` say the same
(a test checks it).
"""

from __future__ import annotations

import importlib

from pydantic import BaseModel

#: top-level key -> "module:Model" of its validated spec
FEATURE_SECTIONS: dict[str, str] = {
    "missions": "airspace.missions.spec:MissionsSpec",
    "wind": "airspace.wind.spec:WindSpec",
}


def spec_model(section: str) -> type[BaseModel]:
    """The spec model of a feature section."""
    module, _, name = FEATURE_SECTIONS[section].partition(":")
    return getattr(importlib.import_module(module), name)
