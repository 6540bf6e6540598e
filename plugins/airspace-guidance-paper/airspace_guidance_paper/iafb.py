"""Information amount feedback (Eqs. 10-15) and the priority logic of the paper's Fig. 1.

Pure functions on arrays; the plugin classes in :mod:`.plugins` wire them to batches.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .information import InfoRate

F64 = NDArray[np.float64]

#: Mode codes shared by the plugins (their ``modes`` tuples list the names in this order).
COURSE, IAFB, AVOID = 0, 1, 2


def iafb_command(info: InfoRate, acc_ck: F64, i_r: float, k_e: float) -> tuple[F64, NDArray]:
    """The information gathering law with its switching rule.

    Parameters
    ----------
    info : InfoRate
        I_L and f0, f_x, f_y of Eq. 9, (m,) each.
    acc_ck : (m, 2) float64
        Course-keeping command (Eq. 13), body axes [m/s^2].
    i_r : float
        Information acquisition requirement I_R (Eq. 10).
    k_e : float
        Feedback gain k_E (Eq. 11) [1/s].

    Returns
    -------
    acc : (m, 2) float64
        Eq. 12 where (15) holds, ``acc_ck`` elsewhere (14) [m/s^2].
    on : (m,) bool
        Rows where IAFB overrides course keeping: the course-keeping inputs would let I_L
        change slower than the desired rate ``k_E (I_R - I_L)``, and some input can change it.
    """
    want = k_e * (i_r - info.il)  # Eq. 11
    idot_ck = info.f0 + info.fx * acc_ck[:, 0] + info.fy * acc_ck[:, 1]
    ff = info.fx**2 + info.fy**2
    on = (idot_ck < want) & (ff > 0.0)
    gain = np.where(on, (want - info.f0) / np.where(ff > 0.0, ff, 1.0), 0.0)  # Eq. 12
    acc = np.where(on[:, None], gain[:, None] * np.stack([info.fx, info.fy], 1), acc_ck)
    return acc, on


def rearm_threshold(hold: NDArray[np.bool_], rearm_tcpa_s: float) -> F64:
    """TCPA an intruder must exceed to engage avoidance: 0, or ``rearm_tcpa_s`` after a pass.

    A-10: once the CPA has been passed during avoidance (TCPA <= 0) the law is not re-engaged
    until TCPA exceeds ``rearm_tcpa_s``; this suppresses chattering around TCPA = 0.
    """
    return np.where(hold, rearm_tcpa_s, 0.0)


def next_hold(
    hold: NDArray[np.bool_],
    was_avoiding: NDArray[np.bool_],
    avoiding: NDArray[np.bool_],
    passed: NDArray[np.bool_],
) -> NDArray[np.bool_]:
    """Update the re-arm latch, (m,) bool each.

    Set when a row that was avoiding stops because a risky intruder's CPA is behind it
    (``passed``); cleared when avoidance engages again.
    """
    return np.where(avoiding, False, hold | (was_avoiding & passed))
