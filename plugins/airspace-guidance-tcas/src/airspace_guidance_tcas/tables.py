"""TCAS II v7.1 sensitivity levels and alarm thresholds, in SI.

Source: FAA, *Introduction to TCAS II Version 7.1* (2011), as encoded in NASA DAIDALUS
``TCASTable.java`` and ``PVS/TCASII/TCAS_tables.pvs`` (DAIDALUS v2.0.4).
Row ``i`` is sensitivity level ``i + 2``; SL2 (below 1000 ft AGL) issues TAs only, so its RA columns
are NaN. The bounds follow DAIDALUS's ``alt <= upper`` convention.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airspace.units import FT, NM


@dataclass(frozen=True, slots=True)
class SensitivityTable:
    """Thresholds per sensitivity level, each a (7,) array for SL2..SL8, SI units."""

    upper_m: np.ndarray  # own altitude upper bound of the level [m]
    ta_tau_s: np.ndarray
    ra_tau_s: np.ndarray
    ta_dmod_m: np.ndarray
    ra_dmod_m: np.ndarray
    ta_zthr_m: np.ndarray
    ra_zthr_m: np.ndarray
    alim_m: np.ndarray
    hmd_m: np.ndarray  # RA horizontal-miss-distance filter


_NAN = np.nan
SL_TABLE = SensitivityTable(
    upper_m=np.array([1000, 2350, 5000, 10000, 20000, 42000, np.inf]) * FT,
    ta_tau_s=np.array([20.0, 25, 30, 40, 45, 48, 48]),
    ra_tau_s=np.array([_NAN, 15, 20, 25, 30, 35, 35]),
    ta_dmod_m=np.array([0.30, 0.33, 0.48, 0.75, 1.00, 1.30, 1.30]) * NM,
    ra_dmod_m=np.array([_NAN, 0.20, 0.35, 0.55, 0.80, 1.10, 1.10]) * NM,
    ta_zthr_m=np.array([850.0, 850, 850, 850, 850, 850, 1200]) * FT,
    ra_zthr_m=np.array([_NAN, 600, 600, 600, 600, 700, 800]) * FT,
    alim_m=np.array([_NAN, 300, 300, 350, 400, 600, 700]) * FT,
    hmd_m=np.array([_NAN, 1215, 2126, 3342, 4861, 6683, 6683]) * FT,
)


def sensitivity_index(alt_m: np.ndarray) -> np.ndarray:
    """Row of :data:`SL_TABLE` (0 = SL2) for own altitudes ``alt_m`` (m,) [m]."""
    return np.searchsorted(SL_TABLE.upper_m, np.asarray(alt_m, dtype=np.float64), side="left")


def thresholds(alt_m: np.ndarray, *, ra_below_1000ft_agl: bool) -> dict[str, np.ndarray]:
    """TA and RA thresholds for own altitudes ``alt_m`` (m,) [m].

    Returns a dict of (m,) arrays: ``sl`` (2..8), ``ta_tau_s``, ``ta_dmod_m``, ``ta_zthr_m``,
    ``ra_enabled`` (bool), ``ra_tau_s``, ``ra_dmod_m``, ``ra_zthr_m``, ``alim_m``, ``hmd_m``. With
    ``ra_below_1000ft_agl`` the RA columns of SL2 are those of SL3 (the deviation for helicopters);
    without it they are NaN and ``ra_enabled`` is False there.
    """
    i = sensitivity_index(alt_m)
    t = SL_TABLE
    j = np.maximum(i, 1) if ra_below_1000ft_agl else i
    return {
        "sl": i + 2,
        "ta_tau_s": t.ta_tau_s[i],
        "ta_dmod_m": t.ta_dmod_m[i],
        "ta_zthr_m": t.ta_zthr_m[i],
        "ra_enabled": j >= 1,
        "ra_tau_s": t.ra_tau_s[j],
        "ra_dmod_m": t.ra_dmod_m[j],
        "ra_zthr_m": t.ra_zthr_m[j],
        "alim_m": t.alim_m[j],
        "hmd_m": t.hmd_m[j],
    }
