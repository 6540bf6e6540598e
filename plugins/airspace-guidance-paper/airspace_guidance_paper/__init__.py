"""Guidance plugins of Higuchi, Ueno & Iwama (2011) for airspace.

Entry points (group ``airspace.guidance``): ``iafb``, ``avoidance``, ``none`` (the core's own
``airspace.guidance.NoGuidance``, which the registry provides itself). The law
functions live in :mod:`.information`, :mod:`.avoidance` and :mod:`.iafb`; :mod:`.reference`
is a standalone simulator of the paper's scenario that drives the plugin classes.
"""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["AvoidanceGuidance", "IafbGuidance", "NoGuidance", "__version__"]


def __getattr__(name: str):
    # Lazy, so that listing the entry points or importing a law module stays cheap.
    if name in ("AvoidanceGuidance", "IafbGuidance", "NoGuidance"):
        from . import plugins

        return getattr(plugins, name)
    raise AttributeError(f"module 'airspace_guidance_paper' has no attribute {name!r}")
