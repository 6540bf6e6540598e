"""Entity ids, struct-of-arrays table, schedule checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from airspace.ecs.column import col, component
from airspace.ecs.schedule import Phase, build_schedule, system
from airspace.ecs.table import Table
from airspace.errors import ScheduleError, StaleEntityError

ROOT = Path(__file__).resolve().parents[2]


@component
class Pos:
    x = col(np.float64)
    tag = col(np.int32, default=-1)


def test_spawn_despawn_keeps_survivor_order_and_ids():
    t = Table([Pos])
    eids = t.spawn(5, {"pos.x": np.arange(5.0)})
    t.despawn_rows(np.array([1, 3]))
    assert t.n == 3
    np.testing.assert_array_equal(t.column("pos.x"), [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(t.eid, eids[[0, 2, 4]])
    np.testing.assert_array_equal(t.entities.rows(eids[[4, 0]]), [2, 0])
    assert (t.column("pos.tag") == -1).all()


def test_stale_id_is_detected_after_index_reuse():
    t = Table([Pos])
    eids = t.spawn(3, {})
    t.despawn_rows(np.array([0]))
    new = t.spawn(1, {})
    assert (new[0] & 0xFFFFFFFF) == (eids[0] & 0xFFFFFFFF)  # index reused ...
    assert new[0] != eids[0]  # ... with a new generation
    with pytest.raises(StaleEntityError):
        t.entities.rows(eids[:1])
    assert t.entities.alive(np.array([eids[0], new[0]])).tolist() == [False, True]


def test_growth_preserves_data():
    t = Table([Pos], capacity=2)
    t.spawn(2, {"pos.x": np.array([1.0, 2.0])})
    t.spawn(100, {"pos.x": np.arange(100.0)})
    assert t.n == 102
    np.testing.assert_array_equal(t.column("pos.x")[:3], [1.0, 2.0, 0.0])


def test_a_run_reserves_its_fleets_rows_once():
    """The world holds rows for every aircraft of its fleets before the first spawn, so the
    first steps (which spawn the initial traffic, then the first replacements) never copy the
    table to grow it."""
    from airspace import runner
    from airspace.config import schema

    res = schema.load(ROOT / "worlds" / "city.yaml", ["fleets.0.count=150", "run.duration_s=3"])
    world = runner.build_world(res)
    cols = {k: id(a) for k, a in world.fleet._data.items()}
    assert world.fleet._eid.size >= 150 and world.fleet.n == 0
    for _ in range(30):
        world.step()
    assert 0 < world.fleet.n <= 150
    assert {k: id(a) for k, a in world.fleet._data.items()} == cols  # never reallocated


def test_unknown_column_is_an_error():
    with pytest.raises(KeyError):
        Table([Pos]).spawn(1, {"pos.y": np.zeros(1)})


def _sys(name, phase=Phase.SENSE, **kw):
    def fn(world):
        return None

    fn.__name__ = name
    return system(phase, **kw)(fn)


def test_schedule_orders_by_after_then_name_independent_of_registration():
    a = _sys("a", writes={"x"})
    b = _sys("b", reads={"x"}, after=("a",))
    c = _sys("c", phase=Phase.SPAWN)
    for fns in ([a, b, c], [c, b, a], [b, c, a]):
        plan = build_schedule(fns, 0.1)
        assert [s.name for s, _ in plan[Phase.SENSE]] == ["a", "b"]
        assert [s.name for s, _ in plan[Phase.SPAWN]] == ["c"]


def test_schedule_rejects_races_cycles_unknown_edges_and_bad_rates():
    with pytest.raises(ScheduleError, match="order them with after="):
        build_schedule([_sys("a", writes={"k.x"}), _sys("b", reads={"k.*"})], 0.1)
    with pytest.raises(ScheduleError, match="cycle"):
        build_schedule([_sys("a", after=("b",)), _sys("b", after=("a",))], 0.1)
    with pytest.raises(ScheduleError, match="names no scheduled system"):
        build_schedule([_sys("a", after=("ghost",))], 0.1)
    with pytest.raises(ScheduleError, match="not a multiple"):
        build_schedule([_sys("a", every_s=0.25)], 0.1)
    with pytest.raises(ScheduleError, match="later phase"):
        build_schedule(
            [_sys("a", phase=Phase.SENSE, after=("b",)), _sys("b", phase=Phase.ACT)], 0.1
        )
    plan = build_schedule([_sys("a", every_s=0.5)], 0.1)
    assert plan[Phase.SENSE][0][1] == 5
