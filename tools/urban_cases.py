"""Measure the street cases below the rooftops (tests/validation/scenarios): the building guard
and IAFB between walls.

    python tools/urban_cases.py            # prints a Markdown table per case

Street canyon: building collisions of the two head-on drones for every plugin and lateral
offset, with the guard on and off, and IAFB's speed flown alone along the street with the
paper's information rule (``info_basis: focus``) and against the airspace (the default).
Street corner: closest approach to the non-cooperative drone for each offset of the own drone
from the corner, and the worst case per plugin. Each run is a plain ``airspace.run``.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "urban_cases", ROOT / "tests" / "validation" / "urban_cases.py"
)
u = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("urban_cases", u)
_spec.loader.exec_module(u)


def main() -> None:
    t0 = time.perf_counter()
    print(f"# street cases, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
    print("## canyon: building collisions (two drones), min distance between them [m]\n")
    print("| plugin | guard | " + " | ".join(f"offset {d:g} m" for d in u.CANYON_OFFSETS_M) + " |")
    print("|---|---|" + "---|" * len(u.CANYON_OFFSETS_M))
    for plugin in u.PLUGINS:
        for guard in (False, True):
            cells = []
            for d in u.CANYON_OFFSETS_M:
                o = u.canyon(plugin, d, guard=guard)
                cells.append(f"{o.collisions} ({o.min_distance_m:.1f})")
            print(f"| {plugin} | {'on' if guard else 'off'} | " + " | ".join(cells) + " |")
    print("\n## canyon: IAFB alone along the street (60 s), horizontal speed [m/s]\n")
    print("| information basis | mean | min | last 30 s mean | modes |")
    print("|---|---|---|---|---|")
    for label, params in (("focus (paper)", "{info_basis: focus}"), ("airspace", None)):
        o = u.canyon("iafb", 0.0, solo=True, duration_s=60, params=params)
        v = o.own_speed_mps
        late = v[len(v) // 2 :]
        print(f"| {label} | {v.mean():.2f} | {v.min():.2f} | {late.mean():.2f} | "
              f"{', '.join(o.modes)} |")  # fmt: skip
    print("\n## corner: closest approach to the intruder [m] (own drone's minimum speed)\n")
    print("| plugin | " + " | ".join(f"y0 = {y:g} m" for y in u.CORNER_Y0_M) + " | worst |")
    print("|---|" + "---|" * (len(u.CORNER_Y0_M) + 1))
    rows = [("none", None), ("avoidance", None), ("iafb", "{info_basis: focus}"), ("iafb", None)]
    for plugin, params in rows:
        out = [u.corner(plugin, y, params=params) for y in u.CORNER_Y0_M]
        label = plugin + (" (focus, paper rule)" if params else "")
        cells = [f"{o.min_distance_m:.1f} ({o.own_speed_mps.min():.1f})" for o in out]
        worst = min(o.min_distance_m for o in out)
        coll = sum(o.collisions for o in out)
        print(f"| {label} | " + " | ".join(cells) + f" | {worst:.1f}"
              + (f", {coll} collisions" if coll else "") + " |")  # fmt: skip
    print(f"\n({time.perf_counter() - t0:.0f} s wall)")
    _ = np


if __name__ == "__main__":
    main()
