"""The comparison's dispersal metric: position samples outside the world's box."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from airspace.results.metrics import OUTSIDE_MARGIN_M, _outside_fraction


def _run_dir(tmp_path, xs, ys, bounds):
    pq.write_table(pa.table({"x_m": np.asarray(xs, float), "y_m": np.asarray(ys, float)}),
                   tmp_path / "trajectories.parquet")  # fmt: skip
    man = {"city": {"bounds_m": bounds}}
    (tmp_path / "manifest.json").write_text(json.dumps(man))
    return tmp_path, man


def test_counts_samples_beyond_the_margin_only(tmp_path):
    box = [[-1000.0, -1000.0, 0.0], [1000.0, 1000.0, 500.0]]
    edge = 1000.0 + OUTSIDE_MARGIN_M
    xs = [0.0, 999.0, edge - 1.0, edge + 1.0, 0.0, -edge - 1.0, 0.0, 0.0]
    ys = [0.0, 0.0, 0.0, 0.0, edge + 1.0, 0.0, -edge + 1.0, 5000.0]
    d, man = _run_dir(tmp_path, xs, ys, box)
    assert _outside_fraction(d, man) == 4 / 8  # x beyond +/-, y beyond + and far


def test_no_box_or_no_samples_is_nan(tmp_path):
    d, man = _run_dir(tmp_path, [], [], [[0, 0, 0], [1, 1, 1]])
    assert np.isnan(_outside_fraction(d, man))
    assert np.isnan(_outside_fraction(d, {"city": {}}))
