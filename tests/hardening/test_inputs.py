"""Bad scenario files and values: one located line each, never a traceback or a hang."""

from __future__ import annotations

import os
import re
from pathlib import Path

import fuzzlib
import pytest
from hypothesis import HealthCheck, given, settings
from typer.testing import CliRunner

from airspace.cli import app
from airspace.config import schema, yamlio
from airspace.errors import ConfigError

EXAMPLES = int(os.environ.get("AIRSPACE_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=EXAMPLES, deadline=5000, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])  # fmt: skip


def _error(path: Path, overrides=()) -> str:
    with pytest.raises(ConfigError) as exc:
        schema.load(path, list(overrides))
    msg = str(exc.value)
    assert not fuzzlib.error_lines_ok(msg), msg
    return msg


# ------------------------------------------------------------------ YAML oddities, one by one

BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(9)
)

YAML_CASES = [
    # (file bytes, expected "line:col" of the error, words the message must contain)
    ("bomb", BOMB.encode(), None, "alias"),
    ("binary", bytes(range(256)), "1:1", "NUL"),
    ("latin1", "description: caf\xe9\n".encode("latin-1"), "1:17", "UTF-8"),
    ("utf16", "description: x\n".encode("utf-16"), "1:1", "UTF-16"),
    ("nul", b"run:\n  seed: 1\x00\n", "2:10", "NUL"),
    ("deep", ("a: " + "[" * 5000 + "]" * 5000 + "\n").encode(), "1:", "nesting"),
    (
        "deep_map",
        ("a:\n" + "".join("  " * k + f"k{k}:\n" for k in range(1, 200))).encode(),
        None,
        "nesting",
    ),
    ("self_alias", b"a: &a [*a]\n", "1:4", "alias"),
    ("self_alias_map", b"a: &a {b: *a}\n", None, "alias"),
    ("complex_key", b"? [a, b]\n: 1\n", "1:3", "key"),
    ("python_name", b"run: !!python/name:os.system\n", "1:6", "tag"),
    ("python_apply", b"run: !!python/object/apply:os.system [ls]\n", "1:6", "tag"),
    ("custom_tag", b"run: !custom x\n", "1:6", "tag"),
    ("bad_date", b"run: {seed: !!timestamp 2026-02-30}\n", "1:13", "tag"),
    ("int_abc", b"run: {seed: !!int abc}\n", "1:13", "int"),
    ("long_int", ("run: {seed: " + "9" * 5000 + "}\n").encode(), "1:13", "digits"),
    ("binary_junk", b"description: !!binary '@@@'\n", "1:14", "!!binary"),
    ("binary_ok", b"description: !!binary aGVsbG8=\n", "1:14", "!!binary"),
    ("two_docs", b"run: {}\n---\nrun: {}\n", "2:1", "YAML syntax"),
    ("control_char", b"description: a\x07b\n", "1:15", "not allowed"),
    ("merge_key", b"base: &b {seed: 1}\nrun:\n  <<: *b\n", "3:3", "merge"),
    ("undefined_alias", b"run: *nope\n", "1:6", "YAML syntax"),
    ("too_big", b"description: " + b"x" * (yamlio.MAX_BYTES + 10) + b"\n", "1:1", "MiB"),
    ("list_top", b"- a\n- b\n", "1:1", "mapping"),
    ("empty", b"", "1:1", "empty"),
]


@pytest.mark.parametrize(
    ("name", "data", "pos", "word"), YAML_CASES, ids=[c[0] for c in YAML_CASES]
)
def test_yaml_oddity_is_one_located_line(tmp_path, name, data, pos, word):
    p = tmp_path / f"{name}.yaml"
    p.write_bytes(data)
    msg = _error(p)
    assert len(msg.splitlines()) == 1, msg
    if pos is not None:
        assert msg.startswith(f"{p}:{pos}"), msg
    assert word.lower() in msg.lower(), msg


def test_date_like_text_stays_text(tmp_path):
    p = tmp_path / "d.yaml"
    p.write_text("description: 2026-02-30\n")  # not a timestamp: a plain string
    assert schema.load(p).scenario.description == "2026-02-30"


@pytest.mark.parametrize("case", ["bomb", "deep"])
def test_bombs_do_not_hang_validate(tmp_path, case):
    data = dict((c[0], c[1]) for c in YAML_CASES)[case]
    p = tmp_path / "x.yaml"
    p.write_bytes(data)
    r = fuzzlib.cli(["validate", str(p)], timeout=60)
    assert r.returncode == 2, r.stderr
    assert not fuzzlib.error_lines_ok(r.stderr), r.stderr


# ------------------------------------------------------------- nonsense values, field by field

VALUE_CASES = [
    # (base, overrides, location the message must name, words)
    ("head_on", ["fleets.0.count=1.0e9"], "fleets.0.count", "less than"),
    ("head_on", ["fleets.1.count=1.0e30"], "fleets.1.count", "larger than"),
    ("head_on", ["fleets.0.count=.inf"], "fleets.0.count", "finite"),
    ("small_city", ["city.extent_m=[1.0e7, 1.0e7]"], "city.extent_m.0", "less than"),
    ("small_city", ["city.extent_m=[-5, 100]"], "city.extent_m.0", "greater than"),
    ("small_city", ["city.extent_m=[1.0e30, 100]"], "city.extent_m.0", "larger than"),
    ("small_city", ["city.block_m=0.01"], "city.block_m", "greater than"),
    ("small_city", ["city.hospitals=1000000"], "city.hospitals", "1000"),
    ("head_on", ["run.dt_s=1.0e-9"], "run.dt_s", "greater than"),
    ("head_on", ["run.duration_s=1.0e12"], "run.duration_s", "larger than"),
    ("head_on", ["run.duration_s=1.0e8"], "run.duration_s", "less than"),
    ("head_on", ["separation.lookahead_s=1.0e12"], "separation.lookahead_s", "larger than"),
    ("head_on", ["separation.lookahead_s=1.0e5"], "separation.lookahead_s", "less than"),
    ("head_on", ["city={kind: mesh, path: x.obj, units: 1.0e300}"], "city.units", "larger"),
    ("head_on", ["city={kind: mesh, path: x.obj, units: 1.0e5}"], "city.units", "less than"),
    ("boxes", ["city.boxes.0.center_m=[1.0e30, 0]"], "city.boxes.0.center_m.0", "larger"),
    ("boxes", ["city.boxes.0.center_m=[1.0e7, 0]"], "city.boxes.0.center_m.0", "less than"),
    ("head_on", ["run.seed=-1"], "run.seed", "greater than"),
    ("head_on", ["run.seed.x=1"], "run.seed", "not a mapping"),
    (
        "head_on",
        ["fleets.0.routes.start_speed_mps=1.0e300"],
        "fleets.0.routes.start_speed_mps",
        "larger",
    ),
    (
        "head_on",
        ["fleets.0.routes.start_speed_mps=600"],
        "fleets.0.routes.start_speed_mps",
        "less than",
    ),
    (
        "head_on",
        ["fleets.0.guidance_params.wall_corner_m=[.inf, 0]"],
        "fleets.0.guidance_params.wall_corner_m.0",
        "finite",
    ),
    (
        "head_on",
        ["fleets.0.guidance_params.wall_corner_m=[1.0e30, 0]"],
        "fleets.0.guidance_params.wall_corner_m.0",
        "larger",
    ),
    (
        "head_on",
        ["aircraft_types.ec135.v_max_mps=1.0e6"],
        "aircraft_types.ec135.v_max_mps",
        "less than",
    ),
    # the cost estimate: each limit names the field to change and the override
    (
        "head_on",
        ["fleets.0.count=500000", "run.duration_s=100000"],
        "fleets.0.count",
        "agent-steps",
    ),
    (
        "head_on",
        ["run.duration_s=1.0e7", "run.dt_s=0.001", "run.record_every_s=1000"],
        "run.dt_s",
        "steps",
    ),
    (
        "small_city",
        ["city.extent_m=[200000, 200000]", "city.block_m=1", "city.street_m=1"],
        "city.block_m",
        "buildings",
    ),
]


@pytest.mark.parametrize(("base", "overrides", "loc", "word"), VALUE_CASES,
                         ids=[" ".join(c[1])[:60] for c in VALUE_CASES])  # fmt: skip
def test_nonsense_value_names_the_field(scenario, base, overrides, loc, word):
    msg = _error(scenario(base), overrides)
    assert re.search(rf"^(\S+:\d+:\d+|--set): {re.escape(loc)}\b", msg, re.M), msg
    assert word in msg, msg


def test_cost_limit_has_an_explicit_override(scenario, tmp_path):
    big = ["fleets.0.count=500000", "run.duration_s=100000"]
    p = scenario("head_on")
    msg = _error(p, big)
    assert "run.allow_large: true" in msg and "--force-large" in msg
    assert schema.load(p, [*big, "run.allow_large=true"]).scenario.run.allow_large
    r = CliRunner().invoke(app, ["validate", str(p), *sum((["--set", o] for o in big), []),
                                 "--force-large", "--set", "run.duration_s=30"])  # fmt: skip
    assert r.exit_code == 0, r.output


def test_agents_beyond_any_fleet_is_located_at_the_option(scenario):
    r = CliRunner().invoke(app, ["run", str(scenario("small_city")), "--agents", "1000000000"])
    assert r.exit_code == 2
    assert r.output.strip().startswith("--agents: fleets.0.count:"), r.output


def test_estimate_matches_the_scenario(scenario):
    c = schema.estimate_cost(schema.load(scenario("head_on")).scenario)
    assert c["agents"] == 2 and c["steps"] == pytest.approx(200)
    assert c["agent_steps"] == pytest.approx(400)
    assert c["trajectory_rows"] == pytest.approx(2 * 20 / 0.5)


def test_shipped_worlds_stay_within_the_limits():
    for p in sorted((fuzzlib.ROOT / "worlds").glob("*.yaml")):
        assert fuzzlib.load_contract(p) == "ok", p
    # the README's large example: 10,000 aircraft in the city world
    assert fuzzlib.load_contract(fuzzlib.ROOT / "worlds" / "city.yaml",
                                 [("fleets.0.count=10000", "--agents")]) == "ok"  # fmt: skip


# ------------------------------------------------------------------------------ fuzzing


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@FUZZ
@given(data=fuzzlib.st.data())
def test_fuzz_raw_and_hostile_yaml(fuzz_dir, data):
    raw = data.draw(fuzzlib.yaml_texts(fuzz_dir))
    p = fuzz_dir / "raw.yaml"
    p.write_bytes(raw)
    fuzzlib.load_contract(p)


@FUZZ
@given(data=fuzzlib.st.data())
def test_fuzz_scenario_schema(fuzz_dir, data):
    doc = data.draw(fuzzlib.scenario_docs(fuzz_dir))
    p = fuzz_dir / "scn.yaml"
    p.write_text(fuzzlib.dump(doc))
    if fuzzlib.load_contract(p) == "ok":  # accepted: then it is within the cost limits
        c = schema.estimate_cost(schema.load(p).scenario)
        assert c["agent_steps"] <= schema.COST_LIMITS["agent_steps"]
        assert c["steps"] <= schema.COST_LIMITS["steps"]


@FUZZ
@given(key=fuzzlib.st.text(max_size=30), value=fuzzlib.st.text(max_size=30))
def test_fuzz_set_overrides(fuzz_dir, key, value):
    p = fuzz_dir / "base.yaml"
    if not p.exists():
        p.write_text(fuzzlib.HEAD_ON)
    fuzzlib.load_contract(p, [f"{key}={value}"])
