"""Config errors (file:line:col: path: message, exit 2, no traceback), CLI, atomic results."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from airspace.cli import app
from airspace.config import schema
from airspace.errors import ConfigError

LINE = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): (?P<path>[\w.()]+): (?P<msg>.+)$")


def _error(tmp_path: Path, text: str, overrides=()) -> re.Match:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        schema.load(p, list(overrides))
    first = str(exc.value).splitlines()[0]
    m = LINE.match(first)
    assert m, first
    assert m["file"] == str(p)
    return m


def test_unknown_key_names_place_and_suggests(tmp_path):
    m = _error(tmp_path, "run:\n  duration_s: 10\n  sed: 3\n")
    assert (m["line"], m["col"], m["path"]) == ("3", "3", "run.sed")
    assert "did you mean 'seed'?" in m["msg"]


def test_wrong_value_points_at_the_field(tmp_path):
    text = "fleets:\n  - name: a\n    count: -4\n"
    m = _error(tmp_path, text)
    assert (m["line"], m["path"]) == ("3", "fleets.0.count")
    assert "greater than or equal to 0" in m["msg"]


def test_unknown_plugin_is_a_config_error_with_suggestion(tmp_path):
    m = _error(tmp_path, "fleets:\n  - name: a\n    count: 1\n    guidance: nonee\n")
    assert m["path"] == "fleets.0.guidance"
    assert "did you mean 'none'" in m["msg"]


def test_plugin_params_are_validated_by_the_plugin(tmp_path):
    text = "fleets:\n  - name: a\n    count: 1\n    guidance: none\n    guidance_params: {x: 1}\n"
    m = _error(tmp_path, text)
    assert m["path"] == "fleets.0.guidance_params.x"
    assert (m["line"], m["msg"].startswith("unknown key")) == ("5", True)


def test_yaml_syntax_error_has_position(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("run:\n  seed: [1, 2\n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(p))}:\d+:\d+: YAML syntax"):
        schema.load(p)


def test_set_override_is_marked(tmp_path):
    p = tmp_path / "ok.yaml"
    p.write_text("run: {duration_s: 10}\n")
    with pytest.raises(ConfigError, match=r"^--set: run.dt_s: "):
        schema.load(p, ["run.dt_s=-1"])
    assert schema.load(p, ["run.seed=9"]).scenario.run.seed == 9


def test_cli_config_error_exits_2_without_traceback(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("run:\n  duration_z: 1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "airspace.cli", "run", str(p)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert re.search(rf"{re.escape(str(p))}:2:3: run.duration_z: unknown key", proc.stderr)
    r = CliRunner().invoke(app, ["validate", str(p)])
    assert r.exit_code == 2


def test_cli_json_summary(head_on, tmp_path):
    out = tmp_path / "o"
    r = CliRunner().invoke(
        app, ["run", str(head_on), "--duration", "20", "--out", str(out), "--json"]
    )
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    for key in (
        "out_dir",
        "agents",
        "flight_hours",
        "los_events",
        "nmac_events",
        "collisions",
        "sim_seconds",
        "wall_seconds",
        "realtime_factor",
    ):
        assert key in doc
    assert doc["agents"] == 2 and doc["sim_seconds"] == pytest.approx(20.0)
    assert doc["flight_hours"] == pytest.approx(2 * 20.0 / 3600, rel=1e-6)


def test_cli_help_and_validate(head_on):
    r = CliRunner().invoke(app, ["--help"])
    assert r.exit_code == 0 and "run" in r.stdout and "validate" in r.stdout
    r = CliRunner().invoke(app, ["validate", str(head_on)])
    assert r.exit_code == 0 and "config sha256" in r.stdout


def _running(out: Path) -> bool:
    try:
        return json.loads((out / "manifest.json").read_text())["status"] == "running"
    except (OSError, ValueError, KeyError):
        return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_interrupted_run_leaves_no_complete_looking_table(head_on, tmp_path, sig):
    out = tmp_path / "o"
    cmd = [
        sys.executable,
        "-m",
        "airspace.cli",
        "run",
        str(head_on),
        "--duration",
        "100000",
        "--out",
        str(out),
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not _running(out) and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    os.kill(proc.pid, sig)
    proc.wait(timeout=60)
    assert not (out / "trajectories.parquet").exists()
    assert not (out / "events.parquet").exists()
    man = json.loads((out / "manifest.json").read_text())
    if sig == signal.SIGTERM:
        assert proc.returncode == 128 + signal.SIGTERM  # 143, the shell convention
        assert man["status"] == "interrupted"
        # what was computed is kept, under names that cannot pass for complete tables
        for name in ("trajectories", "events", "agents", "encounters"):
            assert (out / f"{name}.parquet.partial").exists(), name
    else:
        assert man["status"] == "running"  # the manifest never claims completion


@pytest.mark.parametrize(
    ("text", "line", "path", "msg"),
    [
        ("run: {duration_s: 1e400}\n", "1", "run.duration_s", "finite number"),
        ("separation: {horizontal_m: .inf}\n", "1", "separation.horizontal_m", "finite"),
        ("run: {dt_s: 0.3, record_every_s: 0.9}\nrates: {sense_every_s: 0.5}\n", "2",
         "rates.sense_every_s", "not a multiple of run.dt_s"),
        ("fleets:\n  - name: a\n    aircraft: ec13\n", "3", "fleets.0.aircraft",
         "did you mean 'ec135'"),
        ("fleets:\n  - name: a\n    routes: {kind: random, cruise_speed_mps: 500}\n", "3",
         "fleets.0.routes.cruise_speed_mps", "exceeds"),
        ("city: {kind: procedurall}\n", "1", "city.kind", "did you mean 'procedural'"),
        ("city:\n  kind: procedural\n  hospitls: 5\n", "3", "city.hospitls",
         "did you mean 'hospitals'"),
        ("", "1", "(top)", "the file is empty"),
    ],
)  # fmt: skip
def test_config_errors_found_before_running(tmp_path, text, line, path, msg):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    r = CliRunner().invoke(app, ["validate", str(p)])
    assert r.exit_code == 2
    first = r.output.strip().splitlines()[0]
    m = LINE.match(first)
    assert m, first
    assert (m["line"], m["path"]) == (line, path), first
    assert msg in m["msg"]


def test_validate_builds_the_world_and_locates_a_missing_asset(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text("city: {kind: geojson, path: nothere.geojson}\n")
    r = CliRunner().invoke(app, ["validate", str(p)])
    assert r.exit_code == 2
    assert re.match(rf"{re.escape(str(p))}:1:\d+: city.path: .*not found", r.output.strip())


def test_out_must_be_a_folder(head_on, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    r = CliRunner().invoke(app, ["run", str(head_on), "--out", str(f), "--quiet"])
    assert r.exit_code == 2
    assert "is a file" in r.output
