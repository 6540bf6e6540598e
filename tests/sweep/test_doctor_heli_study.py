"""The Doctor-heli study's full design: the committed sweep file is the study's FULL design."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import yaml

from airspace import sweep as sw

ROOT = Path(__file__).resolve().parents[2]
HERE = ROOT / "experiments" / "doctor_heli"


def _study():
    spec = importlib.util.spec_from_file_location("doctor_heli_study_spec", HERE / "study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sweep_full_yaml_is_the_full_design_with_a_measured_estimate():
    study = _study()
    doc = yaml.safe_load((HERE / "sweep_full.yaml").read_text())
    notes = doc.pop("notes")
    assert doc == study.study(study.FULL)  # regenerate with `study.py --estimate`
    spec, base = sw.load_spec(HERE / "sweep_full.yaml")
    cells = sw.cells(spec, base)
    labels = {tuple(dict(c[0]).values()) for c in cells}
    assert len(cells) == len(labels) == 2 * 3 * 3  # worlds x densities x plugins
    assert {dict(c[0])["plugin"] for c in cells} == {"none", "tcas", "mvp"}
    assert len({dict(c[0])["density"] for c in cells} - {"0"}) == 2  # two traffic densities
    for path in {c[1] for c in cells}:
        assert path.exists()
    # at least 100 dispatches in every cell (they depend on the world and seed only)
    assert min(notes["dispatches_per_cell"].values()) >= 100
    assert notes["runs"] == len(cells) * len(spec.seeds)
    assert notes["cpu_hours"] > 0


def test_the_study_imports_no_pandas(tmp_path):
    import subprocess
    import sys

    code = (f"import sys, runpy, pathlib; m = runpy.run_path({str(HERE / 'study.py')!r}); "
            f"m['summarise'](m['QUICK'], pathlib.Path({str(tmp_path)!r})); "
            "print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()  # fmt: skip
    assert out == "False"
