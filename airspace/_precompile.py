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

Two processes then read and write one cache. numba writes a kernel's index entry before its
machine code, and names the machine-code file by the number of entries it read, so two writers
of the same function could pair an entry with the other's code. While a helper runs, both
processes therefore save and load cache entries under an exclusive lock on a file in the
entry's cache folder (:func:`serialize_cache`).

Nothing is started when the cache holds the kernels already, when this process may use only one
core, on systems without ``fcntl`` (Windows), or when ``AIRSPACE_PRECOMPILE`` is ``0``, ``no``,
``off`` or ``false``. A kernel the helper could not compile (a manifest line that no longer
matches its kernel) is remembered in the cache root, per manifest and numba version, and not
asked for again. The manifest is plain text, one ``module:function`` and the argument types
numba prints per line; ``tools/bench_jit.py --manifest`` writes it from a cold run of the main
job (kernels that are not attributes of their module are left out), and a test checks that every
entry names a kernel the main job compiles, with those types.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib
import os
import subprocess
import sys
import threading
from pathlib import Path

#: The main job's kernels in the order its first steps compile them.
MANIFEST = Path(__file__).with_name("kernels") / "first_calls.txt"

#: Set to ``0`` (or ``no``, ``off``, ``false``) to never start the helper.
ENV = "AIRSPACE_PRECOMPILE"


def enabled() -> bool:
    """Whether the environment allows the helper."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "no", "off", "false")


def cores() -> int:
    """The cores this process may run on (its CPU affinity, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity on this system
        return os.cpu_count() or 1


def entries(path: Path = MANIFEST) -> list[tuple[str, str, tuple]]:
    """``(module, function, argument types)`` of every manifest line, in file order; a line
    that does not parse is left out."""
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
        try:  # the package's own file, type names only (no builtins)
            out.append((mod, fn, tuple(eval(args, {"__builtins__": {}}, ns))))
        except Exception:
            continue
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


def _key(mod: str, fn: str, args: tuple) -> str:
    """One manifest entry as the failure memo names it."""
    return f"{mod}:{fn} {tuple(args)!r}"


def _failed_path(path: Path) -> Path:
    """Where the lines the helper could not compile are remembered (per manifest text, numba
    and Python version), in the cache root."""
    import numba

    from airspace import _jit_cache

    root = os.environ.get("NUMBA_CACHE_DIR") or _jit_cache.cache_root()
    key = hashlib.sha256(
        f"{path.read_text()}|{numba.__version__}|{sys.version}".encode()
    ).hexdigest()[:16]
    return Path(root) / f"precompile-failed-{key}.txt"


def _failed(path: Path) -> set[str]:
    try:
        return set(_failed_path(path).read_text().splitlines())
    except (OSError, ValueError):
        return set()


def cold(path: Path = MANIFEST) -> bool:
    """Whether some kernel of the manifest is not in the cache (the last ones are checked
    first: the helper starts from them). Lines that name no kernel, and kernels the helper
    could not compile before, are passed over."""
    try:
        items = entries(path)
        failed = _failed(path)
    except Exception:  # an unreadable manifest: no helper
        return False
    for mod, fn, args in reversed(items):
        if _key(mod, fn, args) in failed:
            continue
        try:
            if not cached(dispatcher(mod, fn), args):
                return True
        except Exception:  # a kernel renamed since the manifest was written, or a cache
            continue  # layout numba no longer has
    return False


@contextlib.contextmanager
def _locked(folder: str):
    import fcntl

    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, ".airspace-cache.lock"), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


_serialized = False


def serialize_cache() -> None:
    """Make numba's cache saves and loads in this process hold an exclusive lock on their cache
    folder (see the module docstring). Idempotent."""
    global _serialized
    if _serialized:
        return
    from numba.core import caching

    cls = caching.IndexDataCacheFile
    save, load = cls.save, cls.load

    def locked_save(self, key, data):
        with _locked(self._cache_path):
            return save(self, key, data)

    def locked_load(self, key):
        with _locked(self._cache_path):
            return load(self, key)

    cls.save, cls.load = locked_save, locked_load
    _serialized = True


_helper: subprocess.Popen | None = None


def start(path: Path = MANIFEST) -> subprocess.Popen | None:
    """Start the helper when it can help (see the module docstring); return it, or None.
    Never raises: a helper that cannot start leaves the run as it was."""
    global _helper
    if _helper is not None or not enabled() or cores() < 2:
        return None
    try:
        import fcntl  # noqa: F401  (the cache lock)

        if not cold(path):
            return None
        import airspace

        root = str(Path(airspace.__file__).resolve().parents[1])  # this airspace, not the cwd's
        pp = os.environ.get("PYTHONPATH")
        env = {**os.environ, ENV: "0", "PYTHONPATH": root + (os.pathsep + pp if pp else "")}
        serialize_cache()
        _helper = subprocess.Popen(
            [sys.executable, "-P", "-m", "airspace._precompile", str(path)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env=env,
        )  # fmt: skip
    except Exception:
        _helper = None
        return None
    threading.Thread(target=_helper.wait, daemon=True).start()  # reaped when it ends by itself
    atexit.register(stop)
    return _helper


def stop() -> None:
    """Stop the helper (numba writes a kernel to a temporary file and renames it: the cache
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
    """The helper: compile the manifest's kernels from the last one backwards; remember the
    ones that fail."""
    serialize_cache()
    failed = _failed(path)
    new = []
    for mod, fn, args in reversed(entries(path)):
        name = _key(mod, fn, args)
        if name in failed:
            continue
        try:
            disp = dispatcher(mod, fn)
            if not cached(disp, args):
                disp.compile(args)
        except Exception:  # a kernel that no longer takes these types: the run compiles it
            new.append(name)
    if new:
        with contextlib.suppress(OSError):
            out = _failed_path(path)
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = out.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text("\n".join(sorted(failed | set(new))) + "\n")
            os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else MANIFEST))
