"""Counter-based random numbers: the same key gives the same numbers in every run.

Routes of flight ``k`` of demand slot ``s`` are drawn from ``uniforms(seed, fleet, s, k, n)``
(random and street routes alike), so every guidance plugin flies the same routes.
"""

from __future__ import annotations

import zlib

import numpy as np

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """Counter-based hash (SplitMix64 finaliser) of uint64 arrays; wraps modulo 2**64."""
    with np.errstate(over="ignore"):
        z = (np.asarray(x, np.uint64) + np.uint64(0x9E3779B97F4A7C15)) & _M64
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
        return z ^ (z >> np.uint64(31))


def uniforms(seed: int, fleet: str, slot: np.ndarray, k: np.ndarray, n: int) -> np.ndarray:
    """(len(slot), n) uniforms in [0, 1) keyed by (seed, fleet, slot, k, column)."""
    base = splitmix64(np.uint64(seed & 0xFFFFFFFFFFFFFFFF) ^ np.uint64(zlib.crc32(fleet.encode())))
    with np.errstate(over="ignore"):
        h = splitmix64(base ^ (np.asarray(slot, np.uint64) * np.uint64(0x100000001B3)))
        h = splitmix64(h ^ np.asarray(k, np.uint64))
        cols = splitmix64(h[:, None] ^ (np.arange(n, dtype=np.uint64)[None, :] + np.uint64(1)))
    return (cols >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))
