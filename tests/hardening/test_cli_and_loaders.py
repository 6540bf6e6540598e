"""Command-line edges and hostile world files (GeoJSON, OBJ): one located line, exit 2."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import fuzzlib
import pytest
from typer.testing import CliRunner

from airspace import runner
from airspace.cli import app
from airspace.config import schema

runner_ = CliRunner()


def _exit2(args: list[str]) -> str:
    r = runner_.invoke(app, args)
    assert r.exit_code == 2, (r.exit_code, r.output, r.exception)
    assert not fuzzlib.error_lines_ok(r.output), r.output
    return r.output


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Path:
    """One complete run of the head-on scenario (shared by the read-side tests)."""
    d = tmp_path_factory.mktemp("run")
    p = d / "scn.yaml"
    p.write_text(fuzzlib.HEAD_ON)
    out = d / "out"
    assert runner.run(schema.load(p), out).status == "complete"
    assert not fuzzlib.truthful(out, {"complete"})
    return out


def _copy_run(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


# ------------------------------------------------------------------------------ CLI edges


def test_plot_and_export_on_a_manifest_that_is_not_json(done_run, tmp_path):
    d = _copy_run(done_run, tmp_path / "r")
    (d / "manifest.json").write_text('{"status": "complete",\n  oops}')
    for cmd in ("plot", "export"):
        out = _exit2([cmd, str(d)])
        assert out.startswith(f"{d / 'manifest.json'}:2:3: "), out


def test_plot_and_export_on_an_empty_manifest(done_run, tmp_path):
    d = _copy_run(done_run, tmp_path / "r")
    (d / "manifest.json").write_text("{}")
    for cmd in ("plot", "export"):
        assert "not the manifest" in _exit2([cmd, str(d)])
    (d / "manifest.json").write_text("[1, 2]")
    assert "not the manifest" in _exit2(["export", str(d)])


def test_export_on_a_truncated_parquet(done_run, tmp_path):
    d = _copy_run(done_run, tmp_path / "r")
    t = d / "trajectories.parquet"
    t.write_bytes(t.read_bytes()[: t.stat().st_size // 2])
    out = _exit2(["export", str(d)])
    assert out.startswith(f"{t}:1:1: ") and "Parquet" in out


def test_export_with_a_bad_epoch(done_run):
    out = _exit2(["export", str(done_run), "--epoch", "yesterday"])
    assert out.startswith("--epoch: ")


def test_export_and_plot_write_where_they_say(done_run, tmp_path):
    r = runner_.invoke(app, ["export", str(done_run), "--out", str(tmp_path / "t.parquet")])
    assert r.exit_code == 0 and Path(r.stdout.strip()) == tmp_path / "t.parquet"
    assert not fuzzlib.tables_ok(tmp_path)
    folder = tmp_path / "pngs"
    folder.mkdir()
    r = runner_.invoke(app, ["plot", str(done_run), "--out", str(folder)])
    assert r.exit_code == 0, r.output
    printed = Path(r.stdout.strip().splitlines()[-1])
    assert printed == folder / "plot.png" and printed.is_file()
    assert _exit2(["plot", str(done_run), "--out", str(tmp_path / "x.jpg")]).startswith("--out ")
    assert _exit2(["export", str(done_run), "--out", str(folder)]).startswith("--out: ")


def test_world_export_into_a_folder(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(fuzzlib.BOXES)
    assert _exit2(["world", "export", str(p), "--glb", str(tmp_path)]).startswith("--glb: ")
    r = runner_.invoke(app, ["world", "export", str(p), "--glb", str(tmp_path / "c.glb")])
    assert r.exit_code == 0 and (tmp_path / "c.glb").stat().st_size > 100


def test_compare_with_no_plugin_named(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(fuzzlib.HEAD_ON)
    for g in (",", " , ,", ""):
        assert _exit2(["compare", str(p), "--guidance", g]).startswith("--guidance: ")


def test_run_out_paths_that_cannot_be_folders(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(fuzzlib.HEAD_ON)
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "file", tmp_path / "file" / "x", Path("/proc/airspace-x")):
        assert _exit2(["run", str(p), "--out", str(out), "-q"]).startswith(f"--out {out}: ")


@pytest.mark.parametrize("args", [
    ["run"], ["run", "W", "--agents", "-5"], ["run", "W", "--bogus"], ["run", "W", "--duration",
    "abc"], ["run", "W", "--agents", "1e3"], ["compare", "W", "--seeds", "0"],
    ["run", "W", "--set"], ["export"],
], ids=lambda a: " ".join(a))  # fmt: skip
def test_usage_errors_are_one_option_line(args, tmp_path, capsys, monkeypatch):
    p = tmp_path / "w.yaml"
    p.write_text(fuzzlib.HEAD_ON)
    from airspace import cli

    monkeypatch.setattr(sys, "argv", ["airspace", *[str(p) if a == "W" else a for a in args]])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert not fuzzlib.error_lines_ok(err) and len(err.strip().splitlines()) == 1, err


def test_numba_cache_falls_back_with_one_warning(tmp_path):
    (tmp_path / "file").write_text("x")
    code = ("import airspace, os, numba\n"
            "from numba.core import config\n"
            "print(os.environ['NUMBA_CACHE_DIR'])\n"
            "print(config.CACHE_DIR)\n")  # fmt: skip
    import subprocess

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "file" / "cache"),
           "XDG_CACHE_HOME": str(tmp_path / "xdg")}  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    warnings = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warnings) == 1 and warnings[0].startswith("numba cache: "), r.stderr
    chosen = str(tmp_path / "xdg" / "airspace" / "numba")
    assert r.stdout.split() == [chosen, chosen]


def test_numba_cache_choice_when_the_install_is_read_only(monkeypatch, tmp_path):
    from airspace import _jit_cache, _numba_cache

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    install = Path(_numba_cache.__file__).parent
    real = _numba_cache.writable
    from numba.core import config

    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)
    # read-only install, writable user folder: the user folder serves, nothing is redirected
    monkeypatch.setattr(
        _numba_cache, "writable", lambda d: not str(d).startswith(str(install)) and real(d)
    )
    assert _numba_cache.ensure() is None
    assert "NUMBA_CACHE_DIR" not in os.environ
    assert _jit_cache.cache_root() == str(tmp_path / "xdg" / "airspace" / "numba")
    # neither writable: a fallback folder outside both is chosen and numba is pointed at it
    user = _jit_cache.cache_root()
    monkeypatch.setattr(
        _numba_cache, "writable",
        lambda d: not str(d).startswith((str(install), user)) and real(d),
    )  # fmt: skip
    chosen = _numba_cache.ensure()
    assert chosen is not None and not chosen.startswith((str(install), user))
    assert os.environ["NUMBA_CACHE_DIR"] == chosen == config.CACHE_DIR


# --------------------------------------------------------------------------- world files

SQ = [[24.94, 60.17], [24.9402, 60.17], [24.9402, 60.1702], [24.94, 60.1702], [24.94, 60.17]]


def _geojson_world(tmp_path: Path, features, text: str | None = None) -> Path:
    gj = tmp_path / "b.geojson"
    gj.write_text(text if text is not None else json.dumps(
        {"type": "FeatureCollection", "features": features}))  # fmt: skip
    p = tmp_path / "w.yaml"
    p.write_text(
        "city:\n  kind: geojson\n  path: b.geojson\n"
        "  origin: {lat_deg: 60.17, lon_deg: 24.94}\nfleets: [{name: a, count: 1}]\n"
    )
    return p


def _feature(coords, props=None, kind="Polygon"):
    return {"type": "Feature", "properties": {"height_m": 20} if props is None else props,
            "geometry": {"type": kind, "coordinates": coords}}  # fmt: skip


@pytest.mark.parametrize(("coords", "word"), [
    ([[[1e6, 60], [1e6, 60.1], [1e6 + 1, 60], [1e6, 60]]], "longitude"),
    ([[[24, 95], [24.1, 95], [24.1, 95.1], [24, 95]]], "latitude"),
], ids=["lon_1e6", "lat_95"])  # fmt: skip
def test_geojson_positions_off_the_globe_are_rejected(tmp_path, coords, word):
    p = _geojson_world(tmp_path, [_feature(coords)])
    out = _exit2(["world", "info", str(p)])
    assert out.startswith(f"{p}:3:3: city.path: ") and "features[0]" in out and word in out
    assert _exit2(["validate", str(p)]).startswith(f"{p}:3:3: city.path: ")


@pytest.mark.parametrize(
    ("feature", "why"),
    [
        (_feature([[]]), "empty ring"),
        (_feature([]), "empty polygon"),
        (_feature([[[24.94, 60.17], [24.95, 60.17], [24.94, 60.17]]]), "fewer than 4"),
        (
            _feature([[[-180, -89], [180, -89], [180, 89], [-180, 89], [-180, -89]]]),
            "half the globe",
        ),
        (_feature([[[-100, 40], [-100.01, 40], [-100.01, 40.01], [-100, 40]]]), "from the city"),
        (_feature("abc"), "malformed"),
        (_feature([[["a", "b"], [1, 2], [3, 4], [1, 2]]]), "malformed"),
    ],
    ids=["empty_ring", "empty_polygon", "short_ring", "globe", "far", "not_list", "strings"],
)
def test_geojson_bad_features_are_counted_and_reported(tmp_path, feature, why, caplog):
    p = _geojson_world(tmp_path, [feature, _feature([SQ])])
    from airspace.city.loader import load_city

    with caplog.at_level("WARNING"):
        city = load_city(p)
    assert city.building_count == 1  # the good one
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert "skipped 1 features" in msg and why in msg, msg


def test_geojson_non_object_properties_and_deep_nesting(tmp_path, caplog):
    p = _geojson_world(tmp_path, [_feature([SQ], props=[1, 2])])
    from airspace.city.loader import load_city

    with caplog.at_level("WARNING"):
        assert load_city(p).building_count == 1
    assert "properties not an object" in caplog.text
    p = _geojson_world(tmp_path, None, text="[" * 100_000 + "]" * 100_000)
    assert "nested too deeply" in _exit2(["world", "info", str(p)])


def test_obj_mesh_far_from_the_origin(tmp_path):
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1e7 0 0\nv 0 1e7 10\nf 1 2 3\n")
    p = tmp_path / "w.yaml"
    p.write_text("city: {kind: mesh, path: m.obj}\nfleets: [{name: a, count: 1}]\n")
    out = _exit2(["validate", str(p)])
    assert out.startswith(f"{p}:1:") and "city.units" in out and "1e+07" in out
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 10 0 0\nv 0 10 10\nf 1 2 3\n")
    p.write_text("city: {kind: mesh, path: m.obj, units: 1.0e300}\n")
    assert "city.units" in _exit2(["validate", str(p)])
