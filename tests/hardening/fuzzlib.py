"""The contract every input and fault must meet, and hypothesis strategies that attack it.

Shared by the default test run (``tests/hardening``, a few examples each) and the long fuzz
budget (``tools/fuzz.py --examples N``).

The contract:

* bad input: exit 2, every stderr line is ``file:line:col: path: message`` or
  ``--option: message`` (or ``WORD: message`` for a positional argument), no traceback;
* good input: exit 0 and every table under its final name reads back completely;
* nothing hangs past a bound (subprocess timeouts, hypothesis deadlines);
* the manifest's ``status`` tells the truth after signals and write errors.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]

#: one located error line
LINE = re.compile(r"^(?:\S+:\d+:\d+: \S.*|--?[a-zA-Z][\w-]*(?: \S+)?: \S.*|[A-Z][A-Z_]*: \S.*)$")
#: a run-failure line (exit 1)
FAIL_LINE = re.compile(r"^error: \S.*$")

HEAD_ON = """\
description: two helicopters head-on, no buildings
city: {kind: none, extent_m: [12000, 12000]}
run: {duration_s: 20, dt_s: 0.1, seed: 3, record_every_s: 0.5}
rates: {sense_every_s: 0.5, detect_every_s: 0.5, monitor_every_s: 0.1}
separation: {horizontal_m: 300, vertical_m: 60, lookahead_s: 60}
fleets:
  - name: east
    count: 1
    replace_on_arrival: false
    guidance: iafb
    routes:
      kind: explicit
      start_m: [-1000, 0, 200]
      start_speed_mps: 20
      waypoints: [[5000, 0, 200, 20]]
  - name: west
    count: 1
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [1000, 100, 200]
      start_speed_mps: 20
      start_heading_deg: 180
      waypoints: [[-5000, 100, 200, 20]]
"""

SMALL_CITY = """\
city:
  kind: procedural
  seed: 3
  extent_m: [1200, 1200]
  hospitals: 1
run: {duration_s: 10, dt_s: 0.1, seed: 5, record_every_s: 1.0}
fleets:
  - name: traffic
    count: 4
    guidance: avoidance
    routes: {kind: random, min_length_m: 300, max_length_m: 900, cruise_speed_mps: 40}
"""

BOXES = """\
city:
  kind: boxes
  extent_m: [3000, 3000]
  boxes:
    - {center_m: [0, 0], size_m: [50, 40], height_m: 80}
    - {center_m: [300, 200], size_m: [30, 30], height_m: 40, yaw_deg: 30}
run: {duration_s: 10, dt_s: 0.1, seed: 1, record_every_s: 1.0}
fleets:
  - {name: a, count: 3, routes: {kind: random, min_length_m: 300, max_length_m: 1000}}
"""

BASES = {"head_on": HEAD_ON, "small_city": SMALL_CITY, "boxes": BOXES}


# ------------------------------------------------------------------------------- contract


def error_lines_ok(text: str) -> list[str]:
    """The lines of ``text`` that break the one-located-line rule (empty: all fine)."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not _noise(ln)]
    bad = [ln for ln in lines if not LINE.match(ln)]
    if not lines:
        bad.append("(no error line at all)")
    if "Traceback" in text:
        bad.append("(a traceback)")
    return bad


def _noise(line: str) -> bool:
    # warnings that may precede an error (a GeoJSON feature count, the numba cache fallback)
    return line.startswith(("WARNING ", "numba cache: "))


def tables_ok(out: Path) -> list[str]:
    """Problems with the tables under their final names in ``out`` (empty: all complete)."""
    import pyarrow.parquet as pq

    problems = []
    for p in sorted(Path(out).glob("*.parquet")):
        try:
            meta = pq.read_metadata(p)
            t = pq.read_table(p)
        except Exception as exc:
            problems.append(f"{p.name}: does not read back: {exc}")
            continue
        if t.num_rows != meta.num_rows:
            problems.append(f"{p.name}: {t.num_rows} rows read, {meta.num_rows} in the footer")
    return problems


def manifest(out: Path) -> dict[str, Any]:
    return json.loads((Path(out) / "manifest.json").read_text())


def truthful(out: Path, expect: set[str]) -> list[str]:
    """The folder after a run: the manifest status is one of ``expect`` and matches the tables."""
    problems = tables_ok(out)
    mpath = Path(out) / "manifest.json"
    if not mpath.exists():
        return [*problems, "no manifest.json"]
    m = manifest(out)
    status = m.get("status")
    if status not in expect:
        problems.append(f"manifest status {status!r}, expected one of {sorted(expect)}")
    finals = sorted(p.name for p in Path(out).glob("*.parquet"))
    if status == "complete":
        missing = {"trajectories.parquet", "events.parquet", "agents.parquet",
                   "encounters.parquet"} - set(finals)  # fmt: skip
        if missing:
            problems.append(f"status complete but {sorted(missing)} missing")
    if status in ("interrupted", "failed", "complete") and m.get("tables") != finals:
        problems.append(f"manifest lists tables {m.get('tables')}, the folder has {finals}")
    return problems


def cli(args: list[str], *, timeout: float = 120, env: dict | None = None,
        cwd: Path | None = None, pre: str = "") -> subprocess.CompletedProcess:  # fmt: skip
    """``python -m airspace.cli ARGS`` in a subprocess, killed (and failed) past ``timeout``.

    ``pre`` is Python run first in the child (e.g. a monkeypatch that injects a fault).
    """
    code = f"{pre}\nimport sys\nsys.argv = ['airspace', *{args!r}]\nfrom airspace.cli import main\nmain()\n"
    e = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout, env=e, cwd=cwd)  # fmt: skip


def load_contract(path: Path, overrides=()) -> str:
    """Load a scenario in-process: ``'ok'``, or ``'error'`` when every line is located.

    Raises AssertionError when the contract breaks (any other exception, or a bad line).
    """
    from airspace.config import schema
    from airspace.errors import ConfigError

    try:
        schema.load(path, list(overrides))
    except ConfigError as exc:
        bad = error_lines_ok(str(exc))
        assert not bad, f"{path}: unlocated error lines {bad!r} in {str(exc)!r}"
        return "error"
    return "ok"


# ------------------------------------------------------------------------------- strategies

HOSTILE_SCALARS = [
    0,
    -1,
    1,
    2,
    7,
    0.5,
    1e-9,
    -1e-9,
    1e6,
    1e7,
    1e9,
    1e12,
    1e30,
    1e300,
    -1e300,
    10**40,
    2**63,
    -(2**63),
    math.inf,
    -math.inf,
    math.nan,
    True,
    False,
    None,
    "",
    "abc",
    "1e9",
    "0x10",
    [],
    {},
    [1, 2],
    [[]],
    {"a": 1},
    [1e30, 0],
    [math.inf, 0],
    [-1, -1],
    "2026-02-30",
]

numbers = st.one_of(
    st.sampled_from(HOSTILE_SCALARS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
)


def _leaves(d: Any, at: tuple = ()) -> list[tuple]:
    if isinstance(d, dict):
        out = [at] if at else []
        for k, v in d.items():
            out += _leaves(v, (*at, k))
        return out
    if isinstance(d, list):
        out = [at]
        for i, v in enumerate(d):
            out += _leaves(v, (*at, i))
        return out
    return [at]


def _set(d: Any, at: tuple, value: Any) -> None:
    for p in at[:-1]:
        d = d[p]
    if isinstance(d, list) and at[-1] >= len(d):
        d.append(value)
    else:
        d[at[-1]] = value


_RESOLVED: dict[str, dict] = {}


def resolved_dict(name: str, tmp: Path) -> dict:
    """Every field of base scenario ``name`` spelled out (plugin parameters included)."""
    if name not in _RESOLVED:
        from airspace.config import schema

        p = tmp / f"base_{name}.yaml"
        p.write_text(BASES[name])
        _RESOLVED[name] = schema.load(p).to_dict()
    return json.loads(json.dumps(_RESOLVED[name]))


@st.composite
def scenario_docs(draw, tmp: Path) -> dict:
    """A scenario with a few fields (anywhere in the schema) set to hostile values."""
    doc = resolved_dict(draw(st.sampled_from(sorted(BASES))), tmp)
    paths = _leaves(doc)
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.sampled_from(paths))
        if draw(st.integers(0, 9)) == 0:  # an unknown key next to a real one
            at = (*at[:-1], draw(st.sampled_from(["count ", "x", "kind", "0", "seed"])))
            try:
                _set(doc, at, draw(numbers))
            except (TypeError, KeyError, IndexError):
                pass
            continue
        try:
            _set(doc, at, draw(numbers))
        except (TypeError, KeyError, IndexError):
            pass
        paths = _leaves(doc)
    return doc


def dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=False)


FRAGMENTS = [
    "&a [*a]",
    "!!python/object/apply:os.system ['true']",
    "!!python/name:os.system",
    "!custom x",
    "? [a, b]\n: 1",
    "[" * 300,
    "]" * 3,
    "!!binary AAAA",
    "!!binary '@@'",
    "2026-02-30",
    "!!int abc",
    "9" * 5000,
    "\x00",
    "\t",
    "{",
    "*nope",
    "<<: {a: 1}",
    "!!set {a, b}",
    "%YAML 1.1\n---",
    "---\n---",
    "!!timestamp x",
    "!!float nan",
    "1e400",
    ".inf",
    "-.inf",
    "&x 1",
    "*x",
    "'unterminated",
    '"\\xZZ"',
    "\u2028",
    "\ufeff",
    "\x85",
    "a: b: c",
    "- - -",
    "run: {seed: -1}",
    "run: {seed: {x: 1}}",
    "fleets: [{count: 1e30}]",
    "city: {kind: mesh}",
    "city: {extent_m: [-5, 1e30]}",
    "fleets: 5",
    "run: []",
    "~: 1",
    "? \n: 2",
    "|\n x",
    ">-\n y",
]


@st.composite
def yaml_texts(draw, tmp: Path) -> bytes:
    """Hostile YAML: fragments spliced into a valid scenario, or raw bytes."""
    kind = draw(st.sampled_from(["splice", "fragments", "bytes", "bomb"]))
    if kind == "bytes":
        return draw(st.binary(max_size=600))
    if kind == "bomb":
        levels = draw(st.integers(2, 12))
        width = draw(st.integers(2, 12))
        lines = ["l0: &l0 [" + ", ".join(["x"] * width) + "]"]
        for k in range(1, levels):
            lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * width) + "]")
        return ("\n".join(lines) + "\n").encode()
    if kind == "fragments":
        parts = draw(st.lists(st.sampled_from(FRAGMENTS), min_size=1, max_size=6))
        sep = draw(st.sampled_from(["\n", " ", ": ", "\n  ", ", "]))
        return sep.join(parts).encode("utf-8", "surrogatepass")
    base = BASES[draw(st.sampled_from(sorted(BASES)))]
    pos = draw(st.integers(0, len(base)))
    frag = draw(st.one_of(st.sampled_from(FRAGMENTS), st.text(max_size=20)))
    cut = draw(st.integers(0, 5))
    text = base[:pos] + frag + base[pos + cut :]
    enc = draw(st.sampled_from(["utf-8", "utf-8", "utf-8", "latin-1", "utf-16"]))
    return text.encode(enc, "replace")
