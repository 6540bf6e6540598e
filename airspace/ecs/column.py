"""Column specs and the ``@component`` decorator.

A component is a *schema*: named columns with a dtype, trailing shape, default and unit. No
per-agent instance ever exists; the :class:`~airspace.ecs.table.Table` allocates the arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Col:
    """Schema of one per-agent field: dtype, trailing shape, fill value, SI unit."""

    dtype: np.dtype
    shape: tuple[int, ...] = ()
    default: float | int | bool = 0
    unit: str = ""


def col(dtype, shape=(), *, default=0, unit="") -> Col:
    """Shorthand for :class:`Col` that accepts anything ``np.dtype`` accepts."""
    return Col(np.dtype(dtype), tuple(shape), default, unit)


def component(cls: type) -> type:
    """Collect the :class:`Col` attributes of ``cls``; the key (the column prefix) is the
    lower-cased class name unless the class sets ``__key__``."""
    cls.__columns__ = {k: v for k, v in vars(cls).items() if isinstance(v, Col)}
    if not cls.__columns__:
        raise TypeError(f"component {cls.__name__} declares no columns")
    cls.__key__ = vars(cls).get("__key__", cls.__name__.lower())
    return cls
