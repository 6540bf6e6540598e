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


def test_response_time_censors_unfinished_missions():
    """A dispatch whose aircraft never reached the scene counts, censored at the run's end:
    dropping it would make a law that stops missions look fast."""
    import numpy as np

    study = _study()
    rows = [{"response_time_s": 100.0, "t_dispatch_s": 0.0, "run_end_s": 1800.0},
            {"response_time_s": 300.0, "t_dispatch_s": 100.0, "run_end_s": 1800.0},
            {"response_time_s": None, "t_dispatch_s": 1500.0, "run_end_s": 1800.0},
            {"response_time_s": None, "t_dispatch_s": 200.0, "run_end_s": 1800.0}]  # fmt: skip
    t, seen = study.response_observations(rows)
    assert np.allclose(t, [100.0, 300.0, 300.0, 1600.0])
    assert seen.tolist() == [True, True, False, False]
    r = study.censored_response(rows, np.random.default_rng(0), b=50)
    # Kaplan-Meier: S = 3/4 after 100 s, 3/4 * (1 - 1/3) = 1/2 after 300 s -> median 300 s
    assert r["resp_km_median_s"] == 300.0
    # restricted mean to 900 s: 100 * 1 + 200 * 3/4 + 600 * 1/2 = 550 s
    assert abs(r["resp_rmst_s"] - 550.0) < 1e-9
    # the on-scene-only mean (200 s) is what dropping the censored dispatches would report
    assert r["resp_rmst_s"] > 200.0
