"""Where the kernels are cached and which build runs: a reinstall reuses the cache; the serial
and parallel builds of a ``prange`` kernel agree bitwise."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np

from airspace.kernels import cpa

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import json, airspace
from airspace.kernels import cpa
cpa.pair_cpa(1.0, 2.0, 3.0, -1.0, 0.5, 0.0)
st = cpa.pair_cpa.stats
print(json.dumps({"file": airspace.__file__, "path": st.cache_path,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
"""


def _child(code_root: Path, xdg: Path, numba_dir: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env["PYTHONPATH"] = str(code_root)
    env["XDG_CACHE_HOME"] = str(xdg)
    if numba_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_dir)
    res = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, cwd=xdg, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_cache_survives_a_reinstall_elsewhere(tmp_path):
    xdg = tmp_path / "xdg"
    xdg.mkdir()
    first = _child(ROOT, xdg)
    assert first["misses"] == 1
    assert first["hits"] == 0
    assert Path(first["path"]).is_relative_to(xdg / "airspace" / "numba")
    # "reinstall": the same sources at another path, with new modification times
    other = tmp_path / "site"
    shutil.copytree(
        ROOT / "airspace",
        other / "airspace",
        copy_function=shutil.copy,
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    second = _child(other, xdg)
    assert Path(second["file"]).is_relative_to(other)
    assert second["path"] == first["path"]
    assert second["hits"] == 1
    assert second["misses"] == 0
    # an edited kernel file gets its own folder instead of reusing (or clobbering) the old one
    p = other / "airspace" / "kernels" / "cpa.py"
    p.write_text(p.read_text() + "\n# edited\n")
    third = _child(other, xdg)
    assert third["path"] != first["path"]
    assert third["misses"] == 1
    # NUMBA_CACHE_DIR, when set, wins
    mine = tmp_path / "mine"
    fourth = _child(other, xdg, mine)
    assert Path(fourth["path"]).is_relative_to(mine)


def test_serial_and_parallel_builds_agree_bitwise():
    rng = np.random.default_rng(5)
    n, k = 60, 5
    pos = rng.uniform(-3000, 3000, (n, 3))
    vel = rng.normal(0, 40, (n, 3))
    other = np.where(rng.random((n, k)) < 0.6, rng.integers(0, 500, (n, k)), -1)
    tk_pos = pos[:, None, :] + rng.normal(0, [600, 600, 50], (n, k, 3))  # near the owner
    tk_vel = rng.normal(0, 40, (n, k, 3))
    tk_t = rng.uniform(0, 2, (n, k))
    outs = []
    for build in (cpa.track_conflicts.serial, cpa.track_conflicts.parallel):
        out = [np.empty((n, k), bool), *(np.empty((n, k)) for _ in range(3))]
        build(pos, vel, other, tk_pos, tk_vel, tk_t, 2.0, 300.0, 60.0, 60.0, *out)
        outs.append(out)
    assert outs[0][0].any()
    assert not outs[0][0].all()
    for a, b in zip(*outs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_one_thread_calls_the_serial_build():
    before = numba.get_num_threads()
    # strided views: a layout ("A") no other caller passes, so the call shows which build ran
    p = np.zeros((3, 6))[:, ::2]
    v = np.ones((3, 6))[:, ::2]
    out = [np.empty(3) for _ in range(5)]
    n_par = len(cpa.cpa_states.parallel.signatures)
    try:
        numba.set_num_threads(1)
        cpa.cpa_states(p, v, p + 100.0, v, *out)
    finally:
        numba.set_num_threads(before)
    assert any(sig[0].layout == "A" for sig in cpa.cpa_states.serial.signatures)
    assert len(cpa.cpa_states.parallel.signatures) == n_par
    np.testing.assert_allclose(out[1], 100.0 * np.sqrt(2.0))  # same velocities: d_h stays
