"""Information of localization I_L and its rate model dI_L/dt = f0 + f_x a_x + f_y a_y.

Two models, both vectorised over agents (paper Eqs. 1-9, ``experiments/higuchi2011/EQUATIONS.md`` Section 1):

* :func:`wall_corner_info` -- the paper's analytic trapezoid behind one wall corner. Kept as the
  reference; exact for a wall perpendicular to the body x axis (the paper's scenario at psi = 0).
* :func:`ray_fan_info` -- works in any world: a fan of rays across the focused triangle in the
  plane of the flight path against the world's building meshes (``Geometry.ray_distance``);
  I_L = visible area / focused area (or / the airspace in it, ``basis="airspace"``), and f0,
  f_x, f_y by finite differences of predicted states.

Frames: body x_B along the heading, y_B to the left; headings CCW from +x. SI units.
This module imports nothing from the engine and keeps no state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: Below this focus depth [m] the focused area is degenerate (hover): I_L = 1, no rate terms.
_MIN_FOCUS_M = 1e-3


@dataclass(frozen=True, slots=True)
class InfoRate:
    """I_L and the coefficients of its affine rate model, one row per agent."""

    il: F64  # (m,) information of localization, in [0, 1]
    f0: F64  # (m,) free rate [1/s]
    fx: F64  # (m,) sensitivity to a_x [s/m]
    fy: F64  # (m,) sensitivity to a_y [s/m]

    @classmethod
    def clear(cls, m: int) -> InfoRate:
        """Nothing in view: I_L = 1 and a rate that no input can change."""
        z = np.zeros(m)
        return cls(np.ones(m), z, z.copy(), z.copy())


def world_to_body(vec_xy: F64, psi: F64) -> F64:
    """Rotate world-frame horizontal vectors into the body frame.

    Parameters
    ----------
    vec_xy : (k, 2) float64
        Vectors in the city frame [any unit].
    psi : (k,) float64
        Headings, CCW from +x [rad].

    Returns
    -------
    (k, 2) float64
        ``R(psi)^T vec``: components along x_B (forward) and y_B (left).
    """
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * vec_xy[:, 0] + s * vec_xy[:, 1], -s * vec_xy[:, 0] + c * vec_xy[:, 1]], 1)


def body_to_world(vec_b: F64, psi: F64) -> F64:
    """Rotate body-frame horizontal vectors (k, 2) into the city frame (inverse of above)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * vec_b[:, 0] - s * vec_b[:, 1], s * vec_b[:, 0] + c * vec_b[:, 1]], 1)


# --------------------------------------------------------------------------------------------
# (a) The paper's analytic trapezoid
# --------------------------------------------------------------------------------------------


def trapezoid_info(x_a: F64, y_a: F64, v0: F64, focus_time_s: float, tan_p: float) -> InfoRate:
    """Paper Eqs. 2-9 for a wall that extends from corner A towards +y_B.

    Parameters
    ----------
    x_a, y_a : (m,) float64
        Corner position in the body frame [m].
    v0 : (m,) float64
        Horizontal speed [m/s]; the focus depth is ``x_P = v0 * focus_time_s`` (Eq. 7).
    focus_time_s : float
        Delta t of Eq. 7 [s].
    tan_p : float
        tan(theta_P), theta_P the half apex angle of the focused triangle (D2).

    Returns
    -------
    InfoRate
        I_L (Eqs. 1-4) and f0, f_x, f_y of Eq. 9 (derivation in ``experiments/higuchi2011/EQUATIONS.md`` Sec. 1;
        branches of assumption A-3: corner outside the triangle -> no shadow, corner right of
        the triangle -> the wall spans its whole width).
    """
    t = tan_p
    x_p = v0 * focus_time_s
    s_e = t * x_p**2
    ok = (x_a > 0.0) & (x_a < x_p) & (x_p > _MIN_FOCUS_M)
    xa = np.where(ok, x_a, 1.0)  # placeholders keep the inactive rows finite
    tau = np.where(ok, y_a / xa, 0.0)
    interior = ok & (np.abs(tau) < t)
    right = ok & (tau <= -t)
    d2 = x_p**2 - xa**2
    s_b = np.where(interior, 0.5 * d2 * (t - tau), np.where(right, d2 * t, 0.0))
    b_p = np.where(interior, x_p * (t - tau), np.where(right, 2.0 * t * x_p, 0.0))
    b_x = np.where(
        interior, -xa * (t - tau) + d2 * y_a / (2.0 * xa**2), np.where(right, -2.0 * t * xa, 0.0)
    )
    b_y = np.where(interior, -d2 / (2.0 * xa), 0.0)
    se = np.where(ok, s_e, 1.0)
    v = np.where(ok, v0, 1.0)
    f0 = np.where(ok, v * b_x / se, 0.0)
    fx = np.where(ok, -focus_time_s * b_p / se + 2.0 * t * focus_time_s * x_p * s_b / se**2, 0.0)
    fy = np.where(ok, (xa * b_y - y_a * b_x) / (v * se), 0.0)
    il = np.where(ok, 1.0 - s_b / se, 1.0)
    return InfoRate(il, f0, fx, fy)


def exact_wall_fy(x_a: F64, y_a: F64, v0: F64, focus_time_s: float, tan_p: float) -> F64:
    """f_y of the *exact* wall shadow at psi = 0 (interior branch), ``experiments/higuchi2011/EQUATIONS.md`` Sec. 1.

    The wall segment inside the triangle rotates about A in the body frame, which adds
    ``(T x_A - y_A)^2 / (2 V0 S_E)`` to the trapezoid's f_y; f0, f_x and I_L are unchanged.
    Diagnostic only, (m,) -> (m,) [s/m].
    """
    base = trapezoid_info(x_a, y_a, v0, focus_time_s, tan_p)
    x_p = v0 * focus_time_s
    inside = (base.il < 1.0) & (np.abs(y_a) < tan_p * np.maximum(x_a, 1e-12))
    extra = (tan_p * x_a - y_a) ** 2 / (2.0 * v0 * tan_p * x_p**2)
    return base.fy + np.where(inside, extra, 0.0)


def wall_corner_info(
    pos_xy: F64,
    psi: F64,
    v0: F64,
    corner_xy: F64,
    wall_dir: F64,
    focus_time_s: float,
    theta_p_rad: float,
) -> InfoRate:
    """The analytic trapezoid for one wall corner fixed in the city frame.

    Parameters
    ----------
    pos_xy : (m, 2) float64
        Agent positions [m].
    psi : (m,) float64
        Headings [rad].
    v0 : (m,) float64
        Horizontal speeds [m/s].
    corner_xy : (2,) float64
        The wall's end A [m].
    wall_dir : (2,) float64
        Direction in which the wall extends from A (any length).
    focus_time_s, theta_p_rad : float
        Delta t of Eq. 7 [s] and the half apex angle [rad].

    Returns
    -------
    InfoRate
        The trapezoid's side is chosen by the wall direction: a wall that extends to the
        right of the body (``wall_dir . y_B < 0``) is mirrored, which flips the sign of f_y.
    """
    rel = np.asarray(corner_xy, dtype=float)[None, :] - pos_xy
    a_b = world_to_body(rel, psi)
    d = np.asarray(wall_dir, dtype=float)
    side = np.where(-np.sin(psi) * d[0] + np.cos(psi) * d[1] < 0.0, -1.0, 1.0)
    r = trapezoid_info(a_b[:, 0], side * a_b[:, 1], v0, focus_time_s, np.tan(theta_p_rad))
    return InfoRate(r.il, r.f0, r.fx, side * r.fy)


# --------------------------------------------------------------------------------------------
# (b) The general ray-fan model
# --------------------------------------------------------------------------------------------


def ray_fan_il(
    geometry,
    pos: F64,
    psi: F64,
    x_p: F64,
    theta_p_rad: float,
    n_rays: int = 128,
    n_bisect: int = 14,
    gamma: F64 | None = None,
    basis: str = "focus",
) -> F64:
    """I_L = visible area / focused area from a fan of rays along the flight path.

    The visible part of the focused triangle is star-shaped from the apex, so in polar
    coordinates its area is ``1/2 int r(alpha)^2 d alpha``. Each of the ``n_rays`` wedges
    ``[e_j, e_j+1]`` (equal angles) is weighted with ``(r_j / far_j)^2`` times the triangle's
    exact wedge area, ``r_j`` the visible depth on the wedge's centre ray and
    ``far_j = x_P / cos(alpha_j)`` the distance to the far edge. Where neighbouring centre rays
    see very different depths (a building silhouette), the depth edge between them is located
    by ``n_bisect`` bisection steps and the two half-wedges re-weighted; this makes I_L
    continuous in the agent state (so it can be differentiated numerically) and leaves an
    error of O(n_rays^-2) from smooth parts plus one silhouette per building edge located to
    ``2 theta_P / n_rays / 2^n_bisect``.

    The fan lies in the plane of the flight path: spanned by the velocity direction (heading
    ``psi``, flight-path angle ``gamma`` above the horizontal) and the horizontal body y axis,
    so that in a climb or a descent roofs ahead occlude it as they occlude the path. With
    ``gamma = 0`` (the default) it is the horizontal fan at flight altitude. The ground is not
    an occluder (no traffic hides below it).

    ``basis`` is the area the visible area is measured against (see the plugin README,
    "Information between walls"): ``"focus"``, the paper's rule, the whole focused triangle
    S_E; ``"airspace"``, the part of it that is airspace, S_E minus the area inside buildings
    (what the aircraft could see at best from that point). Along each ray the stretches inside
    buildings beyond the first hit are found by casting on through the building (exit) and to
    the next building (entry), up to ``_MAX_LAYERS`` buildings deep.

    Parameters
    ----------
    geometry : Geometry or None
        Anything with ``ray_distance(origins (k, 3), dirs (k, 3), tmax) -> (k,)``.
    pos : (m, 3) float64
        Apexes (agent positions) [m].
    psi : (m,) float64
        Headings [rad].
    x_p : (m,) float64
        Focus depths [m].
    theta_p_rad : float
        Half apex angle [rad].
    n_rays : int
        Rays per fan.
    n_bisect : int
        Bisection steps per silhouette.
    gamma : (m,) float64 or None
        Flight-path angles, positive climbing [rad]; None: 0 (horizontal fans).
    basis : {"focus", "airspace"}
        Denominator of I_L (above).

    Returns
    -------
    (m,) float64
        I_L in [0, 1]; 1 where there is no geometry or the focus depth is degenerate.
    """
    m = pos.shape[0]
    ok = x_p > _MIN_FOCUS_M
    if geometry is None or m == 0 or not ok.any():
        return np.ones(m)
    rows = np.flatnonzero(ok)
    p, h, xp = pos[rows], psi[rows], x_p[rows]
    g = np.zeros(rows.size) if gamma is None else np.asarray(gamma, dtype=float)[rows]
    k = rows.size
    edges = np.linspace(-theta_p_rad, theta_p_rad, n_rays + 1)  # (n+1,)
    alpha = 0.5 * (edges[1:] + edges[:-1])  # (n,) centre rays
    wedge = 0.5 * (np.tan(edges[1:]) - np.tan(edges[:-1]))  # (n,) wedge area / x_P^2

    def direction(rr: NDArray[np.int64], ang: F64) -> F64:
        """Unit vectors at body angle ``ang`` in the flight-path plane of fan ``rr``."""
        ch, sh, cg, sg = np.cos(h[rr]), np.sin(h[rr]), np.cos(g[rr]), np.sin(g[rr])
        ca, sa = np.cos(ang), np.sin(ang)
        return np.stack([ca * cg * ch - sa * sh, ca * cg * sh + sa * ch, ca * sg], 1)

    def depth(rr: NDArray[np.int64], ang: F64) -> F64:
        """Visible depth of rays at body angle ``ang`` from fan ``rr`` (flat arrays)."""
        far = xp[rr] / np.cos(ang)
        hit = np.asarray(geometry.ray_distance(p[rr], direction(rr, ang), far), dtype=float)
        return np.minimum(hit, far)

    # Centre rays plus the two edge rays: a building entering the fan from a side edge is
    # seen by an edge ray before any centre ray, and is then located like any silhouette.
    ang = np.r_[edges[0], alpha, edges[-1]]  # (n + 2,)
    rr = np.repeat(np.arange(k), n_rays + 2)
    r = depth(rr, np.tile(ang, k)).reshape(k, n_rays + 2)
    far = xp[:, None] / np.cos(ang)[None, :]
    q = (r / far) ** 2  # (k, n + 2) visible fraction along each ray
    area = (q[:, 1:-1] * wedge[None, :]).sum(1)  # (k,) visible area / x_P^2
    solid_q = None
    if basis == "airspace":
        solid_q = _solid_fraction(
            geometry, p[rr], direction(rr, np.tile(ang, k)), r.ravel(), far.ravel()
        ).reshape(k, n_rays + 2)
        solid = (solid_q[:, 1:-1] * wedge[None, :]).sum(1)  # (k,) area inside buildings

    # Silhouettes: neighbouring rays whose depths differ by more than 5 % of the far edge; a
    # smooth wall seen at grazing incidence changes by far less between two rays. The plain
    # sum switches from the left ray's fraction to the right one's at ``split`` (the wedge
    # edge between two centre rays; the fan edge itself for the edge-ray pairs).
    split = edges  # (n + 1,) one per neighbouring pair
    jump = np.abs(r[:, 1:] - r[:, :-1]) > 0.05 * np.maximum(far[:, 1:], far[:, :-1])
    fj, jj = np.nonzero(jump)
    if fj.size:
        lo, hi = ang[jj].copy(), ang[jj + 1].copy()
        r_lo, r_hi = r[fj, jj].copy(), r[fj, jj + 1].copy()
        for _ in range(n_bisect):  # iterations, not agents: one batched ray cast each
            mid = 0.5 * (lo + hi)
            r_mid = depth(fj, mid)
            to_lo = np.abs(r_mid - r_lo) <= np.abs(r_mid - r_hi)
            lo = np.where(to_lo, mid, lo)
            r_lo = np.where(to_lo, r_mid, r_lo)
            hi = np.where(to_lo, hi, mid)
            r_hi = np.where(to_lo, r_hi, r_mid)
        a_star = 0.5 * (lo + hi)
        # Move the part between ``split`` and the silhouette to the correct side's fraction.
        dq = q[fj, jj] - q[fj, jj + 1]
        np.add.at(area, fj, dq * 0.5 * (np.tan(a_star) - np.tan(split[jj])))
        if solid_q is not None:  # the solid part changes at the same silhouettes
            ds = solid_q[fj, jj] - solid_q[fj, jj + 1]
            np.add.at(solid, fj, ds * 0.5 * (np.tan(a_star) - np.tan(split[jj])))
    total = np.full(k, np.tan(theta_p_rad))
    if solid_q is not None:
        total = total - np.clip(solid, 0.0, None)
    il = np.where(total > 1e-9, np.clip(area / np.maximum(total, 1e-9), 0.0, 1.0), 1.0)
    out = np.ones(m)
    out[rows] = il
    return out


#: ``basis="airspace"``: buildings followed along a ray beyond its first hit.
_MAX_LAYERS = 3
#: Step past a surface before casting on [m] (the ray scene is float32).
_EPS_M = 0.02


def _solid_fraction(geometry, origins: F64, dirs: F64, r: F64, far: F64) -> F64:
    """Share ``sum(t_out^2 - t_in^2) / far^2`` of each ray's area weight inside buildings.

    A ray's wedge area grows as ``t^2``, so a stretch ``[t_in, t_out]`` of the ray inside a
    building stands for ``(t_out^2 - t_in^2) / far^2`` of its wedge. The first entry is the
    visible depth ``r``; exits and further entries come from casting on, batched over rays
    (at most ``2 * _MAX_LAYERS`` ray casts, each only for the rays still inside the focus).
    """
    out = np.zeros(len(r))
    far0 = far
    # Below the ground is no airspace either: a descending ray's stretch under the ground
    # (beyond t_ground) counts as solid where it is hidden, and the search stops there.
    ground = getattr(geometry, "ground_z_m", None)
    if ground is not None:
        down = dirs[:, 2] < -1e-9
        t_g = np.where(down, (origins[:, 2] - ground) / np.where(down, -dirs[:, 2], 1.0), np.inf)
        t_g = np.maximum(t_g, 0.0)
        under = t_g < far
        hidden = under & (r < t_g)
        out[hidden] += far[hidden] ** 2 - t_g[hidden] ** 2
        far = np.where(under, np.maximum(t_g, r), far)
    t_in = r.copy()
    live = np.flatnonzero(t_in < far - _EPS_M)
    for _ in range(_MAX_LAYERS):  # building layers along the rays, not agents
        if live.size == 0:
            break
        start = t_in[live] + _EPS_M
        hit = np.asarray(
            geometry.ray_distance(
                origins[live] + dirs[live] * start[:, None], dirs[live], far[live] - start
            ),
            dtype=float,
        )
        t_out = np.minimum(start + hit, far[live])
        out[live] += t_out**2 - t_in[live] ** 2
        nxt = t_out + _EPS_M
        go = nxt < far[live]
        live, t_out, nxt = live[go], t_out[go], nxt[go]
        if live.size == 0:
            break
        hit = np.asarray(
            geometry.ray_distance(
                origins[live] + dirs[live] * nxt[:, None], dirs[live], far[live] - nxt
            ),
            dtype=float,
        )
        t_in[live] = np.minimum(nxt + hit, far[live])
        live = live[t_in[live] < far[live] - _EPS_M]
    return np.clip(out / far0**2, 0.0, 1.0)


def predict_states(
    pos: F64, psi: F64, v0: F64, acc_b: F64, h_s: float, vz: F64 | None = None
) -> tuple[F64, F64, F64]:
    """Second-order prediction of the point-mass state after ``h_s`` with constant inputs.

    Parameters
    ----------
    pos : (m, 3) float64
        Positions [m].
    psi, v0 : (m,) float64
        Headings [rad] and horizontal speeds [m/s].
    acc_b : (m, 2) float64
        Body-axis inputs (a_x, a_y) [m/s^2].
    h_s : float
        Horizon, may be negative [s].
    vz : (m,) float64 or None
        Vertical speeds [m/s], held (None: the altitude is held).

    Returns
    -------
    pos, psi, v0 : (m, 3), (m,), (m,)
        Predicted state (midpoint rule: exact to O(h^3)).
    """
    vs = np.maximum(v0, 1e-6)
    v_mid = v0 + 0.5 * acc_b[:, 0] * h_s
    psi_mid = psi + 0.5 * acc_b[:, 1] / vs * h_s
    new = pos.copy()
    new[:, 0] += h_s * v_mid * np.cos(psi_mid)
    new[:, 1] += h_s * v_mid * np.sin(psi_mid)
    if vz is not None:
        new[:, 2] += h_s * vz
    return new, psi + acc_b[:, 1] / vs * h_s, v0 + acc_b[:, 0] * h_s


def ray_fan_info(
    geometry,
    pos: F64,
    psi: F64,
    v0: F64,
    focus_time_s: float,
    theta_p_rad: float,
    n_rays: int = 128,
    fd_step_s: float = 0.05,
    fd_acc_mps2: float = 1.0,
    vz: F64 | None = None,
    basis: str = "focus",
) -> InfoRate:
    """I_L from the ray fan and its rate model by finite differences of predicted states.

    With ``I(h; a)`` the fan's I_L after flying ``h`` (may be negative) with constant body
    inputs ``a``, and ``I(h; a) = I_0 + h (f0 + f . a) + h^2/2 (g0 + g . a) + O(h^3)``:

    * ``f_x = [I(h; +d e_x) - I(h; -d e_x) - I(-h; +d e_x) + I(-h; -d e_x)] / (4 h d)``, and
      likewise ``f_y``: central in time *and* input, so the h^2 terms cancel, O(h^2);
    * ``f0`` = the mean over those 4 inputs of the time-central difference, also O(h^2).

    All 9 predicted states of all agents go to the geometry in one batch.

    Parameters
    ----------
    geometry : Geometry or None
        Anything with ``ray_distance``; None means an empty world (I_L = 1).
    pos : (m, 3) float64
        Positions [m].
    psi, v0 : (m,) float64
        Headings [rad], horizontal speeds [m/s].
    focus_time_s, theta_p_rad : float
        Delta t of Eq. 7 [s], half apex angle [rad].
    n_rays : int
        Rays per fan.
    fd_step_s : float
        Finite-difference time step h [s].
    fd_acc_mps2 : float
        Input perturbation d [m/s^2].
    vz : (m,) float64 or None
        Vertical speeds [m/s]: the fans follow the flight path's elevation
        ``atan2(vz, v0)`` (held over the finite-difference step); None: horizontal fans.
    basis : {"focus", "airspace"}
        What I_L is measured against (:func:`ray_fan_il`).

    Returns
    -------
    InfoRate
    """
    m = pos.shape[0]
    if geometry is None or m == 0:
        return InfoRate.clear(m)
    h, d = fd_step_s, fd_acc_mps2
    # (time offset, input) of the 9 predicted states; each case is vectorised over all agents
    cases = [(0.0, 0.0, 0.0)] + [
        (sh * h, sx * d, sy * d)
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1))
        for sh in (1.0, -1.0)
    ]
    ps, hs, vs = zip(
        *(
            predict_states(pos, psi, v0, np.tile([ax, ay], (m, 1)), hh, vz)
            for hh, ax, ay in cases
        ),
        strict=True,
    )
    v_all = np.concatenate(vs)
    gamma = None
    if vz is not None:
        gamma = np.tile(np.arctan2(vz, np.maximum(v0, 1e-6)), 9)
    il_all = ray_fan_il(
        geometry,
        np.concatenate(ps),
        np.concatenate(hs),
        np.maximum(v_all, 0.0) * focus_time_s,
        theta_p_rad,
        n_rays,
        gamma=gamma,
        basis=basis,
    ).reshape(9, m)
    i0, xpp, xpm, xmp, xmm, ypp, ypm, ymp, ymm = il_all  # e.g. xpm: +d e_x, -h
    fx = (xpp - xmp - xpm + xmm) / (4.0 * h * d)
    fy = (ypp - ymp - ypm + ymm) / (4.0 * h * d)
    f0 = (xpp + xmp + ypp + ymp - xpm - xmm - ypm - ymm) / (8.0 * h)
    return InfoRate(i0, f0, fx, fy)
