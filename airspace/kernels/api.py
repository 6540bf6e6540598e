"""Public, validated entry points to the pairwise kernels: CPA, conflict detection, neighbours.

Conventions shared by every function here:

* Arrays are float64 in SI units in the city frame (x east, y north, z up): positions [m],
  velocities [m/s]. Inputs are copied to contiguous float64 only when needed.
* A pair is ownship ``o`` and intruder ``i``; separation is lost while the horizontal distance is
  below ``r_h_m`` **and** the vertical distance is below ``h_m`` (a cylinder of radius ``r_h_m``
  and half-height ``h_m`` around the ownship, as in BlueSky). States are extrapolated in straight
  lines.
* Results are symmetric: swapping own and intruder gives bitwise-identical values.
* Fixed-capacity kernel outputs that overflow are regrown here (at least 1.5x, or to the exact
  count the kernel reports); :class:`airspace.errors.CapacityError` is raised if they keep
  overflowing or would exceed ``max_pairs``.

Python code here is O(1) per call plus numpy on whole arrays; no loop runs over agents or pairs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from airspace.errors import CapacityError
from airspace.kernels import broadphase
from airspace.kernels import cpa as _cpa

__all__ = [
    "Conflicts",
    "Cpa",
    "PairConflicts",
    "conflicts_for_pairs",
    "cpa",
    "detect_conflicts",
    "in_cylinder",
    "nearest_within",
    "pairs_within",
]

_GROWTH = 1.5
_MAX_TRIES = 4
_MAX_PAIRS = 1 << 28  # 268 M pairs = 4.3 GB of int64 (i, j): beyond this, refuse
_EPS = np.finfo(np.float64).eps


class Cpa(NamedTuple):
    """Closest point of approach of k pairs, from :func:`cpa`. All fields are (k,) float64."""

    t_cpa_h_s: np.ndarray  # time of horizontal closest approach, >= 0 [s]
    d_cpa_h_m: np.ndarray  # horizontal distance at t_cpa_h_s [m]
    t_cpa_s: np.ndarray  # time of 3D closest approach, >= 0 [s]
    d_cpa_m: np.ndarray  # 3D distance at t_cpa_s [m]
    dz_cpa_m: np.ndarray  # vertical distance |dz| at t_cpa_h_s [m]


class Conflicts(NamedTuple):
    """Conflicting pairs from :func:`detect_conflicts`, sorted by ``(i, j)``; all (c,)."""

    i: np.ndarray  # int64 row of the first agent, i < j
    j: np.ndarray  # int64 row of the second agent
    t_in_s: np.ndarray  # start of loss of separation, 0 if already lost, <= lookahead [s]
    t_out_s: np.ndarray  # end of loss of separation, not clipped, may be inf [s]
    t_cpa_s: np.ndarray  # time of horizontal closest approach, >= 0, not clipped [s]
    d_cpa_h_m: np.ndarray  # horizontal distance at t_cpa_s [m]


class PairConflicts(NamedTuple):
    """Conflict test of k explicit pairs, from :func:`conflicts_for_pairs`; all (k,)."""

    conflict: np.ndarray  # bool: separation is lost within the look-ahead
    t_in_s: np.ndarray  # as in Conflicts; inf where conflict is False [s]
    t_out_s: np.ndarray  # as in Conflicts; -inf where conflict is False [s]
    t_cpa_s: np.ndarray  # time of horizontal closest approach, >= 0 [s]
    d_cpa_h_m: np.ndarray  # horizontal distance at t_cpa_s [m]


def _states(a: np.ndarray, name: str, k: int | None = None) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (k, 3), got {a.shape}")
    if k is not None and a.shape[0] != k:
        raise ValueError(f"{name} has {a.shape[0]} rows, expected {k} like the first argument")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _positive(x: float, name: str, *, allow_zero: bool = False) -> float:
    x = float(x)
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        need = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {need}, got {x}")
    return x


def _capacity(capacity: int | None, estimate: float, max_pairs: int) -> int:
    if capacity is None:
        capacity = int(min(estimate, max_pairs))
    return max(16, int(capacity))


def _grow(capacity: int, needed: int, max_pairs: int, what: str) -> int:
    new = max(int(capacity * _GROWTH) + 1, needed)
    if new > max_pairs:
        raise CapacityError(
            f"{what}: {needed} pairs exceed max_pairs={max_pairs}; pass a larger max_pairs or "
            "a smaller range"
        )
    return new


def _uniform_pairs(n: int, r: float, a: float, b: float) -> float:
    """Estimate the pairs closer than r among n points uniform in an a x b rectangle."""
    # Exact for a rectangle: P(|X - Y| < r) = (pi r^2 ab - 4/3 r^3 (a + b) + r^4 / 2) / (ab)^2.
    ab = a * b
    p = (math.pi * r * r * ab - 4.0 / 3.0 * r**3 * (a + b) + 0.5 * r**4) / (ab * ab)
    return 0.5 * n * (n - 1) * min(max(p, 0.0), 1.0)


def in_cylinder(
    dh_m: np.ndarray, dv_m: np.ndarray, radius_m: float, half_height_m: float
) -> np.ndarray:
    """The cylinder test of separation: which pairs are inside the cylinder.

    A pair is inside while its horizontal distance is below ``radius_m`` **and** its vertical
    distance below ``half_height_m`` (an open cylinder around the ownship: on the surface is
    outside). With the scenario's ``separation.horizontal_m`` / ``vertical_m`` it is a loss of
    separation, with ``nmac_horizontal_m`` / ``nmac_vertical_m`` an NMAC. This is the one
    definition the safety monitors, the encounter store and the conflict kernels share (the
    loss interval of :func:`detect_conflicts` is the set of times at which the straight-line
    geometry is inside).

    Parameters
    ----------
    dh_m, dv_m : (k,) float64
        Horizontal and vertical (absolute) distances of k pairs [m].
    radius_m, half_height_m : float
        The cylinder [m].

    Returns
    -------
    (k,) bool
    """
    return (np.asarray(dh_m) < radius_m) & (np.asarray(dv_m) < half_height_m)


def nearest_within(
    pos: np.ndarray, r_max_m: float, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest other aircraft (3-D distance) closer than ``r_max_m``, of every one.

    Wraps the grid kernel :func:`airspace.kernels.sensing.knn_within` with its one cell-size
    rule: about ``max(1, 0.35 sqrt(k))`` times the mean spacing of the points over their
    horizontal span (so a cell holds a few of the k wanted), at least 1/2048 of the span and at
    most ``r_max_m``. The cell only changes the speed, never the result.

    Parameters
    ----------
    pos : (n, 3) float64
        Positions [m] (contiguous float64; not copied).
    r_max_m : float
        Range [m]; 0 (or fewer than two points) finds nothing.
    k : int
        Neighbours per point, >= 1.

    Returns
    -------
    idx : (n, k) int64
        Rows of the neighbours, nearest first, ties by row; -1 where there are fewer.
    d_m : (n, k) float64
        Their distances [m]; inf where ``idx`` is -1.
    """
    from airspace.kernels import sensing

    n = pos.shape[0]
    idx, d = np.empty((n, k), np.int64), np.empty((n, k))
    if n < 2 or not r_max_m > 0.0:
        idx[:] = -1
        d[:] = np.inf
        return idx, d
    # (per-column reductions: on an (n, 2) view an axis-0 reduction is many times slower)
    span = float(max(np.ptp(pos[:, 0]), np.ptp(pos[:, 1]))) + 1.0
    per_cell = max(1.0, 0.35 * math.sqrt(k))
    cell = float(np.clip(span / np.sqrt(n) * per_cell, span / 2048, r_max_m))
    sensing.knn_within(pos, float(r_max_m), k, cell, idx, d)
    return idx, d


def cpa(p_own: np.ndarray, v_own: np.ndarray, p_intr: np.ndarray, v_intr: np.ndarray) -> Cpa:
    """Compute the horizontal and 3D closest point of approach of k straight-line pairs.

    Parameters
    ----------
    p_own, v_own : (k, 3) float64
        Ownship positions [m] and velocities [m/s], city frame.
    p_intr, v_intr : (k, 3) float64
        Intruder positions [m] and velocities [m/s], row by row with the ownship.

    Returns
    -------
    Cpa
        Named tuple of (k,) float64 arrays: ``t_cpa_h_s`` and ``d_cpa_h_m`` (time [s] and
        distance [m] of horizontal closest approach), ``t_cpa_s`` and ``d_cpa_m`` (the same in
        3D), and ``dz_cpa_m`` (absolute vertical separation at ``t_cpa_h_s`` [m]). Times are
        clamped to 0 when the aircraft diverge (the closest approach is now) or their relative
        velocity is zero (below 1e-9 m/s); they are not limited by any look-ahead. Swapping own
        and intruder gives identical results.

    Raises
    ------
    ValueError
        If an array is not (k, 3), the row counts differ, or a value is not finite.

    Examples
    --------
    >>> r = cpa([[0, 0, 100]], [[20, 0, 0]], [[1000, 0, 100]], [[-20, 0, 0]])
    >>> float(r.t_cpa_h_s[0]), float(r.d_cpa_h_m[0])
    (25.0, 0.0)

    """
    p_own = _states(p_own, "p_own")
    k = p_own.shape[0]
    v_own, p_intr, v_intr = (
        _states(a, name, k)
        for a, name in ((v_own, "v_own"), (p_intr, "p_intr"), (v_intr, "v_intr"))
    )
    out = Cpa(*(np.empty(k) for _ in range(5)))
    _cpa.cpa_states(p_own, v_own, p_intr, v_intr, *out)
    return out


def conflicts_for_pairs(
    p_own: np.ndarray,
    v_own: np.ndarray,
    p_intr: np.ndarray,
    v_intr: np.ndarray,
    r_h_m: float,
    h_m: float,
    lookahead_s: float,
) -> PairConflicts:
    """Test k explicit (own, intruder) state pairs for a conflict within the look-ahead.

    Meant for tracks (what agents believe), where each pair carries its own states and no row
    is shared. The semantics are those of :func:`detect_conflicts`.

    Parameters
    ----------
    p_own, v_own : (k, 3) float64
        Ownship positions [m] and velocities [m/s], city frame.
    p_intr, v_intr : (k, 3) float64
        Intruder positions [m] and velocities [m/s], row by row with the ownship.
    r_h_m : float
        Horizontal separation radius [m], > 0.
    h_m : float
        Vertical separation half-height [m], > 0.
    lookahead_s : float
        Look-ahead horizon [s], >= 0.

    Returns
    -------
    PairConflicts
        Named tuple of (k,) arrays: ``conflict`` (bool), ``t_in_s`` (start of loss of
        separation, 0 if already lost, inf where no conflict), ``t_out_s`` (end, not clipped to
        the look-ahead, inf if it never ends, -inf where no conflict), ``t_cpa_s`` and
        ``d_cpa_h_m`` (horizontal closest approach, time clamped to >= 0 and not clipped), all
        float64 in [s] and [m].

    Raises
    ------
    ValueError
        On a bad shape, a non-finite value, or a non-positive radius or height.

    """
    p_own = _states(p_own, "p_own")
    k = p_own.shape[0]
    v_own, p_intr, v_intr = (
        _states(a, name, k)
        for a, name in ((v_own, "v_own"), (p_intr, "p_intr"), (v_intr, "v_intr"))
    )
    r_h, h = _positive(r_h_m, "r_h_m"), _positive(h_m, "h_m")
    look = _positive(lookahead_s, "lookahead_s", allow_zero=True)
    # Rows 0..k-1 are ownships and k..2k-1 intruders: one indexed kernel serves both entry points.
    pos, vel = np.concatenate((p_own, p_intr)), np.concatenate((v_own, v_intr))
    own = np.arange(k, dtype=np.int64)
    out = PairConflicts(np.empty(k, np.bool_), *(np.empty(k) for _ in range(4)))
    _cpa.conflicts_indexed(pos, vel, own, own + k, r_h, h, look, *out)
    return out


def detect_conflicts(
    pos: np.ndarray,
    vel: np.ndarray,
    r_h_m: float,
    h_m: float,
    lookahead_s: float,
    *,
    capacity: int | None = None,
    max_pairs: int = _MAX_PAIRS,
) -> Conflicts:
    """Find every pair of agents that loses separation within the look-ahead.

    A pair ``(i, j)`` is in conflict when, extrapolating both in straight lines, there is a time
    ``t`` with ``t_in_s <= lookahead_s`` at which their horizontal distance is below ``r_h_m``
    and their vertical distance below ``h_m`` (strictly: exactly tangent is no conflict). Pairs
    already in loss of separation have ``t_in_s = 0``. Candidates come from a sort-and-sweep over
    each agent's swept box (its straight path over the look-ahead, inflated by ``r_h_m / 2`` and
    ``h_m / 2``), so the cost grows with the pairs that can meet, not with n^2, and no n x n
    array is built.

    Parameters
    ----------
    pos : (n, 3) float64
        Positions [m], city frame.
    vel : (n, 3) float64
        Velocities [m/s].
    r_h_m : float
        Horizontal separation radius [m], > 0.
    h_m : float
        Vertical separation half-height [m], > 0.
    lookahead_s : float
        Look-ahead horizon [s], >= 0.
    capacity : int, optional
        Initial size of the conflict buffer; defaults to ``2 n + 64``. It grows when exceeded.
    max_pairs : int, optional
        Largest buffer to allocate before raising :class:`~airspace.errors.CapacityError`.

    Returns
    -------
    Conflicts
        Named tuple of (c,) arrays sorted by ``(i, j)``: ``i``, ``j`` (int64 rows, ``i < j``),
        ``t_in_s`` (start of loss of separation [s], in ``[0, lookahead_s]``), ``t_out_s`` (true
        exit time [s], **not** clipped to the look-ahead; inf when the pair never separates
        because its relative velocity is zero), ``t_cpa_s`` (time of *horizontal* closest
        approach [s], clamped to >= 0, not clipped) and ``d_cpa_h_m`` (horizontal distance at
        ``t_cpa_s`` [m]). The result does not depend on the order of the agents, up to the
        renumbering of ``i`` and ``j``.

    Raises
    ------
    ValueError
        On a bad shape, a non-finite value, or a non-positive radius or height.
    CapacityError
        If the number of conflicts exceeds ``max_pairs``.

    Examples
    --------
    >>> c = detect_conflicts([[0, 0, 100], [1000, 0, 100]], [[20, 0, 0], [-20, 0, 0]],
    ...                      r_h_m=100.0, h_m=30.0, lookahead_s=60.0)
    >>> c.i.tolist(), c.j.tolist(), c.t_in_s.tolist(), c.t_cpa_s.tolist()
    ([0], [1], [22.5], [25.0])

    """
    pos = _states(pos, "pos")
    n = pos.shape[0]
    vel = _states(vel, "vel", n)
    r_h, h = _positive(r_h_m, "r_h_m"), _positive(h_m, "h_m")
    look = _positive(lookahead_s, "lookahead_s", allow_zero=True)
    pad_h, pad_v = conflict_pads(pos, vel, r_h, h, look)
    cap = _capacity(capacity, 2 * n + 64, max_pairs)
    band = _band_m(pos, vel, look, pad_h)
    for _ in range(_MAX_TRIES):
        out = Conflicts(
            np.empty(cap, np.int64), np.empty(cap, np.int64), *(np.empty(cap) for _ in range(4))
        )
        c = _cpa.band_sweep_conflicts(pos, vel, r_h, h, look, pad_h, pad_v, band, *out)
        if c <= cap:
            break
        cap = _grow(cap, c, max_pairs, "detect_conflicts")
    else:
        raise CapacityError(f"detect_conflicts: conflict buffer kept overflowing ({c} > {cap})")
    order = np.argsort(out.i[:c] * np.int64(n) + out.j[:c], kind="stable")
    return Conflicts(*(a[:c][order] for a in out))


def conflict_pads(pos: np.ndarray, vel: np.ndarray, r_h: float, h: float, look: float):
    """Horizontal and vertical padding of the swept boxes of the conflict broad phase [m]."""
    # Pad a little beyond r/2 so that rounding in the box bounds can never drop a pair the
    # narrow phase would call a conflict.
    scale = float(np.abs(pos).max(initial=0.0) + look * np.abs(vel).max(initial=0.0))
    pad_h = 0.5 * r_h * (1.0 + 1e-9) + 64.0 * _EPS * scale
    pad_v = 0.5 * h * (1.0 + 1e-9) + 64.0 * _EPS * scale
    return pad_h, pad_v


def _band_m(pos: np.ndarray, vel: np.ndarray, look: float, pad_h: float) -> float:
    """Band height of the banded sweep: the mean y-extent of the swept boxes (each box then
    lies in about two bands), at least ``4 pad_h`` and at most 4,096 bands over the world."""
    if pos.shape[0] == 0:
        return 1.0
    ext = float(np.abs(vel[:, 1]).mean()) * look + 2.0 * pad_h
    span = float(np.ptp(pos[:, 1])) + float(np.abs(vel[:, 1]).max()) * look + 2.0 * pad_h
    return max(ext, 4.0 * pad_h, span / 4096.0, 1e-6)


def pairs_within(
    pos: np.ndarray,
    r_m: float,
    *,
    horizontal: bool = True,
    capacity: int | None = None,
    max_pairs: int = _MAX_PAIRS,
    out: tuple[np.ndarray, np.ndarray] | None = None,
    vertical_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Find all unordered pairs of points closer than a range, through a cell list.

    Parameters
    ----------
    pos : (n, 3) float64
        Positions [m], city frame.
    r_m : float
        Range [m], >= 0; a pair is kept when its distance is strictly below it.
    horizontal : bool, optional
        Use the horizontal (x, y) distance (default), else the 3D distance.
    capacity : int, optional
        Initial size of the pair buffer, e.g. the previous step's count times 1.2. The default
        assumes uniform density over the bounding box. One extra pass runs when it is too small.
    max_pairs : int, optional
        Largest buffer to allocate before raising :class:`~airspace.errors.CapacityError`.
    out : tuple of two (cap,) int64 arrays, optional
        Buffers to write into, e.g. the ones a caller keeps from step to step: at millions of
        pairs, touching freshly allocated memory costs more than the search itself. When the
        pairs fit, ``i`` and ``j`` are views into them (and change when the buffers are reused);
        otherwise new buffers are allocated as without ``out``. ``capacity`` is then ignored.
    vertical_m : float, optional
        Keep only pairs whose vertical distance is also strictly below this [m] (with
        ``horizontal``: the pairs inside a cylinder of radius ``r_m``). The search is the same;
        fewer pairs are written, which is what costs at high density.

    Returns
    -------
    i, j : (p,) int64
        Rows of each pair, ``i < j``, sorted by ``(i, j)``.

    Raises
    ------
    ValueError
        On a bad shape, a non-finite position, or a negative or non-finite range.
    CapacityError
        If the number of pairs exceeds ``max_pairs``.

    Examples
    --------
    >>> i, j = pairs_within([[0, 0, 0], [50, 0, 900], [500, 0, 0]], 100.0)
    >>> i.tolist(), j.tolist()
    ([0], [1])

    """
    pos = _states(pos, "pos")
    n = pos.shape[0]
    r = _positive(r_m, "r_m", allow_zero=True)
    if n < 2 or r == 0.0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    x, y = pos[:, 0], pos[:, 1]  # (per-column reductions: much faster than along axis 0)
    a, b = max(float(x.max() - x.min()), r), max(float(y.max() - y.min()), r)
    # Stencil: 3 x 3 cells of edge r, or 5 x 5 of edge r / 2 (a third fewer candidates, more
    # lookups) once a cell of edge r would hold many points; measured on 10,000 points.
    m = 2 if n * r * r / (a * b) > 100.0 else 1
    # Grow the cell by a few ulps of the coordinates so a rounding error in
    # floor((x - x0) / cell) cannot put two points closer than r more than m cells apart, and
    # cap the grid at 2^24 cells per axis so the int64 cell key cannot overflow.
    scale = float(np.abs(pos[:, :2]).max())
    cell = max(r / m * (1.0 + 1e-9) + 64.0 * _EPS * scale, max(a, b) / float(1 << 24))
    dz_max = math.inf if vertical_m is None else _positive(vertical_m, "vertical_m", allow_zero=True)
    if out is not None:
        out_i, out_j = out
        if not all(
            isinstance(b, np.ndarray)
            and b.dtype == np.int64
            and b.ndim == 1
            and b.flags.c_contiguous
            for b in out
        ) or len(out_i) != len(out_j):
            raise ValueError("out must be two contiguous 1-D int64 arrays of equal length")
        cap = len(out_i)
    else:
        est = 1.1 * _uniform_pairs(n, r, a, b)
        if vertical_m is not None:  # uniform in height over the points' vertical span
            dz = float(np.ptp(pos[:, 2]))
            est *= min(1.0, 2.0 * dz_max / dz) if dz > 0 else 1.0
        cap = _capacity(capacity, est + n, max_pairs)
        out_i, out_j = np.empty(cap, np.int64), np.empty(cap, np.int64)
    for _ in range(_MAX_TRIES):
        c = broadphase.cell_pairs(pos, r, bool(horizontal), m, cell, out_i, out_j, dz_max)
        if c <= cap:
            if out is None and c < cap // 2:  # do not pin a mostly empty buffer
                return out_i[:c].copy(), out_j[:c].copy()
            return out_i[:c], out_j[:c]
        cap = _grow(cap, c, max_pairs, "pairs_within")
        out_i, out_j = np.empty(cap, np.int64), np.empty(cap, np.int64)
    raise CapacityError(f"pairs_within: pair buffer kept overflowing ({c} > {cap})")
