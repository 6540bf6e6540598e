"""What the benchmarks in tools/ share: children that run another source tree's package.

A benchmark compares source trees by running its own cases (its script, this tree's worlds) in
fresh processes whose ``airspace`` is imported from the tree under test, alternately, so that a
shared machine's drift in speed falls on every tree alike.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def package_roots(code: Path) -> list[Path]:
    """Where source tree ``code``'s packages import from: its root (``airspace``) and each of
    its first-party plugins (``plugins/<name>/`` or ``plugins/<name>/src/``), so that a child
    runs that tree's guidance plugins too, not the installed ones."""
    roots = [Path(code)]
    for d in sorted(Path(code, "plugins").glob("*/")):
        roots.append(d / "src" if (d / "src").is_dir() else d)
    return roots


def env_for(code: Path, **extra: str) -> dict[str, str]:
    """The environment of a child that imports airspace and its first-party plugins from
    source tree ``code``."""
    own = {str(p) for p in package_roots(ROOT)}
    paths = [str(p) for p in package_roots(code)] + [
        p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and p not in own
    ]
    return {**os.environ, **extra, "PYTHONPATH": os.pathsep.join(paths)}


def run_child(script: str, args: list[str], code: Path, what: str) -> dict:
    """Run ``script`` with ``args`` on ``code``'s package; its last stdout line as JSON.

    A failed child ends the benchmark with one line (``what`` and the child's last error line)
    and exit code 2.
    """
    if not Path(code, "airspace").is_dir():
        print(f"{Path(script).name}: {code}: not a source tree of airspace", file=sys.stderr)
        sys.exit(2)
    out = subprocess.run([sys.executable, script, *args], capture_output=True, text=True,
                         cwd=code, env=env_for(code))  # fmt: skip
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
        print(f"{Path(script).name}: {what} on {code} failed: {last}", file=sys.stderr)
        sys.exit(2)
    return json.loads(out.stdout.strip().splitlines()[-1])


def add_pairing_args(ap: argparse.ArgumentParser) -> None:
    """The ``--reps`` and ``--code`` options of a benchmark that compares source trees."""
    ap.add_argument("--reps", type=int, default=1, help="runs per case and code (medians)")
    ap.add_argument("--code", action="append", default=[], type=Path, metavar="DIR",
                    help="another source tree, run alternately with this one (repeatable)")


def alternate(codes: list[Path], reps: int, run: Callable[[Path], dict]) -> dict[Path, list[dict]]:
    """``reps`` results of ``run(code)`` per code, the codes taking turns run by run."""
    runs: dict[Path, list[dict]] = {c: [] for c in codes}
    for _ in range(max(reps, 1)):
        for code in codes:
            runs[code].append(run(code))
    return runs


def span(values) -> str:
    """`` [lo-hi]`` of several values (one decimal), empty for one."""
    v = sorted(values)
    return f" [{v[0]:.1f}-{v[-1]:.1f}]" if len(v) > 1 else ""
