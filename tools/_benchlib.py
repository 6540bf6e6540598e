"""What the benchmarks in tools/ share: children that run another source tree's package.

A benchmark compares source trees by running its own cases (its script, this tree's worlds) in
fresh processes whose ``airspace`` is imported from the tree under test, alternately, so that a
shared machine's drift in speed falls on every tree alike.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def env_for(code: Path, **extra: str) -> dict[str, str]:
    """The environment of a child that imports airspace from source tree ``code``."""
    paths = [str(code)] + [
        p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and Path(p) != ROOT
    ]
    return {**os.environ, **extra, "PYTHONPATH": os.pathsep.join(paths)}


def run_child(script: str, args: list[str], code: Path, what: str) -> dict:
    """Run ``script`` with ``args`` on ``code``'s package; its last stdout line as JSON.

    A failed child ends the benchmark with one line (``what`` and the child's last error line)
    and exit code 2.
    """
    out = subprocess.run([sys.executable, script, *args], capture_output=True, text=True,
                         cwd=code, env=env_for(code))  # fmt: skip
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
        print(f"{Path(script).name}: {what} on {code} failed: {last}", file=sys.stderr)
        sys.exit(2)
    return json.loads(out.stdout.strip().splitlines()[-1])
