"""Helpers for guidance-plugin authors: synthetic batches, a conformance suite, encounter runs.

Everything here is public and stable within ``api_version`` 1:

* :mod:`airspace.testing.batches`: :func:`make_batch` (a realistic synthetic batch),
  :func:`batch_from_states` (the batch for given states with perfect surveillance),
  :func:`permute_batch`, :func:`predict_conflicts`, :func:`course_keeping` (the engine's
  pre-filled command) and :class:`BoxCity` (a stand-in for the city's height queries);
* :mod:`airspace.testing.conformance`: :func:`check_guidance`, the conformance suite every
  plugin's tests call (what Gymnasium's ``check_env`` is to environments);
* :mod:`airspace.testing.encounter`: :func:`simulate`, closed-loop encounters of a plugin on the
  real engine (a small scenario built from given states), returning a :class:`Trajectory`.

Frames and units follow :mod:`airspace.guidance.protocol`: SI, city frame (x east, y north, z up),
headings counter-clockwise from +x, commands in body axes (along-track, lateral-left, up).
"""

from __future__ import annotations

from airspace.testing.batches import (
    BENCH_ENVELOPE,
    BoxCity,
    batch_from_states,
    course_keeping,
    make_batch,
    permute_batch,
    predict_conflicts,
)
from airspace.testing.conformance import CheckReport, GuidanceTimingWarning, check_guidance
from airspace.testing.encounter import Trajectory, simulate

__all__ = [
    "BENCH_ENVELOPE",
    "BoxCity",
    "CheckReport",
    "GuidanceTimingWarning",
    "Trajectory",
    "batch_from_states",
    "check_guidance",
    "course_keeping",
    "make_batch",
    "permute_batch",
    "predict_conflicts",
    "simulate",
]
