"""The ``airspace`` command line. Thin by rule: parse, call the library, print.

Exit codes: 0 ok, 2 the input is wrong (config, world file, plugin not loadable), 1 the run
failed. Progress and logs go to stderr; ``--json`` prints one JSON object on stdout.
"""

from __future__ import annotations

import json
import logging
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from airspace import __version__
from airspace.config.overrides import cli_overrides as _overrides
from airspace.errors import AirspaceError, ConfigError

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    help="airspace: traffic-scale urban airspace simulation among 3D buildings.\n\n"
    "Run a scenario with `airspace run worlds/city.yaml --agents 200`; results are Parquet "
    "tables plus a manifest in the output folder.",
)

Overrides = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override any field: KEY=VALUE, e.g. --set run.seed=7 "
        "--set fleets.0.count=50 (value parsed as YAML).",
    ),
]


@contextmanager
def user_errors():
    """AirspaceError -> its message on stderr and its exit code, without a traceback."""
    try:
        yield
    except AirspaceError as exc:
        import re

        located = isinstance(exc, ConfigError)
        for line in str(exc).splitlines():
            plain = located or line.startswith(("error", "  ")) or re.match(r"^\S+:\d+:\d+: ", line)
            typer.echo(line if plain else f"error: {line}", err=True)
        raise typer.Exit(exc.exit_code) from None


@contextmanager
def located(resolved):
    """Errors found while building the world (assets, names in the city) get a file position."""
    import re

    from airspace.errors import AssetError

    try:
        yield
    except (ConfigError, AssetError) as exc:
        msg = str(exc)
        if re.match(r"^\S+:\d+:\d+: ", msg) or msg.startswith("--"):
            raise
        m = re.match(r"^([A-Za-z_]\w*(?:\.\w+)*): ", msg)
        if m:
            loc = tuple(int(p) if p.isdigit() else p for p in m[1].split("."))
            raise ConfigError(f"{resolved.where(loc)}: {msg}") from None
        if isinstance(exc, AssetError) and getattr(resolved.scenario.city, "path", None):
            raise ConfigError(f"{resolved.where(('city', 'path'))}: city.path: {msg}") from None
        raise


ForceLarge = Annotated[
    bool,
    typer.Option(
        "--force-large",
        help="Run even when the estimated cost (aircraft x steps, buildings, memory) exceeds "
        "the limits (same as --set run.allow_large=true).",
    ),
]


@app.command()
def run(
    world: Annotated[Path, typer.Argument(help="Scenario YAML (city + traffic).")],
    agents: Annotated[
        int | None,
        typer.Option(
            "--agents", "-n", min=0, help="Aircraft kept airborne (scales the random-route fleets)."
        ),
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="Simulated seconds (run.duration_s), > 0."),
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Run seed (run.seed).")] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Results folder [default: results/<scenario>-<config sha12>]."
        ),
    ] = None,
    overrides: Overrides = None,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    profile: Annotated[bool, typer.Option("--profile", help="Print wall time per system.")] = False,
    backend: Annotated[str, typer.Option(help="Ray backend: embree or numpy.")] = "embree",
    force_large: ForceLarge = False,
) -> None:
    """Run WORLD and write Parquet results (trajectories, events, agents, encounters)."""
    from airspace import api

    with user_errors():
        ov = _overrides(overrides, agents, duration, seed, world)
        if force_large:
            ov.append(("run.allow_large=true", "--force-large"))
        resolved = api.load(world, ov)
    out_dir = out or Path("results") / f"{world.stem}-{resolved.sha256[:12]}"
    show = not (quiet or json_out) and sys.stderr.isatty()
    if not quiet:
        _note_default_fleets(world, resolved)
    cold = not quiet and _kernels_cold()
    if cold:
        typer.echo("compiling kernels (first run only, about half a minute)", err=True)
    from airspace import _precompile

    _precompile.start()  # a cold cache: the second core compiles the kernels from the back
    with user_errors():
        if show:
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            cols = (
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[info]}"),
                TimeRemainingColumn(),
            )
            with Progress(*cols, transient=True, console=_stderr()) as bar:
                first = "compiling kernels" if cold else world.name
                task = bar.add_task(first, total=resolved.scenario.run.duration_s, info="")

                def progress(t: float, total: float, n: int) -> None:
                    bar.update(task, completed=t, info=f"t={t:,.0f} s  airborne={n}",
                               description=world.name)  # fmt: skip

                with located(resolved):
                    summary = _run_api(api, resolved, out_dir, progress, backend)
        else:
            with located(resolved):
                summary = _run_api(api, resolved, out_dir, None, backend)
    if json_out:
        typer.echo(json.dumps(summary.to_dict(), sort_keys=True))
    else:
        _print_summary(summary, profile)
    if summary.status != "complete":
        # interrupted by a signal: the shell convention 128 + signal number (130, 143)
        raise typer.Exit(128 + summary.signal if summary.signal else 1)


def _stderr():
    from rich.console import Console

    return Console(stderr=True)


def _kernels_cold() -> bool:
    """True when numba's on-disk cache holds no valid entry for the kernels every step calls.

    Cheap: reads the small cache index of each kernel of ``airspace.kernels.dynamics`` (course
    keeping, envelope, integration: every run compiles them) and checks that it matches the
    current source and numba; never compiles. False when numba's cache layout is not known.
    """
    try:
        from numba.core.registry import CPUDispatcher

        from airspace.kernels import dynamics

        for f in vars(dynamics).values():
            cache_file = getattr(getattr(f, "_cache", None), "_cache_file", None)
            stale = cache_file is not None and not cache_file._load_index()  # {}: missing/stale
            if isinstance(f, CPUDispatcher) and stale:
                return True
        return False
    except Exception:  # a hint only; never stop a run over it
        return False


def _note_default_fleets(world: Path, resolved) -> None:
    """Say what a scenario without ``fleets:`` flies (the schema's default fleet)."""
    from airspace.config import yamlio

    try:
        doc = yamlio.load_yaml(world)
    except Exception:  # load() has already accepted the file
        return
    if isinstance(doc.data, dict) and "fleets" not in doc.data:
        f = resolved.scenario.fleets[0]
        typer.echo(f"note: {world} has no `fleets:`; flying the default fleet {f.name!r}: "
                   f"{f.count} x {f.aircraft}, guidance {f.guidance}, random routes "
                   "(add a `fleets:` section to choose)", err=True)  # fmt: skip


def _rate(x) -> str:
    return "-" if x is None else f"{x:,.2f} per flight hour"


def _print_summary(s, profile: bool) -> None:
    from rich.table import Table

    t = Table(title=f"airspace run: {s.status}", show_header=False)
    guid = "; ".join(f"{k}: {v}" for k, v in s.guidance_by_fleet.items())
    rows = [
        ("results", s.out_dir),
        ("guidance", guid),
        ("agents flown", f"{s.agents:,} (peak airborne {s.peak_airborne:,})"),
        *([("waiting to depart", f"{s.waiting_departures:,} (no start clear of the others' "
                                 "separation cylinders)")] if s.waiting_departures else []),
        ("flight hours", f"{s.flight_hours:,.2f}"),
        ("losses of separation", f"{s.los_events:,} ({_rate(s.los_per_flight_hour)})"),
        ("NMACs", f"{s.nmac_events:,} ({_rate(s.nmac_per_flight_hour)})"),
        ("collisions", f"{s.collisions:,} ({_rate(s.collisions_per_flight_hour)})"),
        ("arrivals", f"{s.arrivals:,}"),
        ("simulated", f"{s.sim_seconds:,.1f} s"),
        ("wall", f"{s.wall_seconds:,.1f} s"),
        ("  world build", f"{s.build_seconds:,.1f} s"),
        ("  kernel compile and load", f"{s.compile_seconds:,.1f} s"),
        ("real-time factor", f"{s.realtime_factor:,.1f}x (stepping only)"),
    ]
    for k, v in rows:
        t.add_row(k, v)
    con = _stderr()
    con.print(t)
    if profile:
        p = Table(title="wall time per system", show_header=True)
        p.add_column("system")
        p.add_column("total s", justify="right")
        p.add_column("share", justify="right")
        total = sum(s.timings_s.values()) or 1.0
        for name, sec in sorted(s.timings_s.items(), key=lambda kv: -kv[1]):
            p.add_row(name, f"{sec:.3f}", f"{100 * sec / total:.1f} %")
        con.print(p)


@app.command()
def validate(
    world: Annotated[Path, typer.Argument(help="Scenario YAML to check.")],
    overrides: Overrides = None,
    force_large: ForceLarge = False,
) -> None:
    """Check WORLD without running it: schema, plugin parameters, city and mission references."""
    from airspace import runner
    from airspace.config import schema

    with user_errors():
        ov = list(overrides or [])
        if force_large:
            ov.append(("run.allow_large=true", "--force-large"))
        resolved = schema.load(world, ov)
        with located(resolved):
            runner.build_world(resolved)  # city, plugins and missions really build
    typer.echo(f"ok  {world}  config sha256 {resolved.sha256[:12]}")


@app.command("plugins")
def list_plugins(
    json_out: Annotated[bool, typer.Option("--json", help="JSON on stdout.")] = False,
) -> None:
    """List installed guidance plugins: name, version, distribution, summary, parameters."""
    from airspace.errors import PluginError
    from airspace.guidance import registry

    with user_errors():
        names = list(registry.available())
    rows, broken = [], []
    for name in names:  # one broken plugin must not hide the others
        try:
            rows.append(registry.describe(name))
        except PluginError as exc:
            broken.append({"name": name, "error": str(exc)})
    if json_out:
        typer.echo(json.dumps(rows + broken, indent=2))
    else:
        for r in rows:
            typer.echo(f"{r['name']:<20} {r['distribution']} {r['version']}  {r['summary']}")
            for k, v in r["params"].items():
                unit = f" [{v['unit']}]" if v.get("unit") else ""
                typer.echo(f"    {k} = {json.dumps(v['default'])}{unit}")
        for b in broken:
            typer.echo(f"{b['name']:<20} BROKEN: {b['error']}", err=True)
    if broken:
        raise typer.Exit(2)


@app.command()
def compare(
    world: Annotated[Path, typer.Argument(help="Scenario YAML (city + traffic).")],
    guidance: Annotated[
        str,
        typer.Option(
            "--guidance", "-g", help="Comma-separated plugins, e.g. iafb,avoidance,tcas,mvp,none."
        ),
    ] = "none",
    agents: Annotated[int | None, typer.Option("--agents", "-n", min=0)] = None,
    seeds: Annotated[int, typer.Option("--seeds", "-k", min=1, help="Seeds per plugin.")] = 3,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Simulated seconds, > 0.")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Folder [default: results/compare-<world>].")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", "-j", min=1, help="Worker processes [default: CPU count]."),
    ] = None,
    overrides: Overrides = None,
    fleet: Annotated[
        list[str] | None,
        typer.Option(
            "--fleet",
            "-f",
            help="Fleet to switch plugins on (repeatable) [default: the random-route fleets].",
        ),
    ] = None,
    plugin_set: Annotated[
        list[str] | None,
        typer.Option(
            "--plugin-set",
            "-P",
            help="A plugin parameter for the runs of that plugin: PLUGIN.KEY=VALUE, "
            "e.g. -P avoidance.r0_m=150 (others keep the plugin's defaults).",
        ),
    ] = None,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout.")
    ] = False,
) -> None:
    """Run every plugin on the same traffic and seeds; report metrics with 95 % CIs.

    Writes comparison.parquet (one row per run), summary.parquet, report.md and PNG plots.
    A rerun skips the runs that are already complete.
    """
    from airspace import compare as cmp

    names = [g.strip() for g in guidance.split(",") if g.strip()]
    if not names:
        typer.echo(f"--guidance: {guidance!r} names no plugin; give e.g. iafb,none", err=True)
        raise typer.Exit(2)
    if seeds < 5 and not json_out:
        typer.echo(f"note: {seeds} seeds give rough intervals; use --seeds 10 or more for "
                   "conclusions (finished runs are reused)", err=True)  # fmt: skip
    out_dir = out or Path("results") / f"compare-{world.stem}"
    done = []

    def progress(job) -> None:
        done.append(job)
        if not json_out:
            typer.echo(f"  done {job.guidance} seed {job.seed}", err=True)

    with user_errors():
        res = cmp.compare(
            world,
            names,
            seeds=seeds,
            agents=agents,
            duration_s=duration,
            out=out_dir,
            workers=workers or cmp.default_workers(),
            overrides=list(overrides or []),
            progress=progress,
            plugin_params=list(plugin_set or []),
            fleets=list(fleet or []),
        )
    if json_out:
        typer.echo(json.dumps(res, default=float))
        return
    from rich.table import Table

    t = Table(title=f"airspace compare: {world.name} ({seeds} seeds; mean [95 % CI])")
    t.add_column("metric")
    for g in names:
        t.add_column(g, justify="right")
    for m, (title, unit, _) in cmp.METRICS.items():
        row = []
        for g in names:
            r = next(x for x in res["summary"] if x["guidance"] == g and x["metric"] == m)
            row.append(f"{cmp._fmt(r['mean'])} [{cmp._fmt(r['ci_low'])}, {cmp._fmt(r['ci_high'])}]")
        t.add_row(f"{title}{f' [{unit}]' if unit else ''}", *row)
    _stderr().print(t)
    typer.echo(str(out_dir / "report.md"))


@app.command()
def sweep(
    study: Annotated[Path, typer.Argument(help="Study file (YAML): scenarios, grid, seeds.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Folder [default: results/sweep-<file>].")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", "-j", min=1,
                     help="LocalCluster worker processes [default: CPU count]."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Address of a running Dask scheduler (tcp://host:8786)."),
    ] = None,
    jobqueue: Annotated[
        bool,
        typer.Option("--jobqueue",
                     help="Run on the study file's jobqueue: cluster (Slurm, PBS; dask-jobqueue)."),
    ] = False,
    json_out: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout.")
    ] = False,
) -> None:
    """Run a study (grid of override sets x plugins x seeds) on Dask, one task per run.

    Writes OUT/runs/<axis>=<label>/.../seed=<k>/ (run folders), one hive-partitioned Parquet
    dataset per table (OUT/agents/..., OUT/events/...), runs.parquet, summary.parquet and
    sweep.json. A rerun skips the runs that are already complete.
    """
    from airspace import sweep as sw

    out_dir = out or Path("results") / f"sweep-{study.stem}"

    def progress(kind: str, task, done: int, total: int) -> None:
        if not json_out:
            where = "/".join(f"{k}={v}" for k, v in task.labels)
            typer.echo(f"  [{done}/{total}] {kind:<7} {where}", err=True)

    with user_errors():
        res = sw.sweep(study, out_dir, workers=workers, scheduler=scheduler,
                       use_jobqueue=jobqueue, progress=progress)  # fmt: skip
    if json_out:
        typer.echo(json.dumps(res, default=float))
    else:
        typer.echo(f"{res['runs']} runs: {res['ran']} ran, {res['skipped']} already complete, "
                   f"{len(res['failed'])} failed; {out_dir}", err=True)  # fmt: skip
        for run_dir, err in res["failed"]:
            typer.echo(f"error: {run_dir}: {err}", err=True)
        typer.echo(str(out_dir))
    if res["failed"]:
        raise typer.Exit(1)


@app.command()
def schema() -> None:
    """Print the JSON Schema of scenario files (for editor completion)."""
    from airspace.config.schema import json_schema

    typer.echo(json.dumps(json_schema(), indent=1))


@app.command()
def plot(
    run_dir: Annotated[Path, typer.Argument(help="A results folder of `airspace run`.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="PNG path [default: RUN_DIR/plot.png].")
    ] = None,
    color: Annotated[
        str, typer.Option("--color", help="Colour tracks by altitude, guidance or fleet.")
    ] = "altitude",
    fleet: Annotated[
        list[str] | None,
        typer.Option("--fleet", "-f", help="Only this fleet's tracks and events (repeatable)."),
    ] = None,
    events: Annotated[
        str,
        typer.Option("--events", help="Event kinds to draw, comma-separated, or 'none'."),
    ] = "los_start,nmac,collision,ground_collision",
) -> None:
    """Draw a figure of the run: plan view with buildings, tracks and conflict density, altitude
    over time, and the run's numbers."""
    from airspace.city.plot import plot_run

    kinds = [] if events.strip() == "none" else [k.strip() for k in events.split(",") if k.strip()]
    with user_errors():
        png = out or run_dir / "plot.png"
        if png.is_dir():  # a folder: the default file name inside it
            png = png / "plot.png"
        elif png.suffix.lower() != ".png":
            raise ConfigError(f"--out {png}: give a .png file or a folder")
        city = _city_of_run(run_dir)
        png = plot_run(run_dir, png, city, color_by=color, fleets=fleet or None, events=kinds)
    typer.echo(str(png))


@app.command()
def view(
    run_dir: Annotated[Path, typer.Argument(help="A results folder (run, compare run, missions).")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="HTML path [default: RUN_DIR/view.html].")
    ] = None,
    tiles: Annotated[
        str | None,
        typer.Option(
            "--tiles",
            help="Raster tile URL for a basemap, e.g. "
            "https://tile.openstreetmap.org/{z}/{x}/{y}.png (the page then loads tiles from "
            "it; without it the page needs no network).",
        ),
    ] = None,
    max_points: Annotated[
        int,
        typer.Option("--max-points", min=0, help="Trajectory samples drawn at most "
                     "(longer runs keep every k-th sample per flight); 0: all."),  # fmt: skip
    ] = 100_000,
) -> None:
    """Write one self-contained HTML page to watch the run in 3-D (deck.gl, works offline)."""
    from airspace.view import write_view

    if tiles is not None and not all(k in tiles for k in ("{z}", "{x}", "{y}")):
        typer.echo("--tiles: the URL needs {z}, {x} and {y}", err=True)
        raise typer.Exit(2)
    with user_errors():
        city = _city_of_run(run_dir)
        stats = write_view(run_dir, out or run_dir / "view.html", city, max_points=max_points,
                        tiles=tiles)  # fmt: skip
    kept = "all" if stats.stride == 1 else f"every {stats.stride}th per flight"
    typer.echo(f"{stats.agents:,} flights, {stats.points_drawn:,} of {stats.points_recorded:,} samples "
               f"({kept}), {stats.events:,} events, {stats.buildings:,} buildings, "
               f"{stats.bytes / 1e6:.1f} MB", err=True)  # fmt: skip
    typer.echo(str(stats.path))


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(help="A results folder of `airspace run`.")],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Parquet path [default: RUN_DIR/traffic.parquet]."),
    ] = None,
    epoch: Annotated[str, typer.Option(help="UTC time of t = 0.")] = "2026-01-01T00:00:00Z",
    fmt: Annotated[
        str,
        typer.Option("--format", "-f", help="traffic (Parquet), czml, kml, geojson or scn."),
    ] = "traffic",
    crs: Annotated[
        str | None,
        typer.Option("--crs", help="geojson/traffic: also a projected frame, e.g. EPSG:3067."),
    ] = None,
    every: Annotated[
        float, typer.Option("--every", help="scn: seconds between ADDWPT points.", min=0.01)
    ] = 10.0,
    plan: Annotated[
        bool, typer.Option("--plan", help="scn: the initial plan instead of the flown tracks.")
    ] = False,
) -> None:
    """Export trajectories: traffic/OpenSky Parquet, CZML, KML, GeoJSON or a BlueSky scenario."""
    import numpy as np

    from airspace.results.export import export_run

    try:
        np.datetime64(epoch.rstrip("Z"), "ns")
    except ValueError:
        typer.echo(f"--epoch: {epoch!r} is not a UTC time; give e.g. 2026-01-01T00:00:00Z",
                   err=True)  # fmt: skip
        raise typer.Exit(2) from None
    if out is not None and out.is_dir():
        typer.echo(f"--out: {out} is a folder; give a file path", err=True)
        raise typer.Exit(2)
    with user_errors():
        path = export_run(run_dir, fmt, out, epoch=epoch, crs=crs, every_s=every,
                          city=_city_of_run, plan=plan)  # fmt: skip
    typer.echo(str(path))


@app.command("import-scn")
def import_scn(
    scn_file: Annotated[Path, typer.Argument(help="A BlueSky scenario (.scn).")],
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Scenario YAML [default: SCN_FILE with .yaml]."),
    ] = None,
    strict: Annotated[
        bool, typer.Option("--strict", help="Anything not understood is an error (exit 2).")
    ] = False,
    duration: Annotated[
        float | None, typer.Option("--duration", help="run.duration_s [default: HOLD or plan].")
    ] = None,
) -> None:
    """Convert a BlueSky scenario into an airspace scenario with explicit timed flights."""
    from airspace.interop.scn_cli import import_scn as do_import

    with user_errors():
        path = do_import(scn_file, out, strict=strict, duration_s=duration)
    typer.echo(str(path))


def _city_of_run(run_dir: Path):
    from airspace.results.export import city_of_run

    return city_of_run(run_dir)


def _run_api(api, resolved, out_dir, progress, backend):
    """One run through the public API; tables go to ``out_dir`` only (a long run's
    trajectories need not fit in memory)."""
    return api.run(resolved, out=out_dir, progress=progress, backend=backend,
                   in_memory=False).summary  # fmt: skip


def _version(value: bool) -> None:
    if value:
        typer.echo(f"airspace {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log to stderr.")] = False,
) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        stream=sys.stderr,
        format="%(levelname)s %(name)s: %(message)s",
    )


def _mount_world() -> None:
    try:
        from airspace.city.cli import world_app
    except ImportError:  # pragma: no cover - the world commands ship with airspace.city
        return
    app.add_typer(world_app, name="world", help="Inspect and export world files.")


_mount_world()


def _click():
    """The click that typer uses (recent typer vendors its own copy)."""
    try:
        from typer import _click as click  # type: ignore[attr-defined]
    except ImportError:  # pragma: no cover - typer on the public click
        import click
    return click


def _usage_line(self, file=None) -> None:
    """A command-line usage error as one ``--option: message`` line (no usage banner)."""
    click = _click()

    param = getattr(self, "param", None)
    msg = self.format_message()
    option = getattr(self, "option_name", None)  # NoSuchOption, BadOptionUsage
    if option:
        name = option
        msg = msg.replace(f"No such option: {option}", "no such option")
        msg = msg.replace(f"Option '{option}' requires", "requires").strip()
    elif param is not None and getattr(param, "opts", None):
        name = param.opts[0] if param.param_type_name == "option" else str(param.name).upper()
        msg = msg.split(": ", 1)[-1] if msg.startswith("Invalid value") else msg
    else:  # an unknown command or a stray argument: named like a positional argument
        name = "COMMAND" if msg.startswith("No such command") else "ARGS"
        cmd = self.ctx.command_path if self.ctx is not None else "airspace"
        msg = f"{msg[0].lower()}{msg[1:].rstrip('.')} (see {cmd} --help)"
    click.echo(f"{name}: {msg}", err=True)


def main() -> None:
    """Console-script entry point."""
    click = _click()

    if not getattr(click.exceptions.UsageError, "_airspace", False):
        show = click.exceptions.UsageError.show

        def one_line(self, file=None):
            if type(self).__name__ == "NoArgsIsHelpError":  # a bare command prints its help
                return show(self, file)
            try:
                return _usage_line(self, file)
            except Exception:
                return show(self, file)

        click.exceptions.UsageError.show = one_line
        click.exceptions.UsageError._airspace = True
    app()


if __name__ == "__main__":
    main()
