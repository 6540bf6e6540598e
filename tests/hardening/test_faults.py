"""Faults at every stage of a run: signals and write errors leave a manifest that tells the truth.

Stages: world build, mid-run, final write. In-process tests inject the fault with a monkeypatch
(deterministic, fast); subprocess tests cover what only a real process shows (SIGKILL, a file
size limit, two runs into one folder, the exit codes).
"""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import fuzzlib
import pytest

from airspace import runner
from airspace.config import schema
from airspace.ecs.world import World
from airspace.errors import ConfigError, RunFailed
from airspace.results import tables

ROOT = Path(__file__).resolve().parents[2]

ENOSPC = OSError(errno.ENOSPC, "No space left on device")


def _leftovers(out) -> list[str]:
    """Temporary files a run must not leave behind."""
    return sorted(p.name for p in out.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture
def resolved(scenario):
    return schema.load(scenario("head_on"))


def _at_call(n: int, action):
    """A wrapper factory: run ``action`` on the n-th call (1-based), then call through."""

    def wrap(orig):
        count = {"n": 0}

        def inner(*a, **k):
            count["n"] += 1
            if count["n"] == n:
                action()
            return orig(*a, **k)

        return inner

    return wrap


def _after_call(ns: set[int], action):
    """A wrapper factory: call through, then run ``action`` after the calls numbered ``ns``."""

    def wrap(orig):
        count = {"n": 0}

        def inner(*a, **k):
            r = orig(*a, **k)
            count["n"] += 1
            if count["n"] in ns:
                action()
            return r

        return inner

    return wrap


def _raise(exc):
    def f():
        raise exc

    return f


# ------------------------------------------------------------------ signals, in-process


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_world_build(resolved, tmp_path, monkeypatch, sig):
    out = tmp_path / "o"
    monkeypatch.setattr(
        runner, "build_world", _at_call(1, lambda: signal.raise_signal(sig))(runner.build_world)
    )
    s = runner.run(resolved, out)
    assert s.status == "interrupted" and s.signal == sig
    assert not fuzzlib.truthful(out, {"interrupted"})
    m = fuzzlib.manifest(out)
    assert m["stage"] == "building" and m["signal"] == signal.Signals(sig).name
    assert m["tables"] == [] and _leftovers(out) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_keeps_partial_tables(resolved, tmp_path, monkeypatch, sig):
    out = tmp_path / "o"
    monkeypatch.setattr(World, "step", _at_call(30, lambda: signal.raise_signal(sig))(World.step))
    s = runner.run(resolved, out)
    assert s.status == "interrupted" and s.signal == sig
    assert 2.0 < s.sim_seconds < 20.0
    assert not fuzzlib.truthful(out, {"interrupted"})
    m = fuzzlib.manifest(out)
    assert m["tables"] == []  # nothing under a final name ...
    assert m["partial_tables"] == [f"{t}.parquet.partial" for t in sorted(runner.TABLES)]
    assert _leftovers(out) == []  # ... and the partial data is kept under .partial names


def test_one_signal_during_the_final_write_waits_for_it(resolved, tmp_path, monkeypatch):
    out = tmp_path / "o"
    monkeypatch.setattr(tables, "write_table", _after_call(
        {1}, lambda: signal.raise_signal(signal.SIGTERM))(tables.write_table))  # fmt: skip
    s = runner.run(resolved, out)
    assert s.status == "complete" and s.signal == signal.SIGTERM
    assert not fuzzlib.truthful(out, {"complete"})
    assert fuzzlib.manifest(out)["signal"] == "SIGTERM"


def test_two_signals_during_the_final_write_interrupt_it(resolved, tmp_path, monkeypatch):
    out = tmp_path / "o"
    monkeypatch.setattr(tables, "write_table", _after_call(
        {1, 2}, lambda: signal.raise_signal(signal.SIGINT))(tables.write_table))  # fmt: skip
    s = runner.run(resolved, out)
    assert s.status == "interrupted"
    assert not fuzzlib.truthful(out, {"interrupted"})
    m = fuzzlib.manifest(out)
    assert m["stage"] == "writing"
    # the tables finished before the second signal are complete and listed as such
    assert m["tables"] == ["agents.parquet", "events.parquet", "trajectories.parquet"]
    assert "encounters.parquet" not in os.listdir(out) and _leftovers(out) == []


# ------------------------------------------------------------- write errors, in-process


def test_write_error_while_building(resolved, tmp_path, monkeypatch):
    out = tmp_path / "o"

    def no_space(*a, **k):
        raise ENOSPC

    monkeypatch.setattr(tables.AtomicParquet, "__init__", no_space)
    with pytest.raises(RunFailed) as exc:
        runner.run(resolved, out)
    assert len(str(exc.value).splitlines()) == 1 and "No space left" in str(exc.value)
    m = fuzzlib.manifest(out)
    assert m["status"] == "failed" and m["stage"] == "building" and "No space" in m["error"]
    assert not fuzzlib.truthful(out, {"failed"})


def test_write_error_mid_run(resolved, tmp_path, monkeypatch):
    out = tmp_path / "o"
    monkeypatch.setattr(World, "step", _at_call(40, _raise(ENOSPC))(World.step))
    with pytest.raises(RunFailed):
        runner.run(resolved, out)
    m = fuzzlib.manifest(out)
    assert m["status"] == "failed" and m["stage"] == "running"
    assert not fuzzlib.truthful(out, {"failed"})
    assert m["tables"] == [] and m["partial_tables"] == [] and _leftovers(out) == []


def test_write_error_in_the_final_write(resolved, tmp_path, monkeypatch):
    out = tmp_path / "o"
    monkeypatch.setattr(tables, "write_table", _at_call(2, _raise(ENOSPC))(tables.write_table))
    with pytest.raises(RunFailed):
        runner.run(resolved, out)
    m = fuzzlib.manifest(out)
    assert m["status"] == "failed" and m["stage"] == "writing"
    assert not fuzzlib.truthful(out, {"failed"})
    assert m["tables"] == ["events.parquet", "trajectories.parquet"] and _leftovers(out) == []


def test_manifest_that_cannot_be_written_is_reported_abandoned(resolved, tmp_path, monkeypatch):
    out = tmp_path / "o"
    # the disk fills up in the final write: even the manifest saying so cannot be written
    orig = tables.write_json_atomic

    def stuck(path, doc):
        if doc.get("status") == "failed":
            raise ENOSPC
        return orig(path, doc)

    monkeypatch.setattr(tables, "write_json_atomic", stuck)
    monkeypatch.setattr(tables, "write_table", _at_call(3, _raise(ENOSPC))(tables.write_table))
    with pytest.raises(RunFailed):
        runner.run(resolved, out)
    assert fuzzlib.manifest(out)["status"] == "writing"
    assert runner.manifest_status(out) == "abandoned"  # no live run holds the folder
    assert not fuzzlib.tables_ok(out)


def test_real_write_errors_at_every_stage(resolved, tmp_path):
    """A file size limit (``ulimit -f``): exit 1, one line, the manifest says failed."""
    outcomes = {}
    for limit in (2_000,):
        out = tmp_path / f"o{limit}"
        r = subprocess.run(
            [sys.executable, "-m", "airspace.cli", "run", str(resolved.path), "--out", str(out),
             "-q"], capture_output=True, text=True, timeout=180,
            preexec_fn=lambda n=limit: resource.setrlimit(resource.RLIMIT_FSIZE, (n, n)),
        )  # fmt: skip
        status = fuzzlib.manifest(out)["status"]
        outcomes[limit] = (r.returncode, status)
        assert not fuzzlib.truthful(out, {"failed", "complete"}), r.stderr
        if r.returncode == 1:
            assert status == "failed"
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and fuzzlib.FAIL_LINE.match(lines[0]), r.stderr
            assert "File too large" in lines[0] and "Traceback" not in r.stderr
        else:
            assert r.returncode == 0 and status == "complete", r.stderr
    assert outcomes[2_000] == (1, "failed")


# ------------------------------------------------------------------ the results folder


def test_out_folder_is_checked_before_the_world_is_built(resolved, tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "build_world", _raise(AssertionError("built the world")))
    (tmp_path / "f").write_text("x")
    for bad in (tmp_path / "f", tmp_path / "f" / "x", "/proc/airspace-x"):
        with pytest.raises(ConfigError) as exc:
            runner.run(resolved, bad)
        assert str(exc.value).startswith(f"--out {bad}: "), exc.value


def test_second_run_into_a_busy_folder(resolved, tmp_path):
    out = tmp_path / "o"
    hold = runner._OutFolder(out)  # a live run holds the folder
    try:
        with pytest.raises(ConfigError) as exc:
            runner.run(resolved, out)
        assert f"pid {os.getpid()}" in str(exc.value) and "another run" in str(exc.value)
    finally:
        hold.release()
    assert runner.run(resolved, out).status == "complete"
    assert not fuzzlib.truthful(out, {"complete"})


def test_writers_never_share_a_temporary_name(tmp_path):
    names = {tables.temp_name(tmp_path / "t.parquet") for _ in range(200)}
    assert len(names) == 200


def test_two_processes_into_one_folder(tmp_path):
    slow = tmp_path / "slow.yaml"
    # long enough to be still running when the second process has started and been refused
    # (600 s finished first once: the two aircraft land early and empty steps are quick)
    slow.write_text(fuzzlib.HEAD_ON.replace("duration_s: 20", "duration_s: 36000"))
    out = tmp_path / "o"
    a = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "airspace.cli",
            "run",
            str(slow),
            "--out",
            str(out),
            "-q",
            "--seed",
            "1",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 120
        while runner.manifest_status(out) != "running" and time.time() < deadline:
            time.sleep(0.2)
        b = fuzzlib.cli(["run", str(slow), "--out", str(out), "-q", "--seed", "2"], timeout=120)
        assert b.returncode == 2, b.stderr
        assert not fuzzlib.error_lines_ok(b.stderr) and "another run" in b.stderr
    finally:
        a.send_signal(signal.SIGTERM)
        a.wait(timeout=120)
    assert a.returncode == 128 + signal.SIGTERM, a.stderr
    assert not fuzzlib.truthful(out, {"interrupted"})
    assert json.loads((out / "manifest.json").read_text())["seed"] == 1


# ------------------------------------------------------------- SIGKILL at every stage

KILL_AT = {
    "building": "from airspace import runner as _r\n"
    "_o = _r.build_world\n"
    "def _k(*a, **k):\n"
    "    import os, signal; os.kill(os.getpid(), signal.SIGKILL)\n"
    "_r.build_world = _k\n",
    "running": "from airspace.ecs.world import World as _W\n"
    "_o = _W.step\n"
    "_n = [0]\n"
    "def _k(self):\n"
    "    _n[0] += 1\n"
    "    if _n[0] == 50:\n"
    "        import os, signal; os.kill(os.getpid(), signal.SIGKILL)\n"
    "    return _o(self)\n"
    "_W.step = _k\n",
    "writing": "from airspace.results import tables as _t\n"
    "_o = _t.write_table\n"
    "def _k(*a, **k):\n"
    "    r = _o(*a, **k)\n"
    "    import os, signal; os.kill(os.getpid(), signal.SIGKILL)\n"
    "_t.write_table = _k\n",
}


@pytest.mark.parametrize("stage", sorted(KILL_AT))
def test_sigkill_at_every_stage(scenario, tmp_path, stage):
    out = tmp_path / "o"
    r = fuzzlib.cli(["run", str(scenario("head_on")), "--out", str(out), "-q"],
                    pre=KILL_AT[stage], timeout=180)  # fmt: skip
    assert r.returncode == -signal.SIGKILL
    m = fuzzlib.manifest(out)
    assert m["status"] == stage  # the last stage it reached: never "complete"
    assert runner.manifest_status(out) == "abandoned"
    assert not fuzzlib.tables_ok(out)  # whatever is under a final name reads back completely
    finals = sorted(p.name for p in out.glob("*.parquet"))
    assert finals == (["events.parquet", "trajectories.parquet"] if stage == "writing" else [])
    # the folder is free again, and readers refuse the abandoned run
    from typer.testing import CliRunner

    from airspace.cli import app

    res = CliRunner().invoke(app, ["export", str(out)])
    assert res.exit_code == 2 and "abandoned" in res.output


def test_signal_exit_codes_and_deferred_write(scenario, tmp_path):
    pre = ("from airspace.results import tables as _t\n"
           "_o = _t.write_table\n"
           "def _k(*a, **k):\n"
           "    r = _o(*a, **k)\n"
           "    import os, signal; os.kill(os.getpid(), signal.SIGTERM)\n"
           "    return r\n"
           "_t.write_table = _k\n")  # fmt: skip
    out = tmp_path / "o"
    r = fuzzlib.cli(["run", str(scenario("head_on")), "--out", str(out), "-q"], pre=pre)
    # the first signal waits for the write; the second (the next table) interrupts it
    assert r.returncode == 128 + signal.SIGTERM, r.stderr
    assert "Traceback" not in r.stderr
    assert not fuzzlib.truthful(out, {"interrupted"})
    assert fuzzlib.manifest(out)["tables"] == ["agents.parquet", "events.parquet",
                                               "trajectories.parquet"]  # fmt: skip


def test_a_new_run_removes_only_the_stale_results(resolved, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    stale = ["events.parquet", "agents.parquet.partial", ".events.parquet.99-dead.tmp",
             "manifest.json", ".manifest.json.99-dead.tmp", "traffic.parquet"]  # fmt: skip
    kept = ["report.md", "notes.txt"]
    for n in stale + kept:
        (out / n).write_text("old")
    assert runner.run(resolved, out).status == "complete"
    names = set(os.listdir(out))
    assert set(kept) <= names and (out / "notes.txt").read_text() == "old"
    assert not {".events.parquet.99-dead.tmp", ".manifest.json.99-dead.tmp",
                "agents.parquet.partial", "traffic.parquet"} & names  # fmt: skip
    assert fuzzlib.manifest(out)["status"] == "complete"
    assert not fuzzlib.tables_ok(out)


def _signal_inside_a_compiled_call():
    """What Python raises when SIGTERM arrives while a compiled kernel's call returns: a
    ``SystemError`` whose cause is the handler's ``Interrupted``."""
    from airspace.errors import Interrupted

    try:
        raise Interrupted(signal.SIGTERM)
    except Interrupted as stop:
        raise SystemError("returned a result with an exception set") from stop


@pytest.mark.parametrize("where", ["plugin", "system"])
def test_a_signal_inside_a_compiled_call_interrupts_the_run(tmp_path, monkeypatch, where):
    """The run stops as interrupted (partial tables, a truthful manifest), not as a plugin's
    or the engine's fault, wherever the signal lands."""
    import airspace_guidance_paper.plugins as paper

    from airspace.systems import guard

    calls = {"n": 0}

    def late(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 5:
            _signal_inside_a_compiled_call()
        return plain(*args, **kwargs)

    if where == "plugin":
        plain = paper._PaperGuidance.decide

        def decide(self, batch, out):  # the signature the plugin contract checks
            return late(self, batch, out)

        monkeypatch.setattr(paper._PaperGuidance, "decide", decide)
    else:
        plain = guard._horizontal_rows
        monkeypatch.setattr(guard, "_horizontal_rows", late)
    cfg = schema.load(ROOT / "worlds" / "city.yaml", ["fleets.0.count=30", "run.duration_s=5"])
    s = runner.run(cfg, tmp_path / "o")
    assert calls["n"] > 5
    assert s.status == "interrupted"
    assert runner.manifest_status(tmp_path / "o") == "interrupted"
