"""The guidance-plugin conformance suite, :func:`check_guidance`.

What Gymnasium's ``check_env`` is to environments: every plugin's tests call it. It validates the
class-side contract, then runs batches of several sizes and checks output shapes, dtypes,
finiteness, mode range, no mutation of inputs, no references kept to batch arrays, determinism
under a seed (outputs and state) and row-permutation equivariance. Every problem found is
reported at once in one :class:`~airspace.errors.PluginError`. On request (``timing_m``) it also
times ``decide``; the time goes into the report, and a :class:`GuidanceTimingWarning` is raised
only when it exceeds a budget the caller gives (``budget_us_per_agent``), never a failure.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from pydantic import BaseModel

from airspace.errors import PluginError
from airspace.guidance import GuidanceBatch, GuidanceOutput, PluginContext, Tracks, registry
from airspace.testing.batches import (
    _batch_arrays,
    _copy_batch,
    _fresh_output,
    _track_arrays,
    _with_time,
    make_batch,
    permute_batch,
)


class GuidanceTimingWarning(UserWarning):
    """``decide`` took longer per agent than the budget given to :func:`check_guidance`.

    A warning, not a failure: timings on a shared machine vary too much for a pass/fail test
    (speed is measured by the benchmarks in ``tools/``)."""


# --------------------------------------------------------------------------------------------
# Conformance suite
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CheckReport:
    """What :func:`check_guidance` measured on a plugin that passed."""

    name: str
    sizes: tuple[int, ...]
    us_per_agent: float | None  # decide time per agent at the timing size [us]; None if skipped
    timing_m: int | None


def _params(cls: Any, params: Any) -> BaseModel:
    if params is None:
        return cls.Params()
    if isinstance(params, BaseModel):
        if not isinstance(params, cls.Params):
            raise TypeError(f"params is a {type(params).__name__}, not a {cls.Params.__name__}")
        return params
    return cls.Params.model_validate(dict(params))


def _snapshot(batch: GuidanceBatch) -> dict[str, np.ndarray]:
    snap = {f"batch.{k}": np.array(v, copy=True) for k, v in _batch_arrays(batch).items()}
    snap.update(
        {f"tracks.{k}": np.array(v, copy=True) for k, v in _track_arrays(batch.tracks).items()}
    )
    return snap


def _changed(batch: GuidanceBatch, snap: Mapping[str, np.ndarray]) -> list[str]:
    changed = []
    for key, ref in snap.items():
        obj, attr = key.split(".")
        now = getattr(batch if obj == "batch" else batch.tracks, attr)
        if now.shape != ref.shape or not np.array_equal(now, ref, equal_nan=now.dtype.kind == "f"):
            changed.append(key)
    return changed


def _held_arrays(obj: Any, batch: GuidanceBatch, out: GuidanceOutput) -> list[str]:
    """Attributes of the plugin instance that alias batch, track, state or output arrays."""
    theirs = [(f"batch.{k}", v) for k, v in _batch_arrays(batch).items()]
    theirs += [(f"tracks.{k}", v) for k, v in _track_arrays(batch.tracks).items()]
    theirs += [(f"batch.state[{k!r}]", v) for k, v in batch.state.items()]
    theirs += [(f"out.{f.name}", getattr(out, f.name)) for f in fields(GuidanceOutput)]
    theirs = [(n, a) for n, a in theirs if a.size]
    found = []
    attrs = getattr(obj, "__dict__", {})
    for attr, value in attrs.items():
        if isinstance(value, Mapping):
            items = list(value.values())
        elif isinstance(value, list | tuple):
            items = list(value)
        else:
            items = [value]
        for v in items:
            if isinstance(v, GuidanceBatch | GuidanceOutput | Tracks):
                found.append(f"self.{attr} keeps a {type(v).__name__}")
            elif isinstance(v, np.ndarray) and v.size:
                hits = [n for n, a in theirs if np.shares_memory(v, a)]
                if hits:
                    found.append(f"self.{attr} shares memory with {', '.join(hits)}")
    return found


def _output_problems(cls: Any, out: GuidanceOutput, batch: GuidanceBatch, m: int) -> list[str]:
    p: list[str] = []
    checks = (("acc_cmd", np.float64, (m, 3)), ("mode", np.int8, (m,)), ("intent", np.int16, (m,)))
    for attr, dtype, shape in checks:
        a = getattr(out, attr)
        if not isinstance(a, np.ndarray) or a.dtype != dtype or a.shape != shape:
            got = f"{a.dtype}{a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
            p.append(f"out.{attr} must stay a {np.dtype(dtype)}{shape} array, is {got}")
    if out.acc_cmd.shape == (m, 3) and not np.isfinite(out.acc_cmd).all():
        bad = np.flatnonzero(~np.isfinite(out.acc_cmd).all(axis=1))
        p.append(f"out.acc_cmd is not finite in {bad.size} rows (first eids {batch.eid[bad[:5]]})")
    if out.mode.shape == (m,) and m and not ((out.mode >= 0) & (out.mode < len(cls.modes))).all():
        bad = np.unique(out.mode[(out.mode < 0) | (out.mode >= len(cls.modes))])
        p.append(f"out.mode has values {bad[:5]} outside 0..{len(cls.modes) - 1} (len(modes))")
    for key, spec in cls.state_columns.items():
        a = batch.state.get(key)
        shape = (m, *spec.shape)
        if not isinstance(a, np.ndarray) or a.dtype != spec.dtype or a.shape != shape:
            p.append(
                f"batch.state[{key!r}] must be written in place (a {spec.dtype}{shape} array); "
                "it was replaced or reshaped"
            )
    return p


def _compare(
    a: tuple[GuidanceOutput, Mapping[str, np.ndarray]],
    b: tuple[GuidanceOutput, Mapping[str, np.ndarray]],
    perm: np.ndarray | None = None,
) -> list[str]:
    """Names of outputs and state columns where b differs from a (a[perm] if perm is given)."""
    diffs = []
    pairs = [(f"out.{f.name}", getattr(a[0], f.name), getattr(b[0], f.name)) for f in fields(a[0])]
    pairs += [(f"batch.state[{k!r}]", a[1][k], b[1].get(k)) for k in a[1]]
    for label, x, y in pairs:
        if perm is not None:
            x = x[perm]
        if y is None or x.shape != y.shape:
            diffs.append(label)
        elif x.dtype.kind == "f":
            if not np.allclose(x, y, rtol=1e-9, atol=1e-9, equal_nan=True):
                diffs.append(label)
        elif not np.array_equal(x, y):
            diffs.append(label)
    return diffs


def _ctx(name: str, seed: int, dt_s: float, city: Any = None) -> PluginContext:
    return PluginContext(
        rng=np.random.default_rng(seed),
        city=city,
        log=logging.getLogger(f"airspace.testing.{name}"),
        dt_s=dt_s,
    )


def check_guidance(
    cls: Any,
    params: BaseModel | Mapping[str, Any] | None = None,
    *,
    sizes: Sequence[int] = (0, 1, 1000),
    seed: int = 0,
    steps: int = 3,
    timing_m: int | None = None,
    budget_us_per_agent: float | None = None,
    city: Any = None,
) -> CheckReport:
    """Run the guidance-plugin conformance suite on ``cls``.

    Checks, all reported together in one :class:`~airspace.errors.PluginError`:

    1. the class-side contract (name, ``api_version``, one-line summary, frozen and
       extra-forbidding ``Params``, ``state_columns`` of ``Col``, ``modes`` starting with
       ``"course"``, ``decide(self, batch, out)``, a ``(params, ctx)`` constructor); if this fails
       nothing is run;
    2. for each size in ``sizes``, ``steps`` consecutive decisions on a :func:`make_batch`
       batch (state carried over, time advancing by ``dt_s``), checking that ``decide`` does not
       raise, returns None, keeps output shapes and dtypes, writes finite commands and modes in
       ``range(len(modes))``, writes state in place, leaves every input array unchanged (they
       are read-only, and copies are compared too) and keeps no reference to batch or output
       arrays on the instance;
    3. determinism: a second instance with the same ``ctx.rng`` seed, given equal inputs, gives
       equal outputs and state at every step;
    4. row-permutation equivariance: a third instance given the rows shuffled (tracks remapped
       consistently) gives the same outputs and state, shuffled the same way.

    Finally, if ``timing_m`` is given, it times ``decide`` at ``m = timing_m`` (best of three
    calls) and returns the microseconds per agent in the report; if ``budget_us_per_agent`` is
    given too and the time exceeds it, it warns with a :class:`GuidanceTimingWarning` (never a
    failure). A plugin with ``uses_tracks = False`` gets batches with empty tracks, as the
    engine gives it.

    Parameters
    ----------
    cls : type
        The plugin class (what the ``airspace.guidance`` entry point resolves to).
    params : BaseModel or mapping, optional
        Plugin parameters; default ``cls.Params()``.
    sizes : sequence of int
        Batch sizes to run.
    seed : int
        Seed for the synthetic batches and the plugin's ``ctx.rng``.
    steps : int
        Consecutive decisions per size (exercises per-agent state).
    timing_m : int or None
        Batch size at which to time ``decide``; None (the default) skips timing.
    budget_us_per_agent : float or None
        The plugin's time budget per agent and decision [us]; warn when ``decide`` is slower.
        None: no warning (the time is still in the report). For scale: with ``worlds/city.yaml``
        at 2,000 aircraft a whole engine step (every system, 10 Hz dynamics) costs about 5 us
        per aircraft on the 2-core development machine (9.4x real time), so a plugin that
        decides every step at 5 us per agent roughly doubles the run time.
    city : object, optional
        ``ctx.city`` for the plugin instances (e.g. a :class:`BoxCity`); default None, as
        in a run without a city.

    Returns
    -------
    CheckReport

    Raises
    ------
    airspace.errors.PluginError
        Listing every problem found.
    """
    name = getattr(cls, "name", None) or getattr(cls, "__name__", repr(cls))
    if not isinstance(name, str):
        name = repr(name)

    def fail(problems: list[str]) -> PluginError:
        return PluginError(name, "fails the conformance suite:\n  - " + "\n  - ".join(problems))

    problems = registry.class_problems(cls)
    if problems:
        raise fail(problems)
    try:
        p = _params(cls, params)
    except Exception as exc:  # pydantic or the plugin's own validators: report, do not crash
        raise fail([f"cannot build Params: {exc}"]) from exc

    for m in sizes:
        found = _check_size(cls, p, m, seed, steps, name, city)
        problems += [f"m={m}: {msg}" for msg in dict.fromkeys(found)]  # dedupe, keep order
    if problems:
        raise fail(problems)

    us = None
    if timing_m:
        us = _time_per_agent(cls, p, timing_m, seed, name, city)
        if us is not None and budget_us_per_agent is not None and us > budget_us_per_agent:
            warnings.warn(
                f"plugin {name!r}: decide takes {us:.2f} us per agent at m={timing_m} "
                f"({us * timing_m / 1e3:.1f} ms per call), over the budget of "
                f"{budget_us_per_agent:g} us per agent",
                GuidanceTimingWarning,
                stacklevel=2,
            )
    return CheckReport(name, tuple(sizes), us, timing_m)


def _make(cls: Any, p: BaseModel, seed: int, dt_s: float, name: str, city: Any = None) -> Any:
    return cls(p, _ctx(name, seed, dt_s, city))


def _check_size(
    cls: Any, p: BaseModel, m: int, seed: int, steps: int, name: str, city: Any = None
) -> list[str]:
    problems: list[str] = []
    rng = np.random.default_rng([seed, m])
    per_agent = 8.0 if getattr(cls, "uses_tracks", True) else 0.0
    base, _ = make_batch(m, rng=rng, tracks_per_agent=per_agent, state_columns=cls.state_columns)
    perm = rng.permutation(m)
    runs: dict[str, list[tuple[GuidanceOutput, dict[str, np.ndarray]]]] = {}
    for label, rows in (("A", None), ("B", None), ("P", perm)):
        try:
            inst = _make(cls, p, seed, base.dt_s, name, city)
        except Exception as exc:  # the plugin's constructor can raise anything
            return [f"constructing the plugin raised {exc!r}"]
        b0 = _copy_batch(base) if rows is None else permute_batch(base, rows)
        state = dict(b0.state)
        results = []
        for k in range(steps):
            batch = _with_time(b0, base.t_s + k * base.dt_s, state)
            out = _fresh_output(batch)
            snap = _snapshot(batch)
            state_ids = {key: id(v) for key, v in state.items()}
            try:
                ret = inst.decide(batch, out)
            except ValueError as exc:
                hint = (
                    ": it writes into a read-only batch array; write only into out.* and "
                    "batch.state[...] in place"
                    if "read-only" in str(exc)
                    else ""
                )
                return [*problems, f"decide raised {exc!r} at step {k}{hint}"]
            except Exception as exc:  # a plugin can raise anything: report it as a problem
                return [*problems, f"decide raised {exc!r} at step {k}"]
            if label == "A":
                if ret is not None:
                    problems.append(f"decide must return None, returned {type(ret).__name__}")
                if changed := _changed(batch, snap):
                    problems.append(
                        f"decide modified its inputs {', '.join(changed)}; batch is "
                        "read-only: write only into out.* and batch.state[...]"
                    )
                problems += _output_problems(cls, out, batch, m)
                if any(id(batch.state.get(key)) != i for key, i in state_ids.items()):
                    problems.append("decide rebound batch.state entries; write them in place")
                if held := _held_arrays(inst, batch, out):
                    problems.append(
                        "the instance keeps references to batch/output arrays after decide "
                        f"(the engine reuses them): {'; '.join(held)}"
                    )
            state = dict(batch.state)  # carried to the next step, as the engine does
            results.append((out, {key: np.array(v, copy=True) for key, v in state.items()}))
        runs[label] = results
    for k in range(steps):
        if diff := _compare(runs["A"][k], runs["B"][k]):
            problems.append(
                f"not deterministic: two instances with equal ctx.rng seeds and equal inputs "
                f"differ in {', '.join(diff)} at step {k} (take randomness only from ctx.rng; "
                "no global state, clocks or I/O)"
            )
            break
    for k in range(steps):
        if diff := _compare(runs["A"][k], runs["P"][k], perm):
            problems.append(
                f"not row-permutation equivariant: shuffling the batch rows changed "
                f"{', '.join(diff)} at step {k} beyond the shuffle (outputs must not depend on "
                "row order; use eid for tie-breaks)"
            )
            break
    return problems


def _time_per_agent(
    cls: Any, p: BaseModel, m: int, seed: int, name: str, city: Any = None
) -> float | None:
    per_agent = 8.0 if getattr(cls, "uses_tracks", True) else 0.0
    rng = np.random.default_rng([seed, m, 1])
    batch, _ = make_batch(m, rng=rng, tracks_per_agent=per_agent, state_columns=cls.state_columns)
    inst = _make(cls, p, seed, batch.dt_s, name, city)
    best = np.inf
    for _ in range(3):
        out = _fresh_output(batch)
        t0 = time.perf_counter()
        inst.decide(batch, out)
        best = min(best, time.perf_counter() - t0)
    return best / m * 1e6 if m else None
