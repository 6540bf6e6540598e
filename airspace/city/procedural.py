"""Seeded procedural street-grid city, built as arrays (no Python loop over buildings).

A regular grid of square lots of side ``block_m`` separated by streets of ``street_m``; each
lot is built with probability ``built_fraction`` and gets one axis-aligned box that fits inside
the lot, so buildings never overlap. Hospitals are larger boxes; ordinary buildings that would
touch a hospital are removed. Same spec, same seed: same city, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from airspace.city.config import ProceduralCity
from airspace.errors import ConfigError

__all__ = ["BoxArrays", "generate_procedural"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class BoxArrays:
    """Parameters of b extruded boxes."""

    center: F64  # (b, 2) footprint centres [m]
    size: F64  # (b, 2) side lengths [m]
    yaw_rad: F64  # (b,) rotation from east towards north [rad]
    base: F64  # (b,) bottom height [m]
    top: F64  # (b,) roof height [m]
    names: tuple[str, ...]  # b names, "" for anonymous buildings
    helipads: F64  # (h, 3) rooftop helipads [m]
    helipad_names: tuple[str, ...]  # h names


def _heights(spec: ProceduralCity, rng: np.random.Generator, center: F64) -> F64:
    hd = spec.height
    n = len(center)
    if hd.distribution == "uniform":
        h = rng.uniform(hd.min_m, hd.max_m, n)
    else:
        h = np.exp(rng.normal(np.log(hd.median_m), hd.sigma, n))
    if hd.centre_weight > 0.0:
        r_max = 0.5 * float(np.hypot(*spec.extent_m))
        r = np.hypot(center[:, 0], center[:, 1]) / r_max
        h = hd.min_m + (h - hd.min_m) * (1.0 - hd.centre_weight * r)
    return np.clip(h, hd.min_m, hd.max_m)


def generate_procedural(spec: ProceduralCity) -> BoxArrays:
    """Generate the boxes of a procedural city.

    Parameters
    ----------
    spec : ProceduralCity
        Validated spec; ``spec.seed`` fixes the result.

    Returns
    -------
    BoxArrays
        Ordinary buildings first (in lot order), then the hospitals in spec order.
    """
    rng = np.random.default_rng(spec.seed)
    ex, ey = spec.extent_m
    pitch = spec.block_m + spec.street_m
    nx, ny = int(ex // pitch), int(ey // pitch)
    gx = (np.arange(nx) + 0.5) * pitch - 0.5 * nx * pitch
    gy = (np.arange(ny) + 0.5) * pitch - 0.5 * ny * pitch
    lots = np.stack(np.meshgrid(gx, gy, indexing="xy"), axis=-1).reshape(-1, 2)
    # Draw everything for every lot, then select: the stream does not depend on the selection.
    built = rng.random(len(lots)) < spec.built_fraction
    side_max = min(spec.footprint.max_m, spec.block_m)
    side_min = min(spec.footprint.min_m, side_max)
    size = rng.uniform(side_min, side_max, (len(lots), 2))
    slack = 0.5 * (spec.block_m - size)
    center = lots + slack * rng.uniform(-1.0, 1.0, (len(lots), 2))
    top = _heights(spec, rng, lots)
    center, size, top = center[built], size[built], top[built]

    hosp = spec.hospitals
    n_auto = sum(h.center_m is None for h in hosp)
    ring_r = 0.3 * min(ex, ey)
    h_center = np.zeros((len(hosp), 2))
    k = 0
    for i, h in enumerate(hosp):  # a handful of hospitals, not buildings
        if h.center_m is None:
            ang = 0.5 * np.pi + 2.0 * np.pi * k / max(n_auto, 1)
            h_center[i] = ring_r * np.cos(ang), ring_r * np.sin(ang)
            k += 1
        else:
            h_center[i] = h.center_m
    h_size = np.array([h.size_m for h in hosp], dtype=np.float64).reshape(-1, 2)
    h_top = np.array([h.height_m for h in hosp], dtype=np.float64)
    if len(hosp) > 1:
        lo, hi = h_center - 0.5 * h_size, h_center + 0.5 * h_size
        ov = np.all((lo[:, None] < hi[None, :]) & (lo[None, :] < hi[:, None]), axis=-1)
        np.fill_diagonal(ov, False)
        if ov.any():
            i, j = np.argwhere(ov)[0]
            raise ConfigError(
                f"city.hospitals: {hosp[i].name!r} and {hosp[j].name!r} overlap; move one"
            )
    # Clear ordinary buildings within half a street of any hospital.
    if len(hosp):
        pad = 0.5 * spec.street_m
        lo = h_center - 0.5 * h_size - pad
        hi = h_center + 0.5 * h_size + pad
        blo, bhi = center - 0.5 * size, center + 0.5 * size
        hit = np.all((blo[:, None] < hi[None]) & (lo[None] < bhi[:, None]), axis=-1).any(1)
        center, size, top = center[~hit], size[~hit], top[~hit]

    n_b = len(center)
    pads = np.array(
        [[*h_center[i], h_top[i]] for i, h in enumerate(hosp) if h.helipad], dtype=np.float64
    ).reshape(-1, 3)
    return BoxArrays(
        center=np.concatenate([center, h_center]),
        size=np.concatenate([size, h_size]),
        yaw_rad=np.zeros(n_b + len(hosp)),
        base=np.zeros(n_b + len(hosp)) + spec.ground_z_m,
        top=np.concatenate([top, h_top]) + spec.ground_z_m,
        names=("",) * n_b + tuple(h.name for h in hosp),
        helipads=pads + np.array([0.0, 0.0, spec.ground_z_m]),
        helipad_names=tuple(f"{h.name} helipad" for h in hosp if h.helipad),
    )
