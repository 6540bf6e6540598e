"""Plugin discovery and loading: metadata only, lazy imports, every problem at once."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import EntryPoint

import pytest
from typer.testing import CliRunner

from airspace.cli import app
from airspace.errors import PluginError
from airspace.guidance import registry


def test_listing_imports_no_plugin_and_loading_imports_only_the_named_one():
    code = (
        "import sys\n"
        "from airspace.guidance import registry\n"
        "names = set(registry.available())\n"
        "assert {'none', 'iafb', 'tcas', 'mvp'} <= names, names\n"
        "mods = [m for m in sys.modules if m.startswith('airspace_guidance_')]\n"
        "assert not mods, mods\n"
        "registry.load('tcas')\n"
        "mods = sorted({m.split('.')[0] for m in sys.modules if m.startswith('airspace_guidance_')})\n"
        "assert mods == ['airspace_guidance_tcas'], mods\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_unknown_plugin_suggests_the_closest_name():
    with pytest.raises(PluginError, match="did you mean 'tcas'"):
        registry.load("tcass")


def test_invalid_class_reports_every_problem_at_once():
    class Bad:
        name = "bad"
        api_version = 99

        def decide(self, batch):
            return None

    with pytest.raises(PluginError) as exc:
        registry.register(Bad)
    msg = str(exc.value)
    for part in ("api_version=99", "missing class attribute 'Params'", "'summary'",
                 "'state_columns'", "'modes'", "decide(self, batch, out)"):  # fmt: skip
        assert part in msg, part


def test_same_name_from_two_distributions_is_an_error(monkeypatch):
    class Dist:
        def __init__(self, name):
            self.name, self.version = name, "1.0"

    eps = [EntryPoint("dup", "pkg_a:Plugin", registry.GROUP),
           EntryPoint("dup", "pkg_b:Plugin", registry.GROUP)]  # fmt: skip
    for ep, d in zip(eps, ("dist-a", "dist-b"), strict=True):
        object.__setattr__(ep, "dist", Dist(d))
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    with pytest.raises(PluginError, match="provided twice: by dist-a 1.0 and by dist-b 1.0"):
        registry.available()


def test_plugins_command_lists_versions_summaries_and_parameters():
    r = CliRunner().invoke(app, ["plugins", "--json"])
    assert r.exit_code == 0, r.output
    rows = {x["name"]: x for x in json.loads(r.stdout)}
    assert rows["tcas"]["distribution"] == "airspace-guidance-tcas"
    assert rows["tcas"]["version"]
    assert rows["iafb"]["params"]["r0_m"]["default"] is None  # from the scenario's separation
    assert rows["iafb"]["params"]["i_r"]["default"] == 0.9
    assert rows["iafb"]["params"]["r0_m"]["unit"] == "m"
    assert rows["none"]["summary"]
    assert "course" in rows["mvp"]["modes"]
