"""The urban-occlusion study's pipeline end to end (``experiments/urban_occlusion/run.py
--quick``): the street corner at the smallest offset for avoidance and IAFB, and a tiny street
sweep (procedural city, 6 drones, 20 s, none and iafb, two seeds) through the sweep machinery."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore")]


def _study():
    spec = importlib.util.spec_from_file_location(
        "urban_occlusion_run", ROOT / "experiments" / "urban_occlusion" / "run.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("urban_occlusion_run", mod)
    spec.loader.exec_module(mod)
    return mod


def test_quick_study_runs_and_iafb_keeps_its_corner_gain(tmp_path):
    assert _study().main(["--quick", "--out", str(tmp_path)]) == 0
    corner = {r["variant"]: r for r in csv.DictReader((tmp_path / "corner.csv").open())}
    # the intruder is on a collision course with the unimpeded own drone: avoidance sees it
    # only ~4 s before the closest approach and ends inside the NMAC cylinder; IAFB slows
    # before the corner, sees it earlier in time-to-go and passes well clear
    assert float(corner["avoidance"]["miss_m"]) < 15.0
    assert float(corner["iafb"]["miss_m"]) > 1.5 * float(corner["avoidance"]["miss_m"])
    assert float(corner["iafb"]["warning_s"]) > float(corner["avoidance"]["warning_s"])
    assert float(corner["iafb"]["own_v_at_seen_mps"]) < 0.8 * 10.0
    # the gain is not only IAFB arriving late: an intruder timed onto IAFB's own (slower)
    # arrival at the side street still passes farther than avoidance's
    m = corner["iafb_matched"]
    assert float(m["meet_s"]) > 19.0 + 5.0
    assert float(m["miss_m"]) > 1.5 * float(corner["avoidance"]["miss_m"])
    summ = list(csv.DictReader((tmp_path / "streets_summary.csv").open()))
    info = {r["plugin"]: float(r["mean"]) for r in summ if r["metric"] == "information_fraction"}
    assert info["none"] == 0.0 and info["iafb"] > 0.0  # IAFB's information mode is flown
    runs = list(csv.DictReader((tmp_path / "streets_runs.csv").open()))
    assert len(runs) == 4 and {r["seed"] for r in runs} == {"1", "2"}
    events = {r["plugin"]: r for r in csv.DictReader((tmp_path / "streets_events.csv").open())}
    assert int(events["iafb"]["into_information"]) > 0
    assert int(events["none"]["mode_changes"]) == 0
    doc = json.loads((tmp_path / "study.json").read_text())
    assert doc["streets"]["runs"] == 4 and doc["code"]["git_commit"]
