"""Modified Voltage Potential guidance plugin ``mvp``; see :mod:`airspace_guidance_mvp.plugin`."""

from __future__ import annotations

from airspace_guidance_mvp.plugin import Mvp, mvp_velocity_change

__all__ = ["Mvp", "mvp_velocity_change"]
__version__ = "0.1.0"
