"""The plugin SDK: one import for plugins, ``none`` from the core, no engine internals."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import airspace.guidance as sdk
from airspace.guidance import registry

PLUGINS = Path(__file__).resolve().parents[2] / "plugins"


def test_sdk_exports_what_the_contract_names():
    for name in sdk.__all__:
        assert getattr(sdk, name) is not None, name
    from airspace.ecs.column import Col
    from airspace.kernels import api

    assert sdk.Col is Col
    assert sdk.conflicts_for_pairs is api.conflicts_for_pairs


def test_none_is_the_cores_own_law_and_resolves_by_name():
    assert registry.load("none") is sdk.NoGuidance
    info = registry.available()["none"]
    assert (info.dist, info.target) == ("airspace", "airspace.guidance.builtin:NoGuidance")
    assert registry.class_problems(sdk.NoGuidance) == []
    # the paper distribution's old entry point target still imports, and is the same class
    from airspace_guidance_paper.plugins import NoGuidance

    assert NoGuidance is sdk.NoGuidance


def test_importing_the_sdk_loads_no_numba_and_no_plugin():
    code = (
        "import sys, airspace.guidance\n"
        "bad = [m for m in sys.modules if m == 'numba' or m.startswith('airspace_guidance_')\n"
        "       or m.startswith('airspace.kernels') or m.startswith('airspace.systems')]\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_plugins_import_airspace_only_through_the_sdk():
    allowed = {"airspace.guidance", "airspace.testing"}
    bad = []
    for path in sorted(PLUGINS.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            mods = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                mods = [node.module]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            for m in mods:
                if (m == "airspace" or m.startswith("airspace.")) and m not in allowed:
                    in_tests = "tests" in path.parts
                    if not in_tests:
                        bad.append(f"{path.relative_to(PLUGINS)}:{node.lineno}: {m}")
    assert not bad, bad
