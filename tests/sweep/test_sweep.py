"""Sweeps on a LocalCluster of 2 worker processes: same tables as runs done one by one, a worker
killed mid-run, resume after an interruption, replication to a target, bad study files."""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import airspace
from airspace import sweep as sw
from airspace.cli import app

TINY = """\
city: {kind: none, extent_m: [3000, 3000]}
run: {duration_s: 20, dt_s: 0.1, seed: 5, record_every_s: 1.0}
fleets:
  - name: traffic
    count: 6
    routes: {kind: random, min_length_m: 400, max_length_m: 1200, cruise_speed_mps: 40}
"""
PER_RUN = ("agents", "events", "encounters")
pytestmark = pytest.mark.slow  # a Dask cluster and about 20 tiny runs: about a minute


def spec(**extra) -> dict:
    return {"scenarios": {"tiny": "tiny.yaml"},
            "grid": {"density": {"3": ["fleets.0.count=3"], "6": ["fleets.0.count=6"]}},
            "plugins": ["none", "mvp"], "seeds": 2, **extra}  # fmt: skip


def small_spec(**extra) -> dict:
    """Four of the eight runs of :func:`spec`: density 6, both plugins, both seeds."""
    return spec(grid={"density": {"6": ["fleets.0.count=6"]}}, **extra)


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("sweep")
    (d / "tiny.yaml").write_text(TINY)
    return d


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the test's task wrappers
    with sw.cluster(workers=2) as c:
        c.wait_for_workers(2, timeout=120)
        yield c


@pytest.fixture(scope="module")
def first(base, client):
    out = base / "first"
    return out, sw.sweep(spec(), out, client=client, base=base)


def _tables(out: Path, task: sw.Task) -> dict:
    part = Path(*[f"{k}={v}" for k, v in task.labels]) / "part-0.parquet"
    return {name: pq.read_table(out / name / part) for name in PER_RUN}


def test_a_sweep_gives_the_tables_of_the_same_runs_done_one_by_one(base, first):
    out, res = first
    assert (res["runs"], res["ran"], res["skipped"], res["failed"]) == (8, 8, 0, [])
    pl = sw.plan(*sw.load_spec(spec(), base), out)
    assert len({t.run_dir for t in pl.tasks}) == 8
    for task in pl.tasks:
        alone = airspace.run(task.path, overrides=task.overrides)
        got = _tables(out, task)
        for name in PER_RUN:
            assert got[name].equals(alone.table(name)), (task.labels, name)
        assert got["agents"].schema.metadata[b"airspace.config_sha256"].decode() == task.sha256
    # the hive dataset: partition columns from the folder names, every run's rows once
    agents = sw.dataset(out, "agents").to_table()
    assert {"density", "plugin", "seed"} <= set(agents.column_names)
    assert agents.num_rows == sum(_tables(out, t)["agents"].num_rows for t in pl.tasks)
    mvp6 = agents.filter(pc.and_(pc.equal(agents["plugin"], "mvp"), pc.equal(agents["density"], 6)))
    assert mvp6.num_rows == 2 * 6  # two seeds x six flights (no arrival within 20 s)
    # the summary is compare's over the seeds of each cell, paired against `none`
    runs = pq.read_table(out / "runs.parquet").to_pylist()
    summary = pq.read_table(out / "summary.parquet").to_pylist()
    for cell in (("3", "none"), ("6", "mvp")):
        vals = [r["min_sep_median_m"] for r in runs if (r["density"], r["plugin"]) == cell]
        s = next(x for x in summary if (x["density"], x["plugin"]) == cell
                 and x["metric"] == "min_sep_median_m")  # fmt: skip
        assert len(vals) == 2 == s["seeds"]
        assert s["mean"] == pytest.approx(np.mean(vals))
        assert s["ci_low"] <= s["mean"] <= s["ci_high"]
    assert all(np.isnan(x["diff_vs_none"]) for x in summary if x["plugin"] == "none")
    assert all(np.isfinite(x["diff_vs_none"]) for x in summary
               if x["plugin"] == "mvp" and x["metric"] == "min_sep_median_m")  # fmt: skip


def kill_first_attempt(task: sw.Task) -> dict:
    """The first task to start kills its worker process mid-run (marker file); later ones run."""
    import threading

    marker = Path(task.run_dir).parents[3] / "killed"
    if not marker.exists():
        marker.write_text(str(os.getpid()))
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGKILL)).start()
        sw.run_task(task)
        os.kill(os.getpid(), signal.SIGKILL)  # the run was quicker than the timer
    return sw.run_task(task)


def test_a_worker_killed_mid_task_still_completes_the_sweep_identically(base, client, first):
    out0, _ = first
    out = base / "killed"
    res = sw.sweep(small_spec(), out, client=client, base=base, fn=kill_first_attempt)
    killed_pid = int((out / "killed").read_text())
    assert (res["ran"], res["failed"]) == (4, [])
    # the worker really died: it is gone and the task ran again elsewhere
    assert killed_pid not in client.run(os.getpid).values()
    pl = sw.plan(*sw.load_spec(small_spec(), base), out)
    for t in pl.tasks:
        t0 = next(x for x in sw.plan(*sw.load_spec(spec(), base), out0).tasks
                  if x.labels == t.labels)  # fmt: skip
        a, b = _tables(out, t), _tables(out0, t0)
        for name in PER_RUN:
            assert a[name].equals(b[name]), (t.labels, name)


def fail_density_6_mvp_seed_1(task: sw.Task) -> dict:
    if dict(task.labels) == {"density": "6", "plugin": "mvp", "seed": "1"}:
        raise RuntimeError("interrupted")
    return sw.run_task(task)


def test_a_rerun_after_an_interruption_runs_only_what_is_missing(base, client, first):
    out = base / "resume"
    s = small_spec(retries=0)
    res = sw.sweep(s, out, client=client, base=base, fn=fail_density_6_mvp_seed_1)
    assert res["ran"] == 3
    assert len(res["failed"]) == 1
    assert "interrupted" in res["failed"][0][1]
    pl = sw.plan(*sw.load_spec(s, base), out)
    # a run killed half-way leaves a manifest that does not say complete: it reruns too
    t = pl.tasks[0]
    man = Path(t.run_dir) / "manifest.json"
    doc = json.loads(man.read_text())
    man.write_text(json.dumps({**doc, "status": "running"}))
    ran = []
    res = sw.sweep(s, out, client=client, base=base,
                   progress=lambda kind, task, i, n: ran.append((kind, task.labels)))  # fmt: skip
    assert (res["ran"], res["skipped"], res["failed"]) == (2, 2, [])
    assert sorted(lab for kind, lab in ran if kind == "ran") == sorted(
        [t.labels, (("density", "6"), ("plugin", "mvp"), ("seed", "1"))])  # fmt: skip
    out0, _ = first
    pl0 = sw.plan(*sw.load_spec(spec(), base), out0).tasks
    for t in pl.tasks:
        t0 = next(x for x in pl0 if x.labels == t.labels)
        assert _tables(out, t)["agents"].equals(_tables(out0, t0)["agents"])
    # a different config is not "done": the same folders rerun
    res = sw.sweep({**s, "set": ["run.duration_s=5"]}, out, client=client, base=base)
    assert (res["ran"], res["skipped"]) == (4, 0)


def test_replication_adds_seeds_until_the_interval_is_narrow_enough(base, client):
    s = {"scenarios": {"tiny": "tiny.yaml"}, "seeds": 2, "set": ["run.duration_s=5"],
         "replicate": {"metric": "min_sep_median_m", "half_width": 1e-9, "max_seeds": 4,
                       "step": 1}}  # fmt: skip
    res = sw.sweep(s, base / "rep", client=client, base=base)
    assert (res["runs"], res["rounds"]) == (4, 3)
    seeds = pq.read_table(base / "rep" / "runs.parquet").column("seed").to_pylist()
    assert sorted(seeds) == [0, 1, 2, 3]
    wide = {**s, "replicate": {**s["replicate"], "half_width": 1e9}}
    res = sw.sweep(wide, base / "rep2", client=client, base=base)
    assert (res["runs"], res["rounds"]) == (2, 1)


def test_cli_sweep_on_an_existing_scheduler(base, client):
    (base / "study.yaml").write_text(
        "scenarios: {tiny: tiny.yaml}\nplugins: [none]\nseeds: [7]\nset: [run.duration_s=5]\n")
    r = CliRunner().invoke(app, ["sweep", str(base / "study.yaml"), "--out", str(base / "cli"),
                                 "--scheduler", client.scheduler.address, "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert (doc["runs"], doc["ran"]) == (1, 1)
    t = ds.dataset(base / "cli" / "agents", partitioning="hive").to_table()
    assert set(t.column("seed").to_pylist()) == {7}
    assert set(t.column("plugin").to_pylist()) == {"none"}


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("scenarios: {tiny: tiny.yaml}\nseedz: 3\n", r"study\.yaml:2:1: seedz: unknown key"),
        ("scenarios: {tiny: tiny.yaml}\ngrid: {guidance: {a: [run.seed=1]}}\n",
         r"axis 'guidance': a table already has a column"),
        ("scenarios: {tiny: tiny.yaml}\ngrid: {d: {a: [run.dt_s=-1]}}\n", r"run\.dt_s"),
    ],
)
def test_a_bad_study_file_is_one_located_error_and_exit_2(base, text, expect):
    p = base / "study.yaml"
    p.write_text(text)
    r = CliRunner().invoke(app, ["sweep", str(p), "--out", str(base / "bad")])
    assert r.exit_code == 2
    assert pytest.importorskip("re").search(expect, r.stderr), r.stderr
    assert "Traceback" not in r.output


@pytest.mark.parametrize("reader", ["duckdb", "polars", "dask"])
def test_the_datasets_read_in_duckdb_polars_and_dask(first, reader):
    out, _ = first
    expect = sw.dataset(out, "agents").to_table()
    n_mvp = pc.sum(pc.equal(expect["plugin"], "mvp")).as_py()
    glob = str(out / "agents" / "**" / "*.parquet")
    if reader == "duckdb":
        duckdb = pytest.importorskip("duckdb")
        got = duckdb.sql(f"SELECT count(*) FROM read_parquet('{glob}', hive_partitioning=true) "
                         "WHERE plugin = 'mvp' AND seed IN (0, 1)").fetchall()[0][0]  # fmt: skip
    elif reader == "polars":
        pl = pytest.importorskip("polars")
        got = (pl.scan_parquet(glob, hive_partitioning=True)
               .filter(pl.col("plugin") == "mvp").collect().height)  # fmt: skip
    else:
        dd = pytest.importorskip("dask.dataframe")
        df = dd.read_parquet(str(out / "agents")).compute()
        got = int((df["plugin"] == "mvp").sum())
    assert got == n_mvp > 0


def test_the_jobqueue_section_makes_one_single_threaded_worker_per_batch_job(base):
    pytest.importorskip("dask_jobqueue")
    (base / "jq.yaml").write_text(
        "scenarios: {tiny: tiny.yaml}\n"
        "jobqueue: {kind: slurm, jobs: 3, options: {queue: normal, walltime: '01:00:00'}}\n")
    spec_, _ = sw.load_spec(base / "jq.yaml")
    assert spec_.jobqueue.jobs == 3
    with sw.jobqueue_cluster(spec_.jobqueue) as jc:  # no job is submitted before scale()
        script = jc.job_script()
    assert "#SBATCH -p normal" in script
    assert "#SBATCH -t 01:00:00" in script
    assert "--cpus-per-task=1" in script
    assert "--nthreads 1" in script
