"""The guidance-plugin SDK: everything a plugin needs, from one import.

A plugin (see :mod:`airspace.guidance.protocol` for the contract) imports only from here::

    from airspace.guidance import Col, GuidanceBatch, GuidanceOutput, PluginContext, col

* the contract: :data:`API_VERSION`, :class:`GuidanceBatch`, :class:`GuidanceOutput`,
  :class:`Tracks`, :class:`PluginContext`, :class:`SeparationContext` (the scenario's
  separation, ``ctx.separation``), :data:`MODE_KINDS`, the track source bits
  :data:`SOURCE_VISUAL` and :data:`SOURCE_COOPERATIVE`;
* per-agent state declarations: :class:`Col` and :func:`col` (``state_columns``);
* the pairwise kernels plugins share with the engine: :func:`conflicts_for_pairs`,
  :func:`cpa`, :func:`in_cylinder` (imported on first use: they load numba);
* unit constants (:data:`FT`, :data:`NM`, :data:`KT`, :data:`FPM`, :data:`G0`: multiply to
  get SI);
* in-process registration (:func:`register`, :func:`unregister`) and lookup (:func:`load`,
  :func:`available`);
* the core's own law ``none`` (:class:`NoGuidance`).

Test helpers (synthetic batches, the conformance suite, the encounter bench on the real engine)
are in :mod:`airspace.testing`.
"""

from __future__ import annotations

from airspace.ecs.column import Col, col
from airspace.guidance.builtin import NoGuidance, NoParams
from airspace.guidance.protocol import (
    API_VERSION,
    MODE_KINDS,
    SOURCE_COOPERATIVE,
    SOURCE_VISUAL,
    Guidance,
    GuidanceBatch,
    GuidanceClass,
    GuidanceOutput,
    PluginContext,
    SeparationContext,
    Tracks,
)
from airspace.guidance.registry import available, load, register, unregister
from airspace.units import FPM, FT, G0, KT, NM

__all__ = [
    "API_VERSION",
    "FPM",
    "FT",
    "G0",
    "KT",
    "MODE_KINDS",
    "NM",
    "SOURCE_COOPERATIVE",
    "SOURCE_VISUAL",
    "Col",
    "Guidance",
    "GuidanceBatch",
    "GuidanceClass",
    "GuidanceOutput",
    "NoGuidance",
    "NoParams",
    "PluginContext",
    "SeparationContext",
    "Tracks",
    "available",
    "col",
    "conflicts_for_pairs",
    "cpa",
    "in_cylinder",
    "load",
    "register",
    "unregister",
]

_KERNELS = ("conflicts_for_pairs", "cpa", "in_cylinder")


def __getattr__(name: str):
    # Lazy: importing the SDK (e.g. to list plugins) must not load numba.
    if name in _KERNELS:
        from airspace.kernels import api

        return getattr(api, name)
    raise AttributeError(f"module 'airspace.guidance' has no attribute {name!r}")
