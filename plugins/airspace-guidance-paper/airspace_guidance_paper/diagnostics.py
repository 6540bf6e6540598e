"""How far the paper's trapezoid is from the exact visible area away from psi = 0.

The trapezoid (``info_model: wall_corner``, paper Eq. 3) takes the wall perpendicular to the
body x axis. That is exact at psi = 0 in the paper's scenario and an approximation at any other
heading. This module compares it with the exact visible share of the focused triangle, computed
by the plugin's own ray fan (``info_model: rays``; within 2e-3 of exact polygon areas, see the
tests) against the paper's wall, and prints the table quoted in the plugin README::

    python -m airspace_guidance_paper.diagnostics
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .information import ray_fan_il, wall_corner_info
from .wallworld import WallGeometry

F64 = NDArray[np.float64]

#: Evader states of the table: (x, y) [m] and V0 [m/s], the wall's corner at the origin.
STATES = (((-80.0, 0.0), 10.0), ((-60.0, -20.0), 10.0))
#: Headings of the table [deg], CCW from +x (positive: turned towards the wall's side).
PSI_DEG = (-30.0, -15.0, 0.0, 10.0, 20.0, 30.0, 45.0)


def il_trapezoid_and_exact(
    pos_xy: tuple[float, float],
    v0_mps: float,
    psi_deg: F64,
    focus_time_s: float = 12.0,
    theta_p_deg: float = 45.0,
    n_rays: int = 512,
) -> tuple[F64, F64]:
    """I_L of the trapezoid and of the exact shadow for one position and speed, per heading.

    Parameters
    ----------
    pos_xy : (float, float)
        Evader position [m]; the paper's wall is x = 0, 0 <= y <= 1000 m.
    v0_mps : float
        Speed; the focus depth is ``v0 * focus_time_s`` [m/s].
    psi_deg : (k,) float64
        Headings [deg].
    focus_time_s, theta_p_deg : float
        Delta t [s] and the half apex angle [deg] (the plugin's defaults).
    n_rays : int
        Rays of the exact fan.

    Returns
    -------
    trapezoid, exact : (k,) float64
        I_L in [0, 1].
    """
    psi = np.deg2rad(np.asarray(psi_deg, dtype=float))
    k = psi.size
    pos = np.tile(np.asarray(pos_xy, dtype=float), (k, 1))
    v0 = np.full(k, float(v0_mps))
    theta = np.deg2rad(theta_p_deg)
    trap = wall_corner_info(pos, psi, v0, np.zeros(2), np.array([0.0, 1.0]), focus_time_s, theta)
    pos3 = np.column_stack([pos, np.full(k, 50.0)])  # below the 200 m wall top
    exact = ray_fan_il(WallGeometry.paper_wall(), pos3, psi, v0 * focus_time_s, theta, n_rays)
    return trap.il, exact


def table() -> str:
    """The README's markdown table: I_L trapezoid, exact and their difference per heading."""
    cols = [il_trapezoid_and_exact(p, v, np.array(PSI_DEG)) for p, v in STATES]
    head = "| psi [deg] |" + "".join(
        f" trapezoid ({p[0]:g}, {p[1]:g}) | exact | error |" for p, _ in STATES
    )
    rows = [head, "|---:|" + "---:|---:|---:|" * len(STATES)]
    for i, psi in enumerate(PSI_DEG):
        cells = "".join(f" {t[i]:.3f} | {e[i]:.3f} | {t[i] - e[i]:+.3f} |" for t, e in cols)
        rows.append(f"| {psi:g} |{cells}")
    return "\n".join(rows)


if __name__ == "__main__":
    print(table())
