"""How large a run the ``airspace view`` page plays smoothly: frames per second while playing.

Writes the page of a results folder at several decimation budgets (``--max-points``), opens
each in headless Chromium (Playwright, the system browser, network blocked) and reports the
page size, the time until the first frame and the median time of one frame (new layers for a
new time, drawn, GL pipeline drained with ``gl.finish``). Headless Chromium without a GPU
renders WebGL in software (SwiftShader), so the times are an upper bound for a desktop browser
with a GPU; the ratios between budgets are what carries over.

Usage::

    python tools/bench_view.py RUN_DIR [--budgets 50000,200000,400000,0] [--frames 20] [--t 300]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--budgets", default="50000,200000,400000,0")
    ap.add_argument("--frames", type=int, default=20, help="frames timed (median)")
    ap.add_argument("--t", type=float, default=300.0, help="simulated time shown [s]")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--size", default="1280x800")
    a = ap.parse_args()

    from playwright.sync_api import sync_playwright

    from airspace.cli import _city_of_run
    from airspace.view import write_view

    city = _city_of_run(a.run_dir)
    w, h = (int(v) for v in a.size.split("x"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=a.chromium, args=ARGS, headless=True)
        for budget in (int(b) for b in a.budgets.split(",")):
            st = write_view(a.run_dir, Path(tmp) / f"v{budget}.html", city, max_points=budget)
            ctx = browser.new_context(viewport={"width": w, "height": h})
            page = ctx.new_page()
            page.route("**/*", lambda r: r.continue_() if r.request.url.startswith(
                ("file:", "data:", "blob:")) else r.abort())  # fmt: skip
            page.goto(st.path.as_uri() + f"#paused=1&t={a.t}", timeout=600_000)
            page.wait_for_function("window.airspaceFrames >= 1", timeout=600_000, polling=100)
            t_first = page.evaluate("window.airspaceFirstFrameMs") / 1000.0
            page.wait_for_timeout(1000)
            # one frame: the layers for a new time, drawn, and the GL pipeline drained
            ms = page.evaluate("""(n) => {
              const v = window.airspaceView, d = v.deck, gl = d.device.gl, t = [];
              for (let i = 0; i < n; i++) {
                const t0 = performance.now();
                v.setTime(v.time + 1); d.redraw("bench"); gl.finish();
                t.push(performance.now() - t0);
              }
              t.sort((a, b) => a - b); return t[Math.floor(n / 2)]; }""", a.frames)
            fps = 1000.0 / ms
            ctx.close()
            rows.append({"max_points": budget, "points": st.points_drawn, "flights": st.agents,
                         "mb": round(st.bytes / 1e6, 1), "first_frame_s": round(t_first, 1),
                         "frame_ms": round(ms, 1), "fps": round(fps, 1)})  # fmt: skip
            print(json.dumps(rows[-1]), flush=True)
        browser.close()
    print("\n| samples drawn | flights | page MB | first frame s | ms per frame | frames/s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['points']:,} | {r['flights']:,} | {r['mb']} | {r['first_frame_s']} | "
              f"{r['frame_ms']} | {r['fps']} |")


if __name__ == "__main__":
    main()
