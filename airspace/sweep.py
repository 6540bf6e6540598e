"""``airspace sweep``: a study file run as one task per run on Dask distributed.

A study file names base scenarios, a grid (or a list of cases) of override sets over any field,
guidance plugins, seeds, and optionally a replication target (add seeds to a cell until the
interval of a metric is narrower than a target)::

    scenarios: {city: ../worlds/city.yaml}     # label -> path (relative to this file)
    set: [run.duration_s=120]                  # overrides for every run
    grid:                                      # axis -> {label: overrides}
      density: {"50": [fleets.0.count=50], "150": [fleets.0.count=150]}
    plugins: [none, mvp]                       # switches the random-route fleets' guidance
    seeds: 10                                  # 0..9, or a list
    replicate: {metric: los_per_fh, half_width: 0.5, max_seeds: 100, step: 10}

Every run is a pure task (inputs: the scenario file, its resolved overrides and the config's
sha256; output: a run folder ``OUT/runs/<axis>=<label>/.../seed=<k>/``), executed on a Dask
``LocalCluster`` of worker processes by default, on an existing scheduler (``scheduler=``), or
on Slurm/PBS through ``dask-jobqueue`` (``jobqueue:`` section, optional extra). A worker that
dies mid-run is replaced and its runs are resubmitted; a failed run is retried (``retries``).
A rerun skips every run whose manifest says ``complete`` for the same config, airspace version
and git commit (resume after an interruption).

Results: one hive-partitioned Parquet dataset per table, ``OUT/<table>/<axis>=<label>/.../
seed=<k>/part-0.parquet`` (hard links to the run folders' files), readable by
``pyarrow.dataset``, DuckDB (``read_parquet('OUT/agents/**/*.parquet', hive_partitioning=true)``),
polars and ``dask.dataframe``; ``OUT/runs.parquet`` (one row per run with its metrics) and
``OUT/summary.parquet`` (per cell and metric: mean, 95 % interval, paired difference to the
``none`` plugin), computed by :mod:`airspace.compare`.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator

from airspace.config.base import Frozen
from airspace.errors import ConfigError

TABLES = ("trajectories", "events", "agents", "encounters", "missions")
DEFAULT_TABLES = ("events", "agents", "encounters", "missions")
_LABEL = re.compile(r"^[A-Za-z0-9_.+-]+$")


# ------------------------------------------------------------------------------ study file


class ScenarioRef(Frozen):
    path: str
    set: list[str] = Field(default_factory=list, description="overrides of this scenario")


class Case(Frozen):
    labels: dict[str, str | int | float] = Field(description="axis -> label of this case")
    set: list[str] = Field(default_factory=list)


class Plugins(Frozen):
    names: list[str]
    fleets: list[int] | None = Field(None, description="fleet indices [default: random routes]")
    params: dict[str, dict[str, Any]] = Field(default_factory=dict, description="plugin -> params")


class Replicate(Frozen):
    metric: str = Field(description="a metric of airspace.compare.run_metrics")
    half_width: float = Field(gt=0, description="target half-width of the 95 % interval")
    relative: bool = Field(False, description="half_width is a fraction of |mean|")
    max_seeds: int = Field(100, ge=1)
    step: int = Field(5, ge=1, description="seeds added per round to a cell still too wide")


class JobQueue(Frozen):
    kind: Literal["slurm", "pbs", "sge", "lsf", "htcondor"]
    jobs: int = Field(1, ge=1, description="batch jobs (each one worker process)")
    options: dict[str, Any] = Field(default_factory=dict, description="dask-jobqueue kwargs")


class StudySpec(Frozen):
    """A study file (``airspace sweep``)."""

    name: str = "sweep"
    scenarios: dict[str, str | ScenarioRef]
    set: list[str] = Field(default_factory=list, description="overrides of every run")
    grid: dict[str, dict[str, list[str]]] = Field(default_factory=dict)
    cases: list[Case] = Field(default_factory=list)
    plugins: list[str] | Plugins | None = None
    seeds: int | list[int] = 3
    replicate: Replicate | None = None
    tables: list[Literal[TABLES]] = Field(default_factory=lambda: list(DEFAULT_TABLES))
    retries: int = Field(2, ge=0)
    jobqueue: JobQueue | None = None
    notes: dict[str, Any] = Field(default_factory=dict, description="free-form, not read by the "
                                  "sweep (e.g. a cost estimate)")  # fmt: skip

    @field_validator("scenarios", "grid")
    @classmethod
    def _labels(cls, v: dict) -> dict:
        for key, inner in v.items():
            for name in [key, *(inner if isinstance(inner, dict) else [])]:
                if not _LABEL.match(str(name)):
                    raise ValueError(f"{name!r}: labels are letters, digits and _.+- only")
        return v


@dataclass(frozen=True)
class Task:
    """One run: a scenario file, its overrides, and where its folder goes."""

    path: str
    overrides: tuple
    run_dir: str
    sha256: str | None = None  # the resolved config's; checked by the worker
    labels: tuple[tuple[str, str], ...] = ()  # partition keys, seed last
    cost: float = 1.0  # relative run time (larger first)


@dataclass
class Plan:
    spec: StudySpec
    base: Path  # folder of the study file
    out: Path
    tasks: list[Task] = field(default_factory=list)


def load_spec(path: Path | str | dict, base: Path | None = None) -> tuple[StudySpec, Path]:
    """A validated study (from a file, errors at ``file:line:col``, or from a dict)."""
    from airspace.config import yamlio

    if isinstance(path, dict):
        return StudySpec.model_validate(path), Path(base or ".")
    doc = yamlio.load_yaml(Path(path))
    return yamlio.validate(StudySpec, doc), Path(path).resolve().parent


def _seed_list(seeds: int | list[int]) -> list[int]:
    return list(range(seeds)) if isinstance(seeds, int) else list(seeds)


def _plugin_sets(spec: StudySpec, scenario: Path, pre: list[str]) -> list[tuple[str, list[str]]]:
    if spec.plugins is None:
        return [("", [])]
    p = spec.plugins if isinstance(spec.plugins, Plugins) else Plugins(names=spec.plugins)
    fleets = p.fleets
    if fleets is None:
        from airspace.config import yamlio

        doc = yamlio.load_yaml(scenario)
        for item in pre:
            yamlio.apply_override(doc, item)
        all_fleets = doc.data.get("fleets") or [{}]
        kinds = [((f or {}).get("routes") or {}).get("kind", "random") for f in all_fleets]
        fleets = [i for i, k in enumerate(kinds) if k in ("random", "streets")]
    out = []
    for name in p.names:
        ov = []
        for i in fleets:
            ov += [f"fleets.{i}.guidance={name}", f"fleets.{i}.guidance_params={{}}"]
            ov += [f"fleets.{i}.guidance_params.{k}={json.dumps(v)}"
                   for k, v in p.params.get(name, {}).items()]  # fmt: skip
        out.append((name, ov))
    return out


def cells(spec: StudySpec, base: Path) -> list[tuple[tuple[tuple[str, str], ...], Path, list[str]]]:
    """Every cell: (partition labels without the seed, scenario file, overrides)."""
    out = []
    multi = len(spec.scenarios) > 1
    grid = [[(axis, lab, ov) for lab, ov in values.items()] for axis, values in spec.grid.items()]
    cases = [[(tuple((k, str(v)) for k, v in c.labels.items()), c.set) for c in spec.cases]]
    for sname, ref in spec.scenarios.items():
        ref = ScenarioRef(path=ref) if isinstance(ref, str) else ref
        path = (base / ref.path).resolve()
        pre = [*ref.set, *spec.set]
        for combo in itertools.product(*grid, *(cases if spec.cases else [])):
            labels: list[tuple[str, str]] = [("scenario", sname)] if multi else []
            ov = list(pre)
            for item in combo:
                if len(item) == 3:  # a grid axis value
                    labels.append((item[0], item[1]))
                    ov += item[2]
                else:  # a case
                    labels += list(item[0])
                    ov += item[1]
            for pname, pov in _plugin_sets(spec, path, ov):
                lab = [*labels, ("plugin", pname)] if pname else labels
                out.append((tuple(lab), path, [*ov, *pov]))
    return out


def _check_keys(keys: list[str], spec: StudySpec) -> None:
    from airspace.results import tables as t

    columns = {f.name for s in (t.TRAJECTORIES, t.EVENTS, t.AGENTS, t.ENCOUNTERS) for f in s}
    try:
        from airspace.missions.results import MISSIONS

        columns |= {f.name for f in MISSIONS}
    except ImportError:  # pragma: no cover
        pass
    for k in keys:
        if k in columns:
            raise ConfigError(f"axis {k!r}: a table already has a column {k!r}; partitions "
                              "need another name (e.g. 'plugin' for guidance)")  # fmt: skip
    if len(set(keys)) != len(keys):
        raise ConfigError(f"axes {keys}: an axis name is used twice")


def plan(spec: StudySpec, base: Path, out: Path, seeds: dict | None = None) -> Plan:
    """Every run of the study, validated up front (a bad field fails before anything runs).

    ``seeds`` maps a cell's labels to its seed list (replication rounds); default the spec's.
    """
    from airspace.config import schema

    pl = Plan(spec, base, Path(out))
    default = _seed_list(spec.seeds)
    for labels, path, ov in cells(spec, base):
        _check_keys([k for k, _ in labels] + ["seed"], spec)
        for s in (seeds or {}).get(labels, default):
            full = (*ov, f"run.seed={s}")
            try:
                r = schema.load(path, list(full))
            except ConfigError as exc:
                where = "/".join(f"{k}={v}" for k, v in labels) or "run"
                raise ConfigError(f"{exc}\n  (in the sweep's {where} seed={s})") from None
            lab = (*labels, ("seed", str(s)))
            run_dir = pl.out / "runs" / Path(*[f"{k}={v}" for k, v in lab])
            scn = r.scenario
            cost = scn.run.duration_s * (1 + sum(f.count for f in scn.fleets))
            pl.tasks.append(Task(str(path), full, str(run_dir), r.sha256, lab, cost))
    return pl


# ------------------------------------------------------------------------------ execution


def run_task(task: Task) -> dict[str, Any]:
    """Run one task into its folder (on a worker); raise unless the run completed."""
    from airspace import api
    from airspace.config import schema

    t0, cpu0 = time.perf_counter(), time.process_time()
    resolved = schema.load(Path(task.path), list(task.overrides))
    if task.sha256 is not None and resolved.sha256 != task.sha256:
        raise RuntimeError(f"{task.run_dir}: the scenario resolves differently on this worker "
                           f"(config sha256 {resolved.sha256[:12]}, planned "
                           f"{task.sha256[:12]}); same files and plugins everywhere?")  # fmt: skip
    res = api.run(resolved, out=task.run_dir, in_memory=False,
                  argv=["airspace sweep", task.path, *map(_plain, task.overrides)])  # fmt: skip
    if res.summary.status != "complete":
        raise RuntimeError(f"{task.run_dir}: run ended {res.summary.status}")
    # CPU time of this process (one task at a time per worker): what a cluster would bill,
    # unlike the wall time, which grows with other load on a shared machine
    return {"run_dir": task.run_dir, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - cpu0, "pid": os.getpid(),
            "summary": res.summary.to_dict()}  # fmt: skip


def _plain(item) -> str:
    return item[0] if isinstance(item, tuple) else item


def code_identity() -> dict[str, Any]:
    """What a complete run must share with this process to be reused: version and git state."""
    from airspace import __version__, runner

    return {"airspace_version": __version__, "git_commit": runner._git_commit(),
            "git_diff_sha256": runner._git_diff_sha()}  # fmt: skip


def is_complete(task: Task, code: dict[str, Any] | None = None, *, same_code: bool = True) -> bool:
    """The task's folder holds a complete run of the same config (and code, ``same_code``)."""
    try:
        man = json.loads((Path(task.run_dir) / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    code = (code or code_identity()) if same_code else {}
    same = all(man.get(k) == v for k, v in code.items())
    sha_ok = task.sha256 is None or man.get("config_sha256") == task.sha256
    return man.get("status") == "complete" and sha_ok and same


@dataclass
class Outcome:
    ran: list[Task] = field(default_factory=list)
    skipped: list[Task] = field(default_factory=list)
    failed: list[tuple[Task, str]] = field(default_factory=list)
    results: dict[str, dict] = field(default_factory=dict)  # run_dir -> run_task's dict
    wall_s: float = 0.0


@contextlib.contextmanager
def cluster(
    workers: int | None = None,
    scheduler: str | None = None,
    jobqueue: JobQueue | None = None,
) -> Iterator[Any]:
    """A Dask client: on ``scheduler``, on a dask-jobqueue cluster, or a new LocalCluster."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    if jobqueue is not None:
        with jobqueue_cluster(jobqueue) as jc:
            jc.scale(jobs=jobqueue.jobs)
            with Client(jc) as client:
                yield client
        return
    n = workers or max(1, os.cpu_count() or 1)
    with _quiet(), LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as lc, \
            Client(lc) as client:  # fmt: skip
        yield client


def jobqueue_cluster(jobqueue: JobQueue):
    """The dask-jobqueue cluster of a ``jobqueue:`` section (not yet scaled: no job submitted).

    One single-threaded worker process per batch job by default (``cores: 1``,
    ``processes: 1``, ``memory: 4GB``); ``options`` override these and add any other
    dask-jobqueue argument (``queue``, ``walltime``, ``account``, ``job_extra_directives``...).
    """
    try:
        import dask_jobqueue
    except ImportError:
        raise ConfigError("jobqueue: needs dask-jobqueue (pip install 'airspace[cluster]')"
                          ) from None  # fmt: skip
    kinds = {"slurm": "SLURMCluster", "pbs": "PBSCluster", "sge": "SGECluster",
             "lsf": "LSFCluster", "htcondor": "HTCondorCluster"}  # fmt: skip
    opts = {"cores": 1, "processes": 1, "memory": "4GB",
            "scheduler_options": {"dashboard_address": ":0"}, **jobqueue.options}  # fmt: skip
    return getattr(dask_jobqueue, kinds[jobqueue.kind])(**opts)


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Dask's own INFO lines (workers starting, closing) are not the sweep's progress."""
    import logging

    log = logging.getLogger("distributed")
    old = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(old)


def execute(
    tasks: list[Task],
    *,
    client: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
    jobqueue: JobQueue | None = None,
    retries: int = 2,
    progress: Callable[[str, Task, int, int], None] | None = None,
    fn: Callable[[Task], dict] = run_task,
    skip_done: bool = True,
) -> Outcome:
    """Run every task not already complete, one Dask task each; report what happened.

    ``progress(kind, task, done, total)`` with ``kind`` ``skipped``, ``ran`` or ``failed``.
    """
    t0 = time.perf_counter()
    res = Outcome()
    code = code_identity()
    todo = []
    for t in tasks:
        if skip_done and is_complete(t, code):
            res.skipped.append(t)
            if progress:
                progress("skipped", t, len(res.skipped), len(tasks))
        else:
            todo.append(t)
    if todo:
        if isinstance(client, _Lazy):
            client = client()
        ctx = contextlib.nullcontext(client) if client is not None else cluster(
            workers, scheduler, jobqueue)  # fmt: skip
        with ctx as c:
            _submit_all(c, todo, retries, fn, res, progress, len(tasks))
    res.wall_s = time.perf_counter() - t0
    return res


def _submit_all(client, todo, retries, fn, res, progress, total) -> None:
    from distributed import as_completed

    todo = sorted(todo, key=lambda t: -t.cost)  # longest first: workers finish together
    futs = {}
    for rank, t in enumerate(todo):
        key = f"airspace-run-{(t.sha256 or '')[:12]}-{uuid.uuid4().hex[:12]}"
        f = client.submit(fn, t, key=key, retries=retries, pure=False, priority=len(todo) - rank)
        futs[f] = t
    for f in as_completed(futs):
        t = futs[f]
        try:
            out = f.result()
        except Exception as exc:  # one failed run must not stop the others
            res.failed.append((t, f"{type(exc).__name__}: {exc}"))
            kind = "failed"
        else:
            res.ran.append(t)
            res.results[t.run_dir] = out
            kind = "ran"
        if progress:
            progress(kind, t, len(res.ran) + len(res.skipped) + len(res.failed), total)


# ------------------------------------------------------------------------------ results


def publish(pl: Plan) -> dict[str, int]:
    """Link every complete run's tables into ``OUT/<table>/<k>=<v>/.../part-0.parquet``."""
    counts = dict.fromkeys(pl.spec.tables, 0)
    for t in pl.tasks:
        src = Path(t.run_dir)
        if not is_complete(t, same_code=False):  # the code was checked before running
            continue
        for name in pl.spec.tables:
            f = src / f"{name}.parquet"
            if not f.exists():
                continue
            dst = pl.out / name / Path(*[f"{k}={v}" for k, v in t.labels]) / "part-0.parquet"
            dst.parent.mkdir(parents=True, exist_ok=True)
            tmp = dst.with_name(dst.name + ".partial")
            tmp.unlink(missing_ok=True)
            try:
                os.link(f, tmp)
            except OSError:  # another filesystem: copy
                import shutil

                shutil.copyfile(f, tmp)
            os.replace(tmp, dst)
            counts[name] += 1
    return counts


def dataset(out: Path | str, table: str):
    """The hive-partitioned ``pyarrow.dataset`` of one table of a sweep."""
    import pyarrow.dataset as ds

    return ds.dataset(Path(out) / table, format="parquet", partitioning="hive")


def summarise(pl: Plan) -> tuple[list[dict], list[dict]]:
    """Per-run metrics and per-cell summaries (intervals by :func:`airspace.compare.summarise`).

    Cells that differ only by plugin are summarised together, so each plugin gets its paired
    difference to ``none`` on the same seeds when ``none`` is among the plugins.
    """
    from airspace.results import metrics

    rows = []
    for t in pl.tasks:
        if not is_complete(t, same_code=False):
            continue
        lab = dict(t.labels)
        rows.append({**lab, "seed": int(lab["seed"]), "run_dir": t.run_dir,
                     **metrics.run_metrics(Path(t.run_dir))})  # fmt: skip
    groups: dict[tuple, list[dict]] = {}
    keys = [k for k, _ in pl.tasks[0].labels if k not in ("seed", "plugin")] if pl.tasks else []
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    summary = []
    for gkey, grows in groups.items():
        names = list(dict.fromkeys(r.get("plugin", "all") for r in grows))
        sub = [{**r, "guidance": r.get("plugin", "all")} for r in grows]
        for s in metrics.summarise(sub, names):
            g = s.pop("guidance")
            summary.append({**dict(zip(keys, gkey, strict=True)),
                            **({"plugin": g} if "plugin" in grows[0] else {}), **s})  # fmt: skip
    return rows, summary


def _write_rows(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa

    from airspace.results import tables

    if not rows:
        return
    t = pa.Table.from_pylist(rows)
    tables.write_table(path, t.schema, tables.table_columns(t))


def _half_width(s: dict, rel: bool) -> float:
    import math

    hw = (s["ci_high"] - s["ci_low"]) / 2
    if rel:
        hw = hw / abs(s["mean"]) if s["mean"] else math.inf
    return hw if math.isfinite(hw) else math.inf


def sweep(
    spec_path: Path | str | dict,
    out: Path | str,
    *,
    client: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
    use_jobqueue: bool = False,
    progress: Callable[[str, Task, int, int], None] | None = None,
    fn: Callable[[Task], dict] = run_task,
    base: Path | None = None,
) -> dict[str, Any]:
    """Plan, execute (resumably, replicating to the target), publish and summarise a study."""
    spec, base = load_spec(spec_path, base)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds: dict = {}
    pl = plan(spec, base, out)
    total = Outcome()
    jq = spec.jobqueue if use_jobqueue else None
    if use_jobqueue and jq is None:
        raise ConfigError("--jobqueue: the study file has no jobqueue: section")
    ctx = contextlib.nullcontext(client) if client is not None else None
    rounds = 0
    with ctx or _lazy_cluster(workers, scheduler, jq) as c:
        while True:
            rounds += 1
            o = execute(pl.tasks, client=c, retries=spec.retries,
                        progress=progress, fn=fn)  # fmt: skip
            total.ran += o.ran
            total.failed += o.failed
            total.results.update(o.results)
            if rounds == 1:
                total.skipped = o.skipped
            if spec.replicate is None or o.failed:
                break
            more = _widen(pl, spec)
            if not more:
                break
            seeds.update(more)
            pl = plan(spec, base, out, seeds)
    rows, summary = summarise(pl)
    counts = publish(pl)
    times = {}
    with contextlib.suppress(OSError, ValueError, KeyError):  # times of runs done before
        times = json.loads((out / "sweep.json").read_text())["run_times"]
    times.update({d: {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"]}
                  for d, r in total.results.items()})  # fmt: skip
    times = {t.run_dir: times[t.run_dir] for t in pl.tasks if t.run_dir in times}
    _write_rows(out / "runs.parquet", rows)
    _write_rows(out / "summary.parquet", summary)
    doc = {"study": spec.model_dump(mode="json"), "runs": len(pl.tasks), "ran": len(total.ran),
           "skipped": len(total.skipped), "failed": [[t.run_dir, e] for t, e in total.failed],
           "rounds": rounds, "tables": counts,
           "run_wall_s": sum(r["wall_s"] for r in times.values()),
           "run_cpu_s": sum(r["cpu_s"] for r in times.values()),
           "run_times": times}  # fmt: skip
    from airspace.results import tables

    tables.write_json_atomic(out / "sweep.json", doc)
    return {**doc, "summary": summary, "out_dir": str(out)}


@contextlib.contextmanager
def _lazy_cluster(workers, scheduler, jq):
    """A cluster started on first use (a rerun with nothing to do starts none)."""
    stack = contextlib.ExitStack()
    holder: list = []

    def get():
        if not holder:
            holder.append(stack.enter_context(cluster(workers, scheduler, jq)))
        return holder[0]

    with stack:
        yield _Lazy(get)


class _Lazy:
    def __init__(self, get):
        self._get = get

    def __call__(self):
        return self._get()


def _widen(pl: Plan, spec: StudySpec) -> dict:
    """Cells whose interval is still wider than the target -> their next seed list."""
    rep = spec.replicate
    _, summary = summarise(pl)
    by_cell: dict[tuple, list[int]] = {}
    for t in pl.tasks:
        by_cell.setdefault(t.labels[:-1], []).append(int(t.labels[-1][1]))
    out = {}
    for cell, seeds in by_cell.items():
        d = dict(cell)
        s = next((x for x in summary if x["metric"] == rep.metric
                  and all(str(x.get(k)) == v for k, v in d.items())), None)  # fmt: skip
        if s is None:
            continue
        if _half_width(s, rep.relative) > rep.half_width and len(seeds) < rep.max_seeds:
            nxt = max(seeds) + 1
            out[cell] = sorted(seeds) + list(range(nxt, nxt + min(rep.step,
                                                                  rep.max_seeds - len(seeds))))
    return out
