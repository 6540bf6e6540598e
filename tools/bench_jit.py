"""Measure the JIT cost of airspace's pairwise kernels: cold compile and warm cache reload.

Each measurement is a fresh subprocess that imports numba and ``airspace.kernels.api`` and makes
the first call of every public kernel entry point (``cpa``, ``conflicts_for_pairs``,
``detect_conflicts``, ``pairs_within`` horizontal and 3D), timing each step. "Cold" points
``NUMBA_CACHE_DIR`` at an empty directory, so everything compiles; "warm" reuses the directory
that the cold run filled, so numba loads machine code from its ``cache=True`` files. Runs
alternate cold and warm so machine load hits both alike; the table gives medians [min].

Usage::

    python tools/bench_jit.py [--reps 3]

Target: warm total (import plus first calls) under 2 s.

``--run`` also times the whole main job from a fresh process: ``python -m airspace run
worlds/city.yaml --agents 200 --duration 1`` (ten 0.1 s steps; once compiled they take
milliseconds, so this is the time to the first steps), cold and warm, alternating. It reports
the wall time to the end of the first simulation step and to the end of the run, and the CPU
time (user + sys) of the child process, its cold-start helper included (``airspace._precompile``:
on a cold cache a second process compiles the kernels from the other end, so on 2 cores the cold
wall time is about half the CPU time; ``--helper-off`` adds a row per tree without it). On a
shared machine the wall time mostly measures the other work; the CPU seconds are what the run
itself costs. ``--code``
runs the same table for other source trees (e.g. an export of an older commit), alternating with
this one, so the ratios come from one run. Targets: cold under 30 s, warm under 2 s.

``--functions`` runs the cold main job once in-process and lists every numba function that
compiled, with its CPU seconds (exclusive of the functions it compiled in turn) and how many
specialisations were built. ``--imports`` runs the warm main job under ``python -X importtime``
and lists the costliest imports with the module that brought each in.

Usage::

    python tools/bench_jit.py --run [--reps 2] [--code /tmp/old-tree] [--functions] [--kernels]
    python tools/bench_jit.py --imports
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _benchlib import env_for

CHILD = r"""
import json, time
t0 = time.perf_counter()
import numba  # noqa: F401
t1 = time.perf_counter()
import numpy as np
from airspace.kernels import api
t2 = time.perf_counter()
rng = np.random.default_rng(0)
pos = rng.uniform(0, 2000, (50, 3))
vel = rng.uniform(-50, 50, (50, 3))
out = {"import numba": t1 - t0, "import airspace.kernels.api": t2 - t1}
calls = {
    "cpa": lambda: api.cpa(pos, vel, pos[::-1], vel[::-1]),
    "conflicts_for_pairs": lambda: api.conflicts_for_pairs(
        pos, vel, pos[::-1], vel[::-1], 150.0, 30.0, 60.0),
    "detect_conflicts": lambda: api.detect_conflicts(pos, vel, 150.0, 30.0, 60.0),
    "pairs_within": lambda: api.pairs_within(pos, 500.0),
    "pairs_within 3D": lambda: api.pairs_within(pos, 500.0, horizontal=False),
}
for name, f in calls.items():
    t = time.perf_counter()
    f()
    out[name] = time.perf_counter() - t
out["total"] = time.perf_counter() - t0
print(json.dumps(out))
"""


def run(cache_dir: str) -> dict[str, float]:
    """Time one fresh subprocess with the given numba cache directory; return its steps [s]."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    res = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, check=True, capture_output=True, text=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


ROOT = Path(__file__).resolve().parents[1]
RUN_ARGS = ["run", "worlds/city.yaml", "--agents", "200", "--duration", "1", "--quiet", "--json"]

PROFILE = r"""
import collections, json, sys, time
from numba.core import event
stack, excl, sigs = [], collections.defaultdict(float), collections.defaultdict(int)

class Timer(event.Listener):
    def on_start(self, e):
        stack.append([time.process_time(), 0.0])

    def on_end(self, e):
        t0, inner = stack.pop()
        d = time.process_time() - t0
        f = e.data["dispatcher"].py_func
        name = f.__module__ + "." + f.__qualname__
        excl[name] += d - inner
        sigs[name] += 1
        if stack:
            stack[-1][1] += d

event.register("numba:compile", Timer())
from airspace import cli
t0 = time.process_time()
try:
    cli.app(sys.argv[1:], standalone_mode=False)
except SystemExit:
    pass
out = {"total": time.process_time() - t0, "functions": {k: [excl[k], sigs[k]] for k in excl}}
print(json.dumps(out))
"""


#: the cold main job's top-level compiles (called from Python), in order, as manifest lines
RECORD = r"""
import sys
from numba.core import event
depth, lines, seen = [0], [], set()

def path_of(disp):
    mod = sys.modules[disp.py_func.__module__]
    for name, obj in vars(mod).items():  # the module's attribute, or one of a wrapper's builds
        if obj is disp:
            return f"{mod.__name__}:{name}"
        for sub in ("serial", "parallel"):
            if getattr(obj, sub, None) is disp:
                return f"{mod.__name__}:{name}.{sub}"
    return None

class Recorder(event.Listener):
    def on_start(self, e):
        if depth[0] == 0 and e.data["dispatcher"].py_func.__module__.startswith("airspace"):
            where = path_of(e.data["dispatcher"])
            line = f"{where} {tuple(e.data['args'])!r}"
            if where and line not in seen:
                seen.add(line)
                lines.append(line)
        depth[0] += 1

    def on_end(self, e):
        depth[0] -= 1

event.register("numba:compile", Recorder())
from airspace import cli
try:
    cli.app(sys.argv[1:], standalone_mode=False)
except SystemExit:
    pass
print("\n".join(lines))
"""


def manifest(code: Path) -> None:
    """Write ``airspace/kernels/first_calls.txt``: the cold main job's kernels in the order it
    first compiles them (the helper of ``airspace._precompile`` compiles them from the back)."""
    with tempfile.TemporaryDirectory(prefix="airspace-bench-jit-") as tmp:
        res = subprocess.run(
            [sys.executable, "-c", RECORD, *RUN_ARGS, "--out", os.path.join(tmp, "out")],
            env={**_env(code, os.path.join(tmp, "cache")), "AIRSPACE_PRECOMPILE": "0"},
            cwd=code, check=True, capture_output=True, text=True,
        )  # fmt: skip
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("airspace")]
    head = ("# The main job's kernels (airspace run worlds/city.yaml --agents 200 --duration 1)\n"
            "# in the order a cold run first compiles them: module:function, argument types.\n"
            "# Written by tools/bench_jit.py --manifest; read by airspace/_precompile.py.\n")  # fmt: skip
    out = code / "airspace" / "kernels" / "first_calls.txt"
    out.write_text(head + "\n".join(lines) + "\n")
    print(f"{out}: {len(lines)} kernels")


def _env(code: Path, cache_dir: str) -> dict[str, str]:
    """A child's environment: ``code``'s package, numba's cache in ``cache_dir``."""
    return env_for(code, NUMBA_CACHE_DIR=cache_dir)


#: ``python -m airspace`` with the end of the first simulation step reported on stderr
FIRST_STEP = r"""
import sys, time, runpy
from airspace.ecs import world as _w
_plain = _w.World.step
def _step(self):
    _plain(self)
    if not getattr(_w, "_first_done", False):
        _w._first_done = True
        print(f"bench_jit first_step_at {time.time():.6f}", file=sys.stderr, flush=True)
_w.World.step = _step
sys.argv = ["airspace", *sys.argv[1:]]
runpy.run_module("airspace", run_name="__main__", alter_sys=True)
"""


def run_job(code: Path, cache_dir: str, out_dir: str, helper: bool = True) -> dict[str, float]:
    """One fresh ``airspace run`` of the main job: wall seconds to the end of the first step
    and in all, and the CPU seconds of the whole process (its cold-start helper included; with
    ``helper`` False, ``AIRSPACE_PRECOMPILE=0`` keeps it to one process)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t_epoch = time.time()
    t0 = time.perf_counter()
    env = _env(code, cache_dir)
    if not helper:
        env["AIRSPACE_PRECOMPILE"] = "0"
    res = subprocess.run(
        [sys.executable, "-c", FIRST_STEP, *RUN_ARGS, "--out", out_dir],
        env=env,
        cwd=code,
        check=True,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    first = [ln.split()[-1] for ln in res.stderr.splitlines() if ln.startswith("bench_jit first")]
    return {"wall": wall, "cpu": cpu, "first": float(first[0]) - t_epoch if first else float("nan")}


def run_table(codes: list[Path], reps: int, helper_off: bool = False) -> None:
    """Alternate cold and warm main-job runs over the source trees and print the table (with
    ``helper_off``, each tree also without its cold-start helper, alternating)."""
    variants = [(code, True) for code in codes]
    if helper_off:
        variants = [(code, on) for code in codes for on in (True, False)]
    res: dict[tuple[int, str], list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="airspace-bench-jit-") as tmp:
        for rep in range(reps):
            for c, (code, on) in enumerate(variants):
                cache = os.path.join(tmp, f"cache-{rep}-{c}")
                os.makedirs(cache)
                out = os.path.join(tmp, f"out-{c}")
                res.setdefault((c, "cold"), []).append(run_job(code, cache, out, on))
                res.setdefault((c, "warm"), []).append(run_job(code, cache, out, on))
    print()
    print(
        f"Main job ({' '.join(RUN_ARGS[:6])}), fresh processes, load "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, {reps} rep(s): median [min] s"
    )
    print()
    print("| code | cold: first step | cold CPU | cold wall | warm: first step | warm CPU "
          "| warm wall | CPU vs first |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    base = None
    for c, (code, on) in enumerate(variants):
        row = []
        for kind in ("cold", "warm"):
            for key in ("first", "cpu", "wall"):
                v = [r[key] for r in res[(c, kind)]]
                row.append(f"{statistics.median(v):.1f} [{min(v):.1f}]")
        cold_cpu = statistics.median(r["cpu"] for r in res[(c, "cold")])
        base = base or cold_cpu
        label = f"{code}" if on or not helper_off else f"{code} (helper off)"
        print(f"| {label} | {' | '.join(row)} | {cold_cpu / base:.2f} |")
    print()
    print("first step = wall seconds from starting the process to the end of the first "
          "simulation step (imports, config, world build, the first kernels' compiles or cache "
          "loads); CPU = user + sys of the whole child; wall = the whole run (ten steps and the "
          "results written). Targets: cold < 30 s, warm < 2 s.")  # fmt: skip


def functions_table(code: Path) -> None:
    """Run the cold main job in-process and list what numba compiled, by CPU seconds."""
    with tempfile.TemporaryDirectory(prefix="airspace-bench-jit-") as tmp:
        res = subprocess.run(
            [sys.executable, "-c", PROFILE, *RUN_ARGS, "--out", os.path.join(tmp, "out")],
            env=_env(code, os.path.join(tmp, "cache")),
            cwd=code,
            check=True,
            capture_output=True,
            text=True,
        )
    data = json.loads(res.stdout.strip().splitlines()[-1])
    fns = sorted(data["functions"].items(), key=lambda kv: -kv[1][0])
    compiled = sum(v[0] for _, v in fns)
    print()
    print(
        f"Cold main job in-process ({code}): {data['total']:.1f} CPU s in all, "
        f"{compiled:.1f} s in numba compiles"
    )
    print()
    print("| function | CPU [s] | specialisations |")
    print("|---|---|---|")
    for name, (sec, n) in fns:
        if sec >= 0.1:
            print(f"| {name} | {sec:.2f} | {n} |")
    rest = sum(v[0] for _, v in fns if v[0] < 0.1)
    print(f"| (others below 0.1 s) | {rest:.2f} | |")


def imports_table(code: Path, top: int = 15) -> None:
    """The warm main job under ``python -X importtime``: the costliest imports and who made them.

    One run fills a fresh cache, the next is timed. Modules at the top two levels of the import
    tree, by cumulative time, each with the module whose import (or call) brought it in.
    """
    with tempfile.TemporaryDirectory(prefix="airspace-bench-jit-") as tmp:
        cache, out = os.path.join(tmp, "cache"), os.path.join(tmp, "out")
        os.makedirs(cache)
        run_job(code, cache, out)  # fills the cache
        res = subprocess.run(
            [sys.executable, "-X", "importtime", "-c", FIRST_STEP, *RUN_ARGS, "--out", out],
            env=_env(code, cache),
            cwd=code,
            check=True,
            capture_output=True,
            text=True,
        )
    rows = []  # (cumulative us, depth, name), children before their parent as Python prints
    for line in res.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        _, cum_us, raw = line.split(":", 1)[1].split("|")
        rows.append((int(cum_us), (len(raw) - len(raw.lstrip()) - 1) // 2, raw.strip()))
    total = sum(c for c, d, _ in rows if d == 0)
    ranked = sorted(
        (
            (cum, name, next((r[2] for r in rows[i + 1 :] if r[1] < depth), "(a call)"))
            for i, (cum, depth, name) in enumerate(rows)
            if depth <= 1
        ),
        reverse=True,
    )[:top]
    print()
    print(f"Warm main job under python -X importtime ({code}): {total / 1e6:.2f} s of imports")
    print()
    print("| module | cumulative [s] | imported by |")
    print("|---|---|---|")
    for cum, name, parent in ranked:
        print(f"| {name} | {cum / 1e6:.3f} | {parent} |")


def main() -> None:
    """Alternate cold and warm runs and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--run", action="store_true", help="time the whole main job, cold and warm")
    ap.add_argument(
        "--code",
        action="append",
        type=Path,
        default=[],
        help="another source tree to run alternately with this one (repeatable)",
    )
    ap.add_argument("--functions", action="store_true", help="CPU seconds per numba function, cold")
    ap.add_argument("--helper-off", action="store_true",
                    help="with --run: each tree also with AIRSPACE_PRECOMPILE=0 (one process)")  # fmt: skip
    ap.add_argument("--imports", action="store_true", help="the warm job's costliest imports")
    ap.add_argument("--manifest", action="store_true",
                    help="write airspace/kernels/first_calls.txt from a cold main job")  # fmt: skip
    ap.add_argument(
        "--kernels", action="store_true", help="the kernel table too (the default alone)"
    )
    args = ap.parse_args()
    if args.manifest:
        manifest(ROOT)
        return
    if args.kernels or not (args.run or args.functions or args.imports):
        kernels_table(args.reps)
    if args.run:
        run_table([ROOT, *[c.resolve() for c in args.code]], args.reps, args.helper_off)
    if args.functions:
        functions_table(ROOT)
    if args.imports:
        imports_table(ROOT)


def kernels_table(reps: int) -> None:
    """The kernel entry points' import and first calls, cold and warm."""
    cold, warm, files = [], [], 0
    for _ in range(reps):
        with tempfile.TemporaryDirectory(prefix="airspace-numba-") as d:
            cold.append(run(d))
            warm.append(run(d))
            files = sum(len(f) for _, _, f in os.walk(d))
    print(
        f"python {sys.version.split()[0]}, load {os.getloadavg()[0]:.2f}, "
        f"{reps} cold + {reps} warm fresh subprocesses, {files} cache files"
    )
    print()
    print("| step | cold [s] | warm [s] | cold / warm |")
    print("|---|---|---|---|")
    for key in cold[0]:
        c = [r[key] for r in cold]
        w = [r[key] for r in warm]
        mc, mw = statistics.median(c), statistics.median(w)
        print(f"| {key} | {mc:.3f} [{min(c):.3f}] | {mw:.3f} [{min(w):.3f}] | {mc / mw:.0f}x |")
    print()
    print("Median [min] seconds. Target: warm total < 2 s.")


if __name__ == "__main__":
    main()
