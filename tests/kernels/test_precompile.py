"""The cold-start helper: its manifest names what the main job compiles; it fills the cache the
run then loads from; it is not started when the cache is warm or when switched off."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from airspace import _precompile, runner
from airspace.config import schema

ROOT = Path(__file__).resolve().parents[2]


def test_the_manifest_holds_the_kernels_the_main_job_calls_with_their_types():
    entries = _precompile.entries()
    assert len(entries) >= 15
    names = [f"{m}:{f}" for m, f, _ in entries]
    assert len(set(names)) == len(names)
    # the main job (one step): every entry was compiled or loaded for exactly these types, so
    # the helper compiles what the run would (a kernel whose argument types changed fails here)
    cfg = schema.load(ROOT / "worlds" / "city.yaml", ["fleets.0.count=200", "run.duration_s=1"])
    runner.run(cfg, None)
    for mod, fn, args in entries:
        disp = _precompile.dispatcher(mod, fn)
        assert tuple(args) in [tuple(s) for s in disp.signatures], f"{mod}:{fn}"


CHILD = r"""
import json, sys
from pathlib import Path
from airspace import _precompile
from airspace.kernels import dynamics
_precompile.cores = lambda: 2  # as on a machine of two cores, whatever this one has
m = Path(sys.argv[1])
before = _precompile.cold(m)
proc = _precompile.start(m)
started = proc is not None
if started:
    proc.wait(120)
_precompile.stop()
after = _precompile.cold(m)
again = _precompile.start(m) is not None  # warm now: not started
dynamics._wrap(7.0)  # the run's first call: loaded from the helper's cache entry
st = dynamics._wrap.stats
print(json.dumps({"before": before, "started": started, "after": after, "again": again,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
"""


def _child(tmp_path, manifest: Path, **env) -> dict:
    e = {k: v for k, v in os.environ.items() if k != _precompile.ENV}
    e.update(NUMBA_CACHE_DIR=str(tmp_path / "cache"), **env)
    res = subprocess.run([sys.executable, "-c", CHILD, str(manifest)], env=e, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_the_helper_fills_the_cache_that_the_run_then_loads(tmp_path):
    m = tmp_path / "first_calls.txt"
    m.write_text("# one small kernel\nairspace.kernels.dynamics:_wrap (float64,)\n")
    got = _child(tmp_path, m)
    assert got == {"before": True, "started": True, "after": False, "again": False,
                   "hits": 1, "misses": 0}  # fmt: skip


def test_the_helper_is_not_started_when_switched_off(tmp_path):
    m = tmp_path / "first_calls.txt"
    m.write_text("airspace.kernels.dynamics:_wrap (float64,)\n")
    got = _child(tmp_path, m, AIRSPACE_PRECOMPILE="0")
    assert got == {"before": True, "started": False, "after": True, "again": False,
                   "hits": 0, "misses": 1}  # fmt: skip


def test_a_manifest_line_that_names_nothing_is_passed_over_and_a_failure_remembered(tmp_path):
    m = tmp_path / "first_calls.txt"
    m.write_text("airspace.kernels.dynamics:no_such_kernel (float64,)\n"
                 "airspace.kernels.dynamics:_wrap (float64,)\n"
                 "airspace.kernels.dynamics:_wrap (float64, float64)\n"
                 "airspace.kernels.dynamics:_wrap (not a type\n")  # fmt: skip
    # the kernel that exists is compiled; the line whose types it does not take fails once and
    # is remembered, so no helper is started for it again
    got = _child(tmp_path, m)
    assert got == {"before": True, "started": True, "after": False, "again": False,
                   "hits": 1, "misses": 0}  # fmt: skip
    memo = list((tmp_path / "cache").glob("precompile-failed-*.txt"))
    assert len(memo) == 1
    assert memo[0].read_text().splitlines() == [
        "airspace.kernels.dynamics:_wrap (float64, float64)",
        "airspace.kernels.dynamics:no_such_kernel (float64,)",
    ]


def test_the_switch_and_the_core_count(monkeypatch):
    for off in ("0", "no", "Off", "false"):
        monkeypatch.setenv(_precompile.ENV, off)
        assert not _precompile.enabled()
        assert _precompile.start() is None
    monkeypatch.setenv(_precompile.ENV, "1")
    assert _precompile.enabled()
    assert 1 <= _precompile.cores() <= (os.cpu_count() or 1)
    monkeypatch.setattr(_precompile, "cores", lambda: 1)
    assert _precompile.start() is None  # one core: the helper would only compete with the run


def test_the_manifest_is_package_data():
    # a wheel or a plain ``pip install .`` carries the manifest next to the kernels
    import tomllib

    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    declared = data["tool"]["setuptools"]["package-data"]["airspace.kernels"]
    assert _precompile.MANIFEST.name in declared
    assert _precompile.MANIFEST.parent == ROOT / "airspace" / "kernels"
