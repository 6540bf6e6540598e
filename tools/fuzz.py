"""Long fuzz budget for the hardening contract (the default test run uses a few examples).

    python tools/fuzz.py --examples 500            # every class, 500 cases each
    python tools/fuzz.py --examples 50 --only run,signal

Classes of cases:

* ``yaml``: raw bytes and hostile YAML (tags, aliases, nesting, encodings), loaded in-process;
* ``schema``: valid scenarios with a few fields anywhere in the schema set to hostile values;
* ``set``: random ``--set KEY=VALUE`` overrides;
* ``cli``: random arguments to ``validate``, ``export``, ``plot``, ``world info`` (in-process);
* ``run``: accepted scenarios actually run in a subprocess (short duration) with a timeout;
* ``signal``: runs hit by SIGINT, SIGTERM or SIGKILL after a random delay.

Each case is classed as ``ok`` (accepted, and for runs: exit 0 with complete tables), ``error``
(rejected with located lines, exit 2) or ``bad`` (the contract broke: traceback, unlocated line,
hang past the bound, unreadable table, a manifest that lies). Bad cases are printed; the exit
code is 1 when there is any. The numbers go to stdout as one JSON object.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "hardening"))

import fuzzlib  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

COUNTS: dict[str, Counter] = {}
BAD: list[str] = []


def _record(cls: str, outcome: str, detail: str = "") -> None:
    COUNTS.setdefault(cls, Counter())[outcome] += 1
    if outcome == "bad":
        BAD.append(f"[{cls}] {detail}"[:2000])


def _settings(n: int):
    return settings(max_examples=n, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))  # fmt: skip


def _load_case(cls: str, path: Path, overrides=()) -> str | None:
    t0 = time.perf_counter()
    try:
        out = fuzzlib.load_contract(path, overrides)
    except AssertionError as exc:
        _record(cls, "bad", str(exc))
        return None
    except BaseException as exc:
        _record(cls, "bad", f"{path.read_bytes()[:300]!r}\n{traceback.format_exc()[-1500:]}")
        del exc
        return None
    if time.perf_counter() - t0 > 10.0:
        _record(cls, "bad", f"loading took {time.perf_counter() - t0:.1f} s")
        return None
    _record(cls, out)
    return out


def fuzz_yaml(n: int, tmp: Path) -> None:
    @_settings(n)
    @given(st.data())
    def case(data):
        p = tmp / "raw.yaml"
        p.write_bytes(data.draw(fuzzlib.yaml_texts(tmp)))
        _load_case("yaml", p)

    case()


ACCEPTED: list[str] = []


def fuzz_schema(n: int, tmp: Path) -> None:
    @_settings(n)
    @given(st.data())
    def case(data):
        text = fuzzlib.dump(data.draw(fuzzlib.scenario_docs(tmp)))
        p = tmp / "scn.yaml"
        p.write_text(text)
        if _load_case("schema", p) == "ok" and len(ACCEPTED) < 10_000:
            ACCEPTED.append(text)

    case()


def fuzz_set(n: int, tmp: Path) -> None:
    p = tmp / "base.yaml"
    p.write_text(fuzzlib.SMALL_CITY)
    keys = st.one_of(st.text(max_size=30), st.sampled_from(
        ["run.seed", "run.seed.x", "fleets.0.count", "fleets.5.count", "fleets.1", "city.kind",
         "city.extent_m.0", "fleets.0.routes.kind", "missions", "..", "a..b", "fleets.-1.count",
         "city.hospitals", "fleets.0.guidance_params.r0_m", "run"]))  # fmt: skip
    vals = st.one_of(st.text(max_size=30), st.sampled_from(
        ["1e9", "1.0e30", ".inf", "-1", "[1, 2]", "{a: 1}", "&a [*a]", "!!python/name:os.system",
         "[" * 100, "0x10", "~", "yes", "2026-01-01", "9" * 60]))  # fmt: skip

    @_settings(n)
    @given(keys, vals)
    def case(k, v):
        _load_case("set", p, [f"{k}={v}"])

    case()


def _cli_inprocess(args: list[str]) -> tuple[int, str]:
    from airspace import cli

    err = io.StringIO()
    old = sys.argv
    sys.argv = ["airspace", *args]
    code = 0
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            cli.main()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        sys.argv = old
    return code, err.getvalue()


def fuzz_cli(n: int, tmp: Path) -> None:
    from airspace import runner
    from airspace.config import schema

    scn = tmp / "cli.yaml"
    scn.write_text(fuzzlib.HEAD_ON)
    done = tmp / "cli_run"
    runner.run(schema.load(scn), done)
    bad_dir = tmp / "bad_run"
    bad_dir.mkdir(exist_ok=True)
    words = ["validate", "export", "plot", "world", "info", "export", str(scn), str(done),
             str(bad_dir), str(tmp / "nope"), "--set", "run.seed=1", "--epoch", "yesterday",
             "--out", str(tmp / "o.png"), str(tmp), "--glb", "-o", "--json", "--force-large",
             "--backend", "numpy", "x=y", "", "-", "--", "--help"]  # fmt: skip

    @_settings(n)
    @given(
        st.lists(st.sampled_from(words), min_size=1, max_size=6),
        st.sampled_from(["", "{}", "[]", '{"status": "complete"}', "nope", "\x00"]),
    )
    def case(args, manifest_text):
        if "--help" in args:
            args = [a for a in args if a != "--help"] or ["validate"]
        (bad_dir / "manifest.json").write_text(manifest_text)
        try:
            code, err = _cli_inprocess(args)
        except BaseException:
            _record("cli", "bad", f"{args}: {traceback.format_exc()[-1500:]}")
            return
        if code == 2 and err.startswith("Usage: ") and args in (["world"],):
            _record("cli", "help")  # a bare command group prints its help
        elif code == 2:
            bad = fuzzlib.error_lines_ok(err)
            _record("cli", "bad" if bad else "error", f"{args}: {bad} {err[:500]}")
        elif code in (0,) and "Traceback" not in err:
            _record("cli", "ok")
        else:
            _record("cli", "bad", f"{args}: exit {code}: {err[-800:]}")

    case()


def _run_subprocess(text: str, tmp: Path, *, sig: int | None = None, delay: float = 0.0,
                    timeout: float = 300.0) -> None:  # fmt: skip
    from airspace import runner

    cls = "signal" if sig is not None else "run"
    p = tmp / "run.yaml"
    p.write_text(text)
    out = tmp / f"out_{random.getrandbits(32):08x}"
    cmd = [sys.executable, "-m", "airspace.cli", "run", str(p), "--out", str(out), "-q",
           "--duration", "8"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        if sig is not None:
            time.sleep(delay)
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        _record(cls, "bad", f"hang past {timeout} s:\n{text[:800]}")
        return
    rc = proc.returncode
    if rc == 2:
        bad = fuzzlib.error_lines_ok(err)
        _record(cls, "bad" if bad else "error", f"{bad}: {err[:800]}\n{text[:800]}")
        return
    if not out.exists() or not (out / "manifest.json").exists():
        ok = sig is not None and rc in (-sig, 128 + sig)  # killed before the folder was made
        _record(cls, "ok" if ok else "bad", f"exit {rc}, no manifest: {err[-800:]}")
        return
    expect = {0: {"complete"}, 1: {"failed"}, 130: {"interrupted"}, 143: {"interrupted"}}.get(rc)
    if rc == 0 and sig is not None:  # finished before the signal, or held it during the write
        expect = {"complete"}
    if sig is not None and rc == -sig:  # died of the signal itself: before or after the run
        status = runner.manifest_status(out)
        problems = fuzzlib.tables_ok(out)
        if status == "complete":
            problems += fuzzlib.truthful(out, {"complete"})
        elif status not in ("abandoned", "interrupted"):
            problems.append(f"killed by signal {sig}: the folder reads as {status!r}")
    elif rc == -signal.SIGKILL:
        status = runner.manifest_status(out)
        problems = fuzzlib.tables_ok(out)
        if status not in ("abandoned", "complete", "interrupted"):
            problems.append(f"after SIGKILL the folder reads as {status!r}")
    elif expect is None:
        problems = [f"exit {rc}: {err[-800:]}"]
    else:
        problems = fuzzlib.truthful(out, expect)
        if "Traceback" in err:
            problems.append(f"traceback: {err[-800:]}")
    _record(cls, "bad" if problems else "ok", f"{problems}\n{text[:600]}")


def fuzz_run(n: int, tmp: Path) -> None:
    from airspace.config import schema

    pool = ACCEPTED or [fuzzlib.BASES[k] for k in sorted(fuzzlib.BASES)]
    rng = random.Random(7)
    for _ in range(n):
        text = rng.choice(pool)
        p = tmp / "probe.yaml"
        p.write_text(text)
        try:
            c = schema.estimate_cost(schema.load(p).scenario)
        except Exception:
            continue
        if c["buildings"] > 50_000 or c["agents"] > 2_000:
            _record("run", "skipped (large)")
            continue
        _run_subprocess(text, tmp)


def fuzz_signal(n: int, tmp: Path) -> None:
    rng = random.Random(11)
    for _ in range(n):
        text = fuzzlib.BASES[rng.choice(sorted(fuzzlib.BASES))]
        sig = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
        _run_subprocess(text, tmp, sig=sig, delay=rng.uniform(0.0, 12.0))


CLASSES = {"yaml": fuzz_yaml, "schema": fuzz_schema, "set": fuzz_set, "cli": fuzz_cli,
           "run": fuzz_run, "signal": fuzz_signal}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--examples", type=int, default=200, help="cases per in-process class")
    ap.add_argument(
        "--runs",
        type=int,
        default=None,
        help="cases of the subprocess classes (run, signal) [default: examples/10]",
    )
    ap.add_argument("--only", default=",".join(CLASSES), help="comma-separated classes")
    a = ap.parse_args()
    runs = a.runs if a.runs is not None else max(1, a.examples // 10)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="airspace-fuzz-") as d:
        for name in a.only.split(","):
            t = time.perf_counter()
            CLASSES[name](runs if name in ("run", "signal") else a.examples, Path(d))
            print(f"{name}: {dict(COUNTS.get(name, {}))} in {time.perf_counter() - t:.0f} s",
                  file=sys.stderr)  # fmt: skip
    for b in BAD[:30]:
        print("BAD", b, file=sys.stderr)
    total = {k: dict(v) for k, v in COUNTS.items()}
    print(json.dumps({"counts": total, "bad": len(BAD),
                      "wall_s": round(time.perf_counter() - t0, 1)}))  # fmt: skip
    return 1 if BAD else 0


if __name__ == "__main__":
    sys.exit(main())
