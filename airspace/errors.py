"""The one exception hierarchy of airspace.

Every ``raise`` in the package uses one of these. The CLI maps :class:`AirspaceError` to one line
on stderr and exit code 2 (the input is wrong) or 1 (the run failed); anything else is a bug and
keeps its traceback.
"""

from __future__ import annotations

import signal


class AirspaceError(Exception):
    """Base of every error airspace raises on purpose."""

    exit_code = 1


class ConfigError(AirspaceError):
    """A config or world file is wrong. The message reads ``file:line:col: dotted.path: msg``."""

    exit_code = 2


class PluginError(AirspaceError):
    """A guidance plugin cannot be found, loaded, validated, or misbehaved during a run."""

    exit_code = 2

    def __init__(self, plugin: str, message: str) -> None:
        super().__init__(f"plugin {plugin!r}: {message}")
        self.plugin = plugin


class ScheduleError(AirspaceError):
    """The system schedule is inconsistent (cycle, race, unknown edge, bad rate)."""


class StaleEntityError(AirspaceError, KeyError):
    """An entity id refers to an agent that no longer exists."""


class AssetError(AirspaceError):
    """A mesh, GeoJSON or other input asset is missing or malformed."""

    exit_code = 2


class CapacityError(AirspaceError):
    """A fixed-capacity kernel buffer kept overflowing after regrowth."""


class RunFailed(AirspaceError):
    """A run could not finish (e.g. its results could not be written); the manifest says so."""


class Interrupted(BaseException):
    """SIGTERM/SIGINT arrived; the run stops and writes what it has under partial names."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def interruption(exc: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` behind ``exc``, if any. A signal that arrives while a compiled
    kernel's call is being set up or returned raises :class:`Interrupted` inside the call, and
    Python reports it as a ``SystemError`` ("returned a result with an exception set") whose
    cause it is; that error is the interruption, not a fault."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, Interrupted):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None
