"""Risk-function collision avoidance (paper Eqs. 16-25) for several intruders per agent.

Per track (one CSR entry of ``Tracks``), in the owner's body frame:

* CPA (Eqs. 16, 17, 23): ``TCPA = -(r . w) / |w|^2``, ``(x_C, y_C) = r + w TCPA``;
* risk (Eq. 18): ``phi(RCPA)`` with ``phi(0) = 1``, ``phi(R0) = 1/2`` (form: D3);
* required risk rate (Eqs. 19, 20, receding ``phi0 = phi``): ``dphi/dt <= d = -phi ln(2 phi)/TCPA``;
* risk rate model (Eqs. 21, 24, 25): ``dphi/dt = c . a``, ``c = -phi'(RCPA) TCPA (x_C, y_C)/RCPA``.

One intruder: Eq. 22, the minimum-norm input with ``c . a = d``. For the exponential risk this
is ``a = -(R0 - RCPA) / TCPA^2 * (x_C, y_C) / RCPA``.

**Several intruders (the generalisation used here).** Each active track asks ``c_i . a <= d_i``
(its risk falls at least as fast as Eq. 19 requires; with one track the minimum-norm point of
that half-plane is Eq. 22, since ``d < 0``). The command is the *minimum-norm input meeting all
active constraints*: in 2-D it is either the projection of the origin on one constraint line
that satisfies the others, or the intersection of two constraint lines that satisfies the
others; all candidates are enumerated per owner, vectorised over CSR pairs. If the half-planes
do not intersect (intruders on opposite sides asking for opposite inputs), the track of highest
risk (ties: smallest TCPA, then entry order) is served alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from . import _kernels

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

RiskForm = Literal["exponential", "gaussian", "cauchy"]

_LN2 = np.log(2.0)
#: Below this RCPA [m] the CPA direction is undefined (exact collision course) and is replaced
#: by the perpendicular to the relative velocity that makes the agent turn right.
_RCPA_EPS_M = 1e-6


@dataclass(frozen=True, slots=True)
class CpaGeometry:
    """Closest point of approach of each track, body frame of its owner."""

    tcpa: F64  # (c,) time to CPA [s]; 0 where there is no relative motion
    rcpa: F64  # (c,) range at CPA [m]
    unit_c: F64  # (c, 2) unit vector towards the intruder's position at CPA, body axes


def cpa(rel_pos_b: F64, rel_vel_b: F64) -> CpaGeometry:
    """Eqs. 16, 17, 23 for straight-line relative motion: :func:`cpa_reference`, compiled
    (:func:`airspace_guidance_paper._kernels.cpa`, bit for bit the same)."""
    f = np.ascontiguousarray
    return CpaGeometry(*_kernels.cpa(f(rel_pos_b, np.float64), f(rel_vel_b, np.float64),
                                     _RCPA_EPS_M))  # fmt: skip


def cpa_reference(rel_pos_b: F64, rel_vel_b: F64) -> CpaGeometry:
    """Eqs. 16, 17, 23 for straight-line relative motion.

    Parameters
    ----------
    rel_pos_b : (c, 2) float64
        Intruder minus owner position, owner's body axes [m].
    rel_vel_b : (c, 2) float64
        Intruder minus owner velocity, owner's body axes [m/s] (A-6).

    Returns
    -------
    CpaGeometry
    """
    w2 = (rel_vel_b**2).sum(1)
    moving = w2 > 1e-18
    tcpa = np.where(moving, -(rel_pos_b * rel_vel_b).sum(1) / np.where(moving, w2, 1.0), 0.0)
    c_vec = rel_pos_b + rel_vel_b * tcpa[:, None]
    rcpa = np.linalg.norm(c_vec, axis=1)
    # On an exact collision course the CPA direction is undefined: take the normal to the
    # relative velocity with positive y_B (intruder passing "left"), so that accelerating away
    # from it is a right turn, the usual right-of-way convention.
    w = np.sqrt(w2)
    n = np.stack([rel_vel_b[:, 1], -rel_vel_b[:, 0]], 1) / np.maximum(w, 1e-18)[:, None]
    n = np.where((n[:, 1] < 0.0)[:, None], -n, n)
    n = np.where(moving[:, None], n, np.array([0.0, 1.0]))
    degenerate = rcpa < _RCPA_EPS_M
    unit = np.where(degenerate[:, None], n, c_vec / np.maximum(rcpa, _RCPA_EPS_M)[:, None])
    return CpaGeometry(tcpa, rcpa, unit)


def risk(rcpa: F64, r0_m: float, form: RiskForm = "exponential") -> tuple[F64, F64]:
    """Risk function phi(RCPA) (Eq. 18) and its slope dphi/dRCPA.

    Parameters
    ----------
    rcpa : (c,) float64
        Range at CPA [m].
    r0_m : float
        Safety range R0, where phi = 1/2 [m].
    form : {"exponential", "gaussian", "cauchy"}
        ``2^(-r/R0)``, ``2^(-(r/R0)^2)`` or ``1 / (1 + (r/R0)^2)``.

    Returns
    -------
    phi : (c,) float64
        Risk in (0, 1].
    dphi : (c,) float64
        dphi/dRCPA [1/m], negative.
    """
    x = rcpa / r0_m
    if form == "exponential":
        phi = np.exp(-_LN2 * x)
        return phi, -_LN2 / r0_m * phi
    if form == "gaussian":
        phi = np.exp(-_LN2 * x**2)
        return phi, -2.0 * _LN2 * x / r0_m * phi
    if form == "cauchy":
        phi = 1.0 / (1.0 + x**2)
        return phi, -2.0 * x / r0_m * phi**2
    raise ValueError(f"unknown risk form {form!r}; use exponential, gaussian or cauchy")


@dataclass(frozen=True, slots=True)
class RiskConstraints:
    """Per-track risk, CPA and the constraint ``c . a <= d`` of Eqs. 19-25."""

    phi: F64  # (c,) risk
    tcpa: F64  # (c,) [s]
    rcpa: F64  # (c,) [m]
    c: F64  # (c, 2) dphi/dt per unit body input [s/m]
    d: F64  # (c,) required risk rate [1/s]; meaningful where phi > 1/2 and TCPA > 0


def risk_constraints(
    rel_pos_b: F64, rel_vel_b: F64, r0_m: float, form: RiskForm = "exponential"
) -> RiskConstraints:
    """CPA, risk and the linear risk-rate constraint of every track (Eqs. 16-25).

    Parameters
    ----------
    rel_pos_b, rel_vel_b : (c, 2) float64
        Relative position [m] and velocity [m/s] in the owner's body axes.
    r0_m : float
        Safety range R0 [m].
    form : str
        Risk function form, see :func:`risk`.

    Returns
    -------
    RiskConstraints
    """
    g = cpa(rel_pos_b, rel_vel_b)
    phi, dphi = risk(g.rcpa, r0_m, form)
    c = (-dphi * g.tcpa)[:, None] * g.unit_c  # Eq. 25 (c0 = 0)
    t_safe = np.where(g.tcpa > 0.0, g.tcpa, 1.0)
    d = np.where(g.tcpa > 0.0, -phi * np.log(np.maximum(2.0 * phi, 1e-300)) / t_safe, 0.0)
    return RiskConstraints(phi, g.tcpa, g.rcpa, c, d)


def single_command(c: F64, d: F64) -> F64:
    """Eq. 22: minimum-norm ``a`` with ``c . a = d``; (k, 2), (k,) -> (k, 2) [m/s^2]."""
    cc = (c**2).sum(1)
    return (d / np.where(cc > 0.0, cc, 1.0))[:, None] * c * (cc > 0.0)[:, None]


def _groups(owner: I64) -> tuple[I64, I64]:
    """Start and end (exclusive) of each entry's owner group; ``owner`` sorted, (k,) each."""
    k = owner.size
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]]) if k else np.zeros(0, np.int64)
    sizes = np.diff(np.r_[starts, k])
    start = np.repeat(starts, sizes)
    return start, start + np.repeat(sizes, sizes)


def _ranges(first: I64, count: I64) -> tuple[I64, I64]:
    """Flattened ``first[i] + arange(count[i])`` and the index i of each element."""
    total = int(count.sum())
    src = np.repeat(np.arange(first.size), count)
    off = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    return first[src] + off, src


def min_norm_command(
    owner: I64, c: F64, d: F64, phi: F64, tcpa: F64, m: int, a0: F64 | None = None
) -> tuple[F64, NDArray[np.bool_]]:
    """Minimum-norm input meeting ``c_i . a <= d_i`` for all active tracks of each owner.

    Compiled (:func:`airspace_guidance_paper._kernels.min_norm_command`); arguments, results
    and every bit of them as :func:`min_norm_command_reference`, the numpy formulation.
    """
    f = np.ascontiguousarray
    ref = np.zeros((0, 2)) if a0 is None else f(a0, np.float64)
    return _kernels.min_norm_command(f(owner, np.int64), f(c, np.float64), f(d, np.float64),
                                     f(phi, np.float64), f(tcpa, np.float64), int(m), ref,
                                     a0 is not None)  # fmt: skip


def min_norm_command_reference(
    owner: I64, c: F64, d: F64, phi: F64, tcpa: F64, m: int, a0: F64 | None = None
) -> tuple[F64, NDArray[np.bool_]]:
    """Minimum-norm input meeting ``c_i . a <= d_i`` for all active tracks of each owner.

    With a reference input ``a0`` (one row per batch row) the result is instead the input
    *closest to* ``a0`` meeting the same constraints (the minimum-norm change ``a - a0``); it
    is ``a0`` itself where ``a0`` already meets them. ``a0 = None`` is Eq. 22 (reference 0).

    Parameters
    ----------
    owner : (k,) int64
        Batch row of each *active* track, sorted ascending (CSR order).
    c : (k, 2) float64
        Constraint normals [s/m].
    d : (k,) float64
        Constraint bounds [1/s], negative.
    phi, tcpa : (k,) float64
        Risk and TCPA [s], for the fallback order.
    m : int
        Batch size.
    a0 : (m, 2) float64, optional
        Reference input per batch row [m/s^2] (the progress-keeping variant: course keeping).

    Returns
    -------
    acc : (m, 2) float64
        Body-axis command [m/s^2]; 0 for rows without active tracks.
    has : (m,) bool
        Rows with at least one active track.
    """
    acc = np.zeros((m, 2))
    has = np.zeros(m, dtype=bool)
    k = owner.size
    if k == 0:
        return acc, has
    has[owner] = True
    _start, end = _groups(owner)
    idx = np.arange(k)
    if a0 is not None:  # shift to b = a - a0: c . b <= d - c . a0; the origin may be feasible
        d = d - (c * a0[owner]).sum(1)

    # Candidates: one per track (projection on its line) and one per pair (line intersection).
    cand = [single_command(c, d)]
    cand_owner = [owner]
    if a0 is not None:
        firsts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        cand.append(np.zeros((firsts.size, 2)))
        cand_owner.append(owner[firsts])
    j, i = _ranges(idx + 1, end - idx - 1)  # all pairs i < j of the same owner
    if i.size:
        det = c[i, 0] * c[j, 1] - c[i, 1] * c[j, 0]
        good = np.abs(det) > 1e-12 * np.linalg.norm(c[i], axis=1) * np.linalg.norm(c[j], axis=1)
        i, j, det = i[good], j[good], det[good]
        ax = (d[i] * c[j, 1] - d[j] * c[i, 1]) / det
        ay = (c[i, 0] * d[j] - c[j, 0] * d[i]) / det
        cand.append(np.stack([ax, ay], 1))
        cand_owner.append(owner[i])
    a = np.concatenate(cand)
    a_owner = np.concatenate(cand_owner)

    # Feasibility of each candidate against every active track of its owner.
    first = np.searchsorted(owner, a_owner, side="left")
    count = np.searchsorted(owner, a_owner, side="right") - first
    e, q = _ranges(first, count)
    slack = (c[e] * a[q]).sum(1) - d[e]
    tol = 1e-9 * (np.abs(d[e]) + 1e-12)
    bad = np.zeros(a.shape[0], dtype=bool)
    np.logical_or.at(bad, q, slack > tol)
    norm = np.where(bad, np.inf, (a**2).sum(1))
    order = np.lexsort((norm, a_owner))  # per owner, best candidate first
    best = order[np.r_[True, a_owner[order][1:] != a_owner[order][:-1]]]
    feasible = np.isfinite(norm[best])
    rows = a_owner[best]
    acc[rows[feasible]] = a[best[feasible]]

    if not feasible.all():  # no common input: serve the highest risk alone
        pick = np.lexsort((idx, tcpa, -phi, owner))
        top = pick[np.r_[True, owner[pick][1:] != owner[pick][:-1]]]
        lost = np.isin(owner[top], rows[~feasible])
        d_top = d[top[lost]] if a0 is None else np.minimum(d[top[lost]], 0.0)
        acc[owner[top[lost]]] = single_command(c[top[lost]], d_top)
    if a0 is not None:
        acc[has] += a0[has]
    return acc, has
