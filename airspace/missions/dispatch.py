"""Dispatch demand: Poisson dispatch times and incident sites, drawn once per run.

Both are pure functions of their RNG streams (``rng_stream(seed, "missions", ...)``), so a seed
fixes every dispatch whatever the traffic and the guidance plugins do: runs that differ only by
plugin or background density see the same missions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from airspace.errors import ConfigError
from airspace.missions.spec import Incidents

F64 = NDArray[np.float64]


def poisson_times(rng: np.random.Generator, rate_per_h: float, t_end_s: float) -> F64:
    """Arrival times of a homogeneous Poisson process on ``[0, t_end_s)``, sorted [s].

    Drawn as a Poisson count ``N ~ Poisson(rate * t_end)`` and ``N`` sorted uniform times (the
    order statistics of a Poisson process given its count): one call, no loop.
    """
    lam = rate_per_h / 3600.0 * t_end_s
    n = int(rng.poisson(lam)) if lam > 0 else 0
    return np.sort(rng.uniform(0.0, t_end_s, n))


def site_pool(city, spec: Incidents, rng: np.random.Generator) -> tuple[F64, F64]:
    """Candidate landing sites and their sampling probabilities.

    Returns
    -------
    pts : (P, 2) float64
        Free ground points at least ``margin_m`` from any building and ``edge_margin_m`` inside
        the world extent [m].
    p : (P,) float64
        Probabilities (sum 1): equal for ``uniform``; the density layer at each point for
        ``density`` (the pool is uniform over the free ground, so weighting by the density
        samples sites from it).
    """
    lo = city.bounds[0, :2] + spec.edge_margin_m
    hi = city.bounds[1, :2] - spec.edge_margin_m
    if np.any(hi <= lo):
        raise ConfigError("missions.incidents.edge_margin_m: leaves no room inside the world")
    pts = city.sample_free_points(rng, 2 * spec.candidates, margin_m=spec.margin_m)
    pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)][: spec.candidates]
    if len(pts) == 0:
        raise ConfigError("missions.incidents: no free landing site; lower margin_m")
    if spec.distribution == "uniform":
        w = np.ones(len(pts))
    else:
        area = float(np.prod(hi - lo))
        w = np.full(len(pts), spec.uniform_weight / area)
        for h in spec.hotspots:  # loops over layer components, not points
            d2 = ((pts - np.asarray(h.center_m)) ** 2).sum(axis=1)
            w += h.weight * np.exp(-0.5 * d2 / h.sigma_m**2) / (2 * np.pi * h.sigma_m**2)
        if not np.isfinite(w).all() or w.sum() <= 0:
            raise ConfigError("missions.incidents: the density layer is zero on every site")
    return pts, w / w.sum()


def draw_sites(rng: np.random.Generator, pts: F64, p: F64, n: int) -> F64:
    """``n`` incident sites drawn (with replacement) from the pool [m]."""
    if n == 0:
        return np.zeros((0, 2))
    return pts[rng.choice(len(pts), size=n, p=p)]
