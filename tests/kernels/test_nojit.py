"""The kernels run as plain Python under NUMBA_DISABLE_JIT=1 and agree with the compiled ones.

That mode gives coverage and readable tracebacks; it must not drift from the compiled kernels.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

SCRIPT = r"""
import sys
import numpy as np
import numba
from airspace.kernels.api import cpa, conflicts_for_pairs, detect_conflicts, pairs_within

assert numba.config.DISABLE_JIT
rng = np.random.default_rng(7)
pos = rng.uniform([0, 0, 150], [2000, 2000, 900], (40, 3))
vel = rng.uniform([-60, -60, -3], [60, 60, 3], (40, 3))
i, j = pairs_within(pos, 700.0)
i3, j3 = pairs_within(pos, 700.0, horizontal=False)
c = detect_conflicts(pos, vel, 150.0, 30.0, 60.0)
k = cpa(pos[i], vel[i], pos[j], vel[j])
f = conflicts_for_pairs(pos[i], vel[i], pos[j], vel[j], 150.0, 30.0, 60.0)
np.savez(sys.argv[1], pos=pos, vel=vel, i=i, j=j, i3=i3, j3=j3, *c, *k, *f)
"""


def test_kernels_without_jit_match_compiled(tmp_path):
    from airspace.kernels.api import conflicts_for_pairs, cpa, detect_conflicts, pairs_within

    out = tmp_path / "nojit.npz"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, "-c", SCRIPT, str(out)], env=env, check=True, timeout=120)
    z = np.load(out)
    pos, vel = z["pos"], z["vel"]
    i, j = pairs_within(pos, 700.0)
    i3, j3 = pairs_within(pos, 700.0, horizontal=False)
    assert len(i) > 20
    assert len(i3) < len(i)
    want = [*detect_conflicts(pos, vel, 150.0, 30.0, 60.0)]
    want += [*cpa(pos[i], vel[i], pos[j], vel[j])]
    want += [*conflicts_for_pairs(pos[i], vel[i], pos[j], vel[j], 150.0, 30.0, 60.0)]
    for name, a in (("i", i), ("j", j), ("i3", i3), ("j3", j3)):
        np.testing.assert_array_equal(z[name], a, err_msg=name)
    assert len(want[0]) > 0
    for n, a in enumerate(want):
        np.testing.assert_array_equal(z[f"arr_{n}"], a, err_msg=f"field {n}")
