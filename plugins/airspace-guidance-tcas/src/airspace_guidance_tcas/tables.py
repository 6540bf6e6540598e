"""TCAS II v7.1 sensitivity levels and alarm thresholds, in SI.

Source: FAA, *Introduction to TCAS II Version 7.1* (2011), as encoded in NASA DAIDALUS
``TCASTable.java`` and ``PVS/TCASII/TCAS_tables.pvs`` (DAIDALUS v2.0.4).
Row ``i`` is sensitivity level ``i + 2``; SL2 (below 1000 ft AGL) issues TAs only, so its RA columns
are NaN. The bounds follow DAIDALUS's ``alt <= upper`` convention.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airspace.guidance import FT, NM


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


#: The urban sensitivity level (this plugin's own, not a TCAS II level), SI. One level at every
#: altitude, chosen against the cruise-layer structure of urban traffic (layers 75 m apart by
#: direction of flight, ``routes.layer_step_m``) and the NMAC cylinder (152.4 m, 30.48 m):
#:
#: * RA ZTHR 60 m < 75 m: level traffic in adjacent layers (75 m apart, less 15 m of
#:   altitude-keeping error) never meets the vertical test; only aircraft converging on the same
#:   level (time to co-altitude within tau) or sharing it do. SL3's 600 ft (183 m) takes in two
#:   layers on either side.
#: * ALIM 40 m: the vertical separation an RA aims for at CPA, 1.3 x the NMAC height (30.48 m),
#:   and short of the next layer: an aircraft that climbs or descends ALIM from its layer stays
#:   35 m from the one beyond (SL3's 300 ft = 91 m pushes it past the next layer).
#: * RA tau 15 s (as SL3): the standard response (5 s delay, 0.25 g, 1500 ft/min, and the
#:   helicopter's 2 m/s^2 vertical acceleration) reaches 40 m in about 12 s alone, 9 s when both
#:   aircraft manoeuvre; TA tau 20 s (as SL2).
#: * RA DMOD and HMD 200 m (SL3: 370 m): 1.3 x the NMAC radius, so slow closures and near
#:   misses inside it alarm, and traffic passing 200 m or more apart on parallel or crossing
#:   tracks (the street-grid spacing) does not. TA DMOD 300 m, TA ZTHR 100 m.
URBAN = {
    "ta_tau_s": 20.0,
    "ra_tau_s": 15.0,
    "ta_dmod_m": 300.0,
    "ra_dmod_m": 200.0,
    "ta_zthr_m": 100.0,
    "ra_zthr_m": 60.0,
    "alim_m": 40.0,
    "hmd_m": 200.0,
}


def sensitivity_index(alt_m: np.ndarray) -> np.ndarray:
    """Row of :data:`SL_TABLE` (0 = SL2) for own altitudes ``alt_m`` (m,) [m]."""
    return np.searchsorted(SL_TABLE.upper_m, np.asarray(alt_m, dtype=np.float64), side="left")


def thresholds(
    alt_m: np.ndarray, *, ra_below_1000ft_agl: bool, sensitivity: str = "standard"
) -> dict[str, np.ndarray]:
    """TA and RA thresholds for own altitudes ``alt_m`` (m,) [m].

    Returns a dict of (m,) arrays: ``sl`` (2..8; 0 for the urban level), ``ta_tau_s``,
    ``ta_dmod_m``, ``ta_zthr_m``, ``ra_enabled`` (bool), ``ra_tau_s``, ``ra_dmod_m``,
    ``ra_zthr_m``, ``alim_m``, ``hmd_m``. ``sensitivity="urban"``: :data:`URBAN` everywhere.
    ``"standard"``: the TCAS II level of the altitude; with ``ra_below_1000ft_agl`` the RA
    columns of SL2 are those of SL3 (the deviation for helicopters); without it they are NaN and
    ``ra_enabled`` is False there.
    """
    if sensitivity == "urban":
        shape = np.shape(alt_m)
        out = {k: np.full(shape, v) for k, v in URBAN.items()}
        return {"sl": np.zeros(shape, np.int64), "ra_enabled": np.ones(shape, bool), **out}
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
