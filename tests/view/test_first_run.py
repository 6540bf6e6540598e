"""What a run says about itself: compile and build times apart, guidance, rates, defaults."""

from __future__ import annotations

import json

import numba
import pytest
from typer.testing import CliRunner

from airspace import cli, runner
from airspace.cli import app


def test_summary_splits_build_compile_and_stepping(run_dir):
    man = json.loads((run_dir / "manifest.json").read_text())
    s = man["summary"]
    assert man["build_s"] == s["build_seconds"] > 0
    assert man["compile_s"] == s["compile_seconds"] >= 0
    stepping = s["sim_seconds"] / s["realtime_factor"]
    # the factor's wall time is what remains of the run after build and compile (and writing)
    assert stepping <= s["wall_seconds"] - s["build_seconds"] - s["compile_seconds"] + 1e-3
    assert s["guidance_by_fleet"] == {"traffic": "avoidance", "east": "none", "west": "none"}
    fh = s["flight_hours"]
    assert s["los_per_flight_hour"] == pytest.approx(s["los_events"] / fh)
    assert s["nmac_per_flight_hour"] == pytest.approx(s["nmac_events"] / fh)
    assert s["collisions_per_flight_hour"] == pytest.approx(s["collisions"] / fh)


def test_compile_timer_counts_a_fresh_compile_once():
    @numba.njit(cache=False)
    def f(x):
        return x * 2 + 1

    timer = runner._CompileTimer()
    with timer:
        f(3)
    first = timer.seconds
    assert first > 0
    with timer:
        f(4)  # compiled already: nothing more
    assert timer.seconds == first
    f(5.0)  # outside: a new signature compiles, not counted
    assert timer.seconds == first


def test_cold_cache_is_detected_from_the_kernel_index(monkeypatch):
    from airspace.kernels import dynamics

    assert isinstance(cli._kernels_cold(), bool)  # reads the index, never raises
    disp = dynamics.integrate
    cache_file = disp._cache._cache_file
    monkeypatch.setattr(cache_file, "_load_index", lambda: {})
    assert cli._kernels_cold() is True
    monkeypatch.setattr(cache_file, "_load_index", lambda: {"sig": "entry"})
    for f in vars(dynamics).values():
        cf = getattr(getattr(f, "_cache", None), "_cache_file", None)
        if cf is not None:
            monkeypatch.setattr(cf, "_load_index", lambda: {"sig": "entry"})
    assert cli._kernels_cold() is False


def test_cli_prints_the_compile_notice_and_the_split(small_scenario, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "_kernels_cold", lambda: True)
    res = CliRunner().invoke(app, ["run", str(small_scenario), "--out", str(tmp_path / "r"),
                                   "--duration", "5"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "compiling kernels (first run only, about half a minute)" in res.stderr
    for row in ("guidance", "traffic: avoidance; east: none; west: none", "per flight hour",
                "world build", "kernel compile and load", "(stepping only)"):  # fmt: skip
        assert row in res.stderr, row
    monkeypatch.setattr(cli, "_kernels_cold", lambda: False)
    res = CliRunner().invoke(app, ["run", str(small_scenario), "--out", str(tmp_path / "r"),
                                   "--duration", "5", "--quiet"])  # fmt: skip
    assert "compiling kernels" not in res.stderr


def test_a_scenario_without_fleets_says_what_it_flies(tmp_path):
    p = tmp_path / "bare.yaml"
    p.write_text("city: {kind: none, extent_m: [3000, 3000]}\nrun: {duration_s: 2}\n")
    res = CliRunner().invoke(app, ["run", str(p), "--out", str(tmp_path / "r"), "--json"])
    assert res.exit_code == 0, res.output
    assert "has no `fleets:`; flying the default fleet 'traffic': 200 x ec135, guidance none" \
        in res.stderr
    assert json.loads(res.stdout)["guidance_by_fleet"] == {"traffic": "none"}
