"""A cold start compiles on both cores: a helper process fills the kernel cache from the back.

The first run after an install compiles every numba kernel it calls (about 25 s of CPU for the
main job), one after the other, in the order the first steps call them, on one core. When the
cache is cold, ``airspace run`` starts this module as a second process (:func:`start`): it
compiles the kernels of :data:`MANIFEST` (the main job's, in the order it first calls them) from
the last one backwards, each into the same on-disk cache. The run goes on as before; each kernel
it reaches that the helper has compiled already is loaded from the cache instead. The two meet in
the middle, and the helper is stopped when the run ends (or exits by itself once it has gone
through the list). A kernel is the same machine code compiled or loaded, so results do not
change.

Nothing is started when the cache holds the kernels already, when the machine has one core, or
when ``AIRSPACE_PRECOMPILE=0``. The manifest is plain text, one ``module:function`` and the
argument types numba prints per line; ``tools/bench_jit.py --manifest`` writes it from a cold
run of the main job, and a test checks that every entry names a compiled kernel and types it
accepts.
"""

from __future__ import annotations

import atexit
import importlib
import os
import subprocess
import sys
from pathlib import Path

#: The main job's kernels in the order its first steps compile them.
MANIFEST = Path(__file__).with_name("kernels") / "first_calls.txt"

#: Set to ``0`` to never start the helper.
ENV = "AIRSPACE_PRECOMPILE"


def entries(path: Path = MANIFEST) -> list[tuple[str, str, tuple]]:
    """``(module, function, argument types)`` of every manifest line, in file order."""
    from numba.core import types

    ns = dict(vars(types))
    ns.update(bool=types.boolean, omitted=lambda default: types.Omitted(default))
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, _, args = line.partition(" ")
        mod, _, fn = name.partition(":")
        out.append((mod, fn, tuple(eval(args, {"__builtins__": {}}, ns))))  # our own file
    return out


def dispatcher(mod: str, fn: str):
    """The numba dispatcher ``fn`` of module ``mod`` (a dotted path: ``track_conflicts.serial``)."""
    obj = importlib.import_module(mod)
    for part in fn.split("."):
        obj = getattr(obj, part)
    return obj


def cached(disp, args: tuple) -> bool:
    """Whether numba's on-disk cache holds ``disp`` for ``args`` (reads its index only; the
    key is the one numba looks the compiled code up by)."""
    cache = getattr(disp, "_cache", None)
    cache_file = getattr(cache, "_cache_file", None)
    if cache_file is None:
        return True  # not a cached kernel: nothing to fill
    index = cache_file._load_index()  # {}: missing, or made by other sources or numba
    return cache._index_key(tuple(args), disp.targetctx.codegen()) in index


def cold(path: Path = MANIFEST) -> bool:
    """Whether some kernel of the manifest is not in the cache (the last ones are checked
    first: the helper starts from them). Lines that name no kernel are passed over."""
    try:
        items = entries(path)
    except Exception:  # an unreadable manifest: no helper
        return False
    for mod, fn, args in reversed(items):
        try:
            if not cached(dispatcher(mod, fn), args):
                return True
        except Exception:  # a kernel renamed since the manifest was written, or a cache
            continue  # layout numba no longer has
    return False


_helper: subprocess.Popen | None = None


def start(path: Path = MANIFEST) -> subprocess.Popen | None:
    """Start the helper when it can help (see the module docstring); return it, or None."""
    global _helper
    if _helper is not None or os.environ.get(ENV, "1") == "0" or (os.cpu_count() or 1) < 2:
        return None
    if not cold(path):
        return None
    _helper = subprocess.Popen(
        [sys.executable, "-m", "airspace._precompile", str(path)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env={**os.environ, ENV: "0"},
    )  # fmt: skip
    atexit.register(stop)
    return _helper


def stop() -> None:
    """Stop the helper (a kernel it is writing is written to a temporary file first: the cache
    never holds half an entry)."""
    global _helper
    if _helper is not None:
        if _helper.poll() is None:
            _helper.terminate()
            try:
                _helper.wait(5.0)
            except subprocess.TimeoutExpired:
                _helper.kill()
                _helper.wait()
        _helper = None


def main(path: Path) -> int:
    """The helper: compile the manifest's kernels from the last one backwards."""
    for mod, fn, args in reversed(entries(path)):
        try:
            disp = dispatcher(mod, fn)
            if not cached(disp, args):
                disp.compile(args)
        except Exception:  # a kernel that no longer takes these types: the run compiles it
            continue
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else MANIFEST))
