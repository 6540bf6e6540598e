"""Street networks and the street graph: hand-built canyons, the procedural grid, oracles."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

from airspace.city.build import build_city
from airspace.city.config import BoxesCity, ProceduralCity
from airspace.city.geodesy import LocalProjection
from airspace.city.streets import (
    StreetNetwork,
    build_street_graph,
    geojson_network,
    grid_network,
)

LAYERS = [3.0, 5.0, 7.0, 9.0]  # east, north, west, south


def canyon_city():
    """An east-west street (y = 0) between two rows of 8 m blocks, 10 m from the centre line,
    and a north-south street (x = 0) between 20 m blocks, 6 m from its centre line."""
    boxes = [
        # east-west street, x in [20, 200]: blocks north and south of it, roofs at 8 m
        {"center_m": [110, 25], "size_m": [180, 30], "height_m": 8},
        {"center_m": [110, -25], "size_m": [180, 30], "height_m": 8},
        # north-south street, y in [20, 200]: blocks east and west of it, roofs at 20 m
        {"center_m": [21, 110], "size_m": [30, 180], "height_m": 20},
        {"center_m": [-21, 110], "size_m": [30, 180], "height_m": 20},
    ]
    return build_city(BoxesCity(boxes=boxes, extent_m=(600, 600)), ".", backend="numpy")


def canyon_network():
    # nodes: 0 (0, 0) crossing, 1 (200, 0) east end, 2 (0, 200) north end
    nodes = np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0], [0.0, 100.0], [0.0, 200.0]])
    edges = np.array([[0, 1], [1, 2], [0, 3], [3, 4]])
    return StreetNetwork(nodes, edges, "test")


def test_layers_by_heading_open_only_below_the_street_roofs():
    city = canyon_city()
    g = build_street_graph(canyon_network(), city, clearance_m=3.0, corridor_m=15.0,
                           layer_z=LAYERS, roof_margin_m=2.0)  # fmt: skip
    # every arc: its heading sector picks its layer
    sector = np.rint(np.mod(g.heading, 2 * np.pi) / (np.pi / 2)).astype(int) % 4  # cardinal
    np.testing.assert_array_equal(g.layer, sector)
    np.testing.assert_allclose(g.z, np.asarray(LAYERS)[sector])
    ew = np.abs(np.sin(g.heading)) < 1e-9  # east-west street, roofs 8 m: layers <= 6 m open
    assert np.all(g.roof[ew] == 8.0)
    assert np.all(g.roof[~ew] == 20.0)
    east = ew & (np.cos(g.heading) > 0)
    west = ew & (np.cos(g.heading) < 0)
    assert g.open[east].all()  # 3 m + 2 m <= 8 m
    assert not g.open[west].any()  # 7 m + 2 m > 8 m: one-way street for this rule
    assert g.open[~ew].all()  # 5 m and 9 m, both under 20 m - 2 m
    # the free half-widths are the distances to the blocks
    np.testing.assert_allclose(g.width[ew], 10.0)
    np.testing.assert_allclose(g.width[~ew], 6.0)
    # the largest strongly connected part: the north-south street only (the east-west one
    # cannot be left westwards)
    assert set(g.endpoints.tolist()) == {0, 3, 4}


def test_too_narrow_streets_are_dropped():
    city = canyon_city()
    g = build_street_graph(canyon_network(), city, clearance_m=7.0, corridor_m=15.0,
                           layer_z=LAYERS, roof_margin_m=2.0)  # fmt: skip
    # the north-south street (6 m to the walls) is narrower than 7 m of rotor plus clearance
    assert np.all(np.abs(np.sin(g.heading)) < 1e-9)
    assert g.tail.size == 4


def test_a_street_without_buildings_has_no_roof_and_is_open_at_every_layer():
    city = build_city(BoxesCity(boxes=[{"center_m": [0, 500], "size_m": [10, 10],
                                        "height_m": 5}], extent_m=(2000, 2000)), ".",
                      backend="numpy")  # fmt: skip
    nodes = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])
    net = StreetNetwork(nodes, np.array([[0, 1], [1, 2], [2, 3], [3, 0]]), "square")
    g = build_street_graph(net, city, clearance_m=3.0, corridor_m=15.0, layer_z=LAYERS,
                           roof_margin_m=2.0)  # fmt: skip
    assert np.isinf(g.roof).all() and g.open.all()
    assert sorted(g.endpoints.tolist()) == [0, 1, 2, 3]


def test_procedural_grid_follows_the_streets_between_lots():
    spec = ProceduralCity(seed=3, extent_m=(1000, 1000), hospitals=0)
    city = build_city(spec, ".", backend="numpy")
    net = grid_network(spec.extent_m, spec.block_m, spec.street_m)
    pitch = spec.block_m + spec.street_m
    n = int(1000 // pitch) + 1
    assert net.nodes.shape == (n * n, 2)
    assert net.edges.shape == (2 * n * (n - 1), 2)
    g = build_street_graph(net, city, clearance_m=3.0, corridor_m=15.0, layer_z=LAYERS,
                           roof_margin_m=1.0)  # fmt: skip
    # every building stays inside its lot: no street segment is closer than half a street
    assert g.width.min() >= 0.5 * spec.street_m - 1e-9
    assert g.tail.size == 2 * net.edges.shape[0]  # nothing dropped (no hospital on a street)


def test_shortest_paths_match_networkx():
    rng = np.random.default_rng(4)
    spec = ProceduralCity(seed=5, extent_m=(800, 800), hospitals=0)
    city = build_city(spec, ".", backend="numpy")
    net = grid_network(spec.extent_m, spec.block_m, spec.street_m)
    g = build_street_graph(net, city, clearance_m=3.0, corridor_m=15.0, layer_z=LAYERS,
                           roof_margin_m=1.0)  # fmt: skip
    dg = nx.DiGraph()
    for a in np.flatnonzero(g.open):
        dg.add_edge(int(g.tail[a]), int(g.head[a]), w=float(g.length[a]))
    o = rng.choice(g.endpoints, 40)
    d = rng.choice(g.endpoints, 40)
    paths, count, dist = g.shortest_paths(o, d)
    for i in range(40):
        want = nx.shortest_path_length(dg, int(o[i]), int(d[i]), weight="w")
        assert dist[i] == pytest.approx(want)
        p = paths[i, : count[i]]
        assert p[0] == o[i] and p[-1] == d[i]
        arcs = g.arcs_between(p[:-1], p[1:])
        assert np.all(arcs >= 0) and g.length[arcs].sum() == pytest.approx(want)


def test_geojson_lines_meet_at_shared_vertices(tmp_path):
    proj = LocalProjection(60.17, 24.94)
    ll = proj.to_latlon(np.array([-100.0, 0.0, 100.0, 0.0, 0.0]),
                        np.array([0.0, 0.0, 0.0, -100.0, 100.0]))  # fmt: skip
    lonlat = ll[:, ::-1].tolist()
    gj = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
                                                           "coordinates": lonlat[:3]}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "MultiLineString",
                                                           "coordinates": [[lonlat[3], lonlat[1],
                                                                            lonlat[4]]]}},
    ]}  # fmt: skip
    path = tmp_path / "s.geojson"
    path.write_text(json.dumps(gj))
    net = geojson_network(path, proj)
    assert net.nodes.shape == (5, 2)
    assert net.edges.shape == (4, 2)
    centre = np.flatnonzero(np.hypot(*net.nodes.T) < 1e-6)
    assert centre.size == 1 and np.sum(net.edges == centre[0]) == 4  # the crossing
