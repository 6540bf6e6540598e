"""SI conversion constants. Multiply to get SI: ``500 * FT`` is metres."""

from __future__ import annotations

FT = 0.3048  # m
NM = 1852.0  # m
KT = NM / 3600.0  # m/s
FPM = FT / 60.0  # m/s
G0 = 9.80665  # m/s^2
KMH = 1000.0 / 3600.0  # m/s
