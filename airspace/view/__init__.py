"""Watch a run in the browser: one self-contained, offline HTML file (deck.gl, vendored).

``write_view(run_dir, out_html, city)`` reads a results folder (``trajectories.parquet``,
``events.parquet``, ``agents.parquet``, ``manifest.json``) and writes a page with the city's
extruded buildings, the aircraft as animated trails, the safety events at their times, hover
tooltips and a legend. The deck.gl bundle (``vendor/deckgl-<version>.min.js``, MIT licence
beside it) is inlined, so the file opens from disk with no network.
"""

from airspace.view.export import DECKGL_VERSION, ViewStats, write_view

__all__ = ["DECKGL_VERSION", "ViewStats", "write_view"]
