"""Flight times with unfinished flights censored: Kaplan-Meier and the restricted mean (numpy).

A flight that has not arrived when the run ends (or that ended otherwise, by a collision) is
*censored*: its time to arrival is known only to exceed its elapsed flight time. Dropping such
flights makes a law that stops its traffic look fast; counting them as arrived makes it look
slow by an unknown amount. The Kaplan-Meier estimator uses each censored flight for as long as
it was observed.

``S(t)`` is the probability that a flight has not arrived by ``t`` after its departure::

    S(t) = prod over event times t_j <= t of (1 - d_j / n_j)

with ``d_j`` arrivals at ``t_j`` and ``n_j`` flights still at risk (time >= ``t_j``; a flight
censored at ``t_j`` is at risk at ``t_j``). The median is the first time with ``S(t) <= 0.5``
(undefined, NaN, when fewer than half arrived by the last observation); the restricted mean to
``tau`` is ``integral_0^tau S(t) dt``, the mean of ``min(T, tau)``, defined whatever the
censoring. Without censoring and ``tau`` at or beyond the largest time, it is the sample mean.
"""

from __future__ import annotations

import numpy as np


def kaplan_meier(time: np.ndarray, event: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct event times and the survival just after each: ``(t_j, S(t_j))``.

    Parameters
    ----------
    time : (n,) float
        Observed times (to the event, or to censoring) [s].
    event : (n,) bool
        True where the event (arrival) was observed, False where censored.
    """
    t = np.asarray(time, float)
    d = np.asarray(event, bool)
    if t.size == 0:
        return np.zeros(0), np.zeros(0)
    tj, inv = np.unique(t, return_inverse=True)
    deaths = np.bincount(inv, weights=d.astype(float), minlength=tj.size)
    leaving = np.bincount(inv, minlength=tj.size)
    at_risk = t.size - np.concatenate([[0], np.cumsum(leaving)[:-1]])
    keep = deaths > 0
    s = np.cumprod(1.0 - deaths[keep] / at_risk[keep])
    return tj[keep], s


def km_median(time: np.ndarray, event: np.ndarray) -> float:
    """First time at which the Kaplan-Meier survival falls to 0.5 or below (NaN if never)."""
    tj, s = kaplan_meier(time, event)
    hit = np.flatnonzero(s <= 0.5)
    return float(tj[hit[0]]) if hit.size else float("nan")


def restricted_mean(time: np.ndarray, event: np.ndarray, tau: float) -> float:
    """Restricted mean ``integral_0^tau S(t) dt`` of the Kaplan-Meier curve (NaN without data).

    Beyond the last observation the curve is held at its last value.
    """
    t = np.asarray(time, float)
    if t.size == 0:
        return float("nan")
    tj, s = kaplan_meier(t, event)
    edges = np.concatenate([[0.0], np.minimum(tj, tau), [tau]])
    level = np.concatenate([[1.0], s])
    return float(np.sum(level * np.diff(edges).clip(min=0.0)))
