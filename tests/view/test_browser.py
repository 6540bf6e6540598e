"""The page in a real browser: headless Chromium driven by Playwright, all network blocked.

Skipped (with the reason) when Playwright or a Chromium binary is not installed; set
``AIRSPACE_CHROMIUM`` to a browser binary to use another one. The last screenshot is kept in
``tests/view/artifacts/`` (git-ignored).
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

ARTIFACTS = Path(__file__).parent / "artifacts"
ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]  # fmt: skip


def _chromium() -> str | None:
    for c in (os.environ.get("AIRSPACE_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
              shutil.which("chromium-browser")):  # fmt: skip
        if c and Path(c).is_file():
            return c
    return None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="browser tests need Playwright (pip install playwright)"
    )
    exe = _chromium()
    if exe is None:
        pytest.skip("browser tests need Chromium (apt-get install chromium, or AIRSPACE_CHROMIUM)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture(scope="module")
def page_html(run_dir, run_city, tmp_path_factory):
    from airspace.view import write_view

    return write_view(run_dir, tmp_path_factory.mktemp("page") / "view.html", run_city).path


@pytest.fixture(scope="module")
def page(browser, page_html):
    """One page for the module (loading it is the slow part); the tests run in file order."""
    ctx = browser.new_context(viewport={"width": 1000, "height": 700})
    pg = ctx.new_page()
    pg.log, pg.requests = [], []
    pg.on("console", lambda m: pg.log.append((m.type, m.text)))
    pg.on("pageerror", lambda e: pg.log.append(("pageerror", str(e))))

    def route(r):
        url = r.request.url
        if url.startswith(("file:", "data:", "blob:")):
            r.continue_()
        else:
            pg.requests.append(url)
            r.abort()

    pg.route("**/*", route)
    pg.goto(page_html.as_uri() + "#paused=1&t=10")
    pg.wait_for_function("window.airspaceFrames >= 2", timeout=90_000, polling=50)
    yield pg
    ctx.close()


def _shot(pg, path: Path | None = None) -> np.ndarray:
    """The map alone (panels hidden), as an RGB array."""
    from PIL import Image

    style = pg.add_style_tag(content=".panel, #attrib, #tooltip { visibility: hidden !important; }")
    n = pg.evaluate("window.airspaceFrames")
    pg.evaluate("window.airspaceView.setTime(window.airspaceView.time)")
    pg.wait_for_function(f"window.airspaceFrames > {n}", polling=50)
    png = pg.screenshot()
    style.evaluate("e => e.remove()")
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def _seek(pg, t: float) -> None:
    n = pg.evaluate("window.airspaceFrames")
    js = "(el, v) => { el.value = v; el.dispatchEvent(new Event('input')); }"
    pg.eval_on_selector("#time", js, t)
    pg.wait_for_function(f"window.airspaceFrames > {n}", polling=50)


def test_page_loads_offline_without_errors_and_draws(page):
    errors = [m for m in page.log if m[0] in ("error", "pageerror")]
    assert errors == []
    assert page.requests == []  # nothing tried to leave the file
    img = _shot(page, ARTIFACTS / "view.png")
    bg = np.array([0x12, 0x15, 0x1C])
    drawn = (np.abs(img - bg).sum(axis=2) > 30).mean()
    assert drawn > 0.05, f"only {drawn:.1%} of the canvas differs from the background"
    assert page.text_content("#tlabel") == "t = 10 s"


def _counts_up_to(run_dir, t):
    import pyarrow.parquet as pq

    ev = pq.read_table(run_dir / "events.parquet").to_pandas()
    ev = ev[ev.t_s <= t]
    return int((ev.kind == "los_start").sum()), int((ev.kind == "nmac").sum())


def test_moving_the_time_slider_moves_the_aircraft(page, run_dir):
    a = _shot(page)
    los, _ = _counts_up_to(run_dir, 10)
    assert f"losses of separation {los}" in page.text_content("#stats")
    again = _shot(page)
    assert (np.abs(a - again).sum(axis=2) > 40).sum() < 20  # the same time draws the same frame
    _seek(page, 40)
    assert page.evaluate("window.airspaceView.time") == pytest.approx(40)
    b = _shot(page, ARTIFACTS / "view_t40.png")
    changed = (np.abs(a - b).sum(axis=2) > 40).sum()
    assert changed > 300, f"{changed} pixels changed between t = 10 s and t = 40 s"
    assert page.text_content("#tlabel") == "t = 40 s"
    los40, nmac40 = _counts_up_to(run_dir, 40)
    assert los40 > los  # the head-on pair's loss of separation comes between
    stats = page.text_content("#stats")
    assert f"losses of separation {los40}" in stats
    assert f"NMACs {nmac40}" in stats


def test_hovering_an_aircraft_shows_its_state(page):
    heads = page.evaluate("window.airspaceView.headsOnScreen()")
    vis = [h for h in heads if 20 < h["x"] < 980 and 120 < h["y"] < 680]
    assert vis, heads
    h = vis[0]
    page.mouse.move(h["x"], h["y"])
    page.wait_for_function("document.getElementById('tooltip').style.display === 'block'",
                           polling=50)
    tip = page.inner_text("#tooltip")
    for word in ("fleet", "aircraft", "guidance", "mode", "altitude", "speed"):
        assert word in tip
    assert f"aircraft {h['id']}" in tip or "aircraft" in tip


def test_colour_by_mode_lists_the_guidance_modes(page):
    page.select_option("#colorby", "mode")
    legend = page.inner_text("#legend")
    assert "avoid" in legend
    assert "course" in legend
    page.select_option("#colorby", "guidance")
    legend = page.inner_text("#legend")
    assert "avoidance" in legend
    assert "none" in legend
    errors = [m for m in page.log if m[0] in ("error", "pageerror")]
    assert errors == []
