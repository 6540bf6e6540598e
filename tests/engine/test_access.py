"""Declared access is checked: resources exist at build time, real access matches declarations."""

from __future__ import annotations

import os

import numpy as np
import pytest

from airspace.ecs.column import col, component
from airspace.ecs.schedule import Phase, system
from airspace.ecs.world import CHECK_ENV, UndeclaredAccess, World
from airspace.errors import ScheduleError


@component
class Body:
    x = col(np.float64)
    y = col(np.float64)


class Log:  # a resource
    def __init__(self) -> None:
        self.seen: list[float] = []


class Unused:  # a resource no system declares
    pass


def _world(fn, resources=None, **kw) -> World:
    w = World([Body], [fn], 0.1, resources or {Log: Log(), Unused: Unused()}, check_access=True,
              **kw)  # fmt: skip
    w.fleet.spawn(3, {"body.x": np.arange(3.0)})
    return w


def test_declared_access_runs():
    @system(Phase.INTEGRATE, reads={"body.x", Log}, writes={"body.y"})
    def ok(world):
        v = world.fleet.view(Body)
        v.y[:] = 2 * v.x
        world.resources[Log].seen.append(float(world.fleet.column("body.x").sum()))

    w = _world(ok)
    w.step()
    np.testing.assert_array_equal(w.fleet.column("body.y"), [0.0, 2.0, 4.0])
    assert w.resources[Log].seen == [3.0]


@pytest.mark.parametrize("how", ["column", "view", "resource", "get"])
def test_undeclared_access_raises(how):
    @system(Phase.INTEGRATE, reads={"body.x", Log})
    def sneaky(world):
        if how == "column":
            world.fleet.column("body.y")
        elif how == "view":
            world.fleet.view(Body).y  # noqa: B018
        elif how == "resource":
            world.resources[Unused]
        else:
            world.resources.get(Unused)

    w = _world(sneaky)
    what = "resource Unused" if how in ("resource", "get") else "column 'body.y'"
    with pytest.raises(UndeclaredAccess, match=f"sneaky: .*{what}"):
        w.step()


def test_patterns_and_outside_systems():
    @system(Phase.INTEGRATE, reads={"body.*"})
    def star(world):
        world.fleet.view(Body).y[:] = world.fleet.column("body.x")

    w = _world(star)
    w.step()
    w.fleet.column("body.y")  # outside a system nothing is checked
    assert w.resources[Unused] is not None


def test_missing_declared_resource_is_a_build_error():
    @system(Phase.INTEGRATE, reads={Log})
    def needs_log(world):
        pass

    with pytest.raises(ScheduleError, match=r"needs_log: declares resource.*Log"):
        World([Body], [needs_log], 0.1, {}, check_resources=True)


def test_the_suite_runs_with_checks_on_and_the_engine_obeys_them():
    """conftest turns the checks on; a run's World checks, and a short run passes them."""
    import airspace

    assert os.environ.get(CHECK_ENV) == "1"
    sim = airspace.Simulation("worlds/city.yaml", ["fleets.0.count=12", "run.duration_s=4"])
    assert sim.world.check_access
    sim.step(40)
    assert sim.result().agents.num_rows == 12
