"""TCAS II v7.1-like guidance plugin ``tcas``; see :mod:`airspace_guidance_tcas.plugin`."""

from __future__ import annotations

from airspace_guidance_tcas.plugin import (
    INTENT_EQUIPPED,
    INTENT_RA_DOWN,
    INTENT_RA_UP,
    Tcas,
    decode_intent,
)
from airspace_guidance_tcas.tables import SL_TABLE, URBAN, thresholds

__all__ = [
    "INTENT_EQUIPPED",
    "INTENT_RA_DOWN",
    "INTENT_RA_UP",
    "SL_TABLE",
    "URBAN",
    "Tcas",
    "decode_intent",
    "thresholds",
]
__version__ = "0.1.0"
