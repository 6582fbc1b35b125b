"""numba's on-disk cache of the engine: is a specialisation ready, where is it, clearing it.

Recommended import: ``from estimators.compiled import cache``.

Every kernel is compiled with ``cache=True``: the machine code of each specialisation (one per
combination of model records, serial or parallel, plain or with the robustness techniques) is
written next to its source, under ``__pycache__`` (or ``NUMBA_CACHE_DIR``), the first time a
run needs it, and loaded by later runs in well under a second. numba invalidates a cached
function when its own source file changes, not when a function it calls from another file
does: after editing a kernel in :mod:`models.kernels` or :mod:`estimators.compiled`, run
:func:`clear` (``python -m estimators.compiled.cache --clear``).

numba adds an entry to a function's cache index by reading the index, adding the entry and
writing it back, with no lock: two processes that compile different specialisations of one
function at the same time (a parallel sweep over extractors, the test suite on two workers)
can each write an index without the other's entry, or two entries naming the same code file,
so that a later run loads another specialisation's machine code. :func:`lock_index_updates`
(called when the engine loads) makes each such update hold an exclusive lock on a file beside
the index (``*.nbi.lock``), so concurrent updates take turns and none is lost.
"""

from __future__ import annotations

import argparse
import os
import pathlib
from typing import Any

_PACKAGES = ("models/kernels", "estimators/compiled")


def is_ready(dispatcher: Any, signature: tuple[Any, ...]) -> bool:
    """Whether ``dispatcher`` runs ``signature`` without compiling: compiled in this process,
    or in numba's on-disk cache index (numba internals; ``False`` if they moved)."""
    if tuple(signature) in dispatcher.overloads:
        return True
    try:
        index = dispatcher._cache._cache_file._load_index()
    except Exception:
        return False
    return any(key[0] == tuple(signature) for key in index)


def lock_index_updates() -> bool:
    """Make numba's cache saves (index read, entry added, index and code written) hold an
    exclusive ``fcntl`` lock on ``<index>.lock``, so processes saving into one index take
    turns (module docstring). Idempotent; returns whether the lock is in place (``False``
    without ``fcntl``, or if numba's internals moved: saves then stay as numba makes them)."""
    try:
        import fcntl

        from numba.core import caching
    except ImportError:
        return False
    cls = getattr(caching, "IndexDataCacheFile", None)
    original = getattr(cls, "save", None)
    if original is None:
        return False
    if getattr(original, "index_locked", False):
        return True

    def save(self: Any, key: Any, data: Any) -> None:
        try:
            fd = os.open(self._index_path + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError:  # a read-only cache folder: numba's own save reports the problem
            original(self, key, data)
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            original(self, key, data)  # re-reads the index under the lock
        finally:
            os.close(fd)  # releases the lock

    save.index_locked = True  # type: ignore[attr-defined]
    cls.save = save  # type: ignore[union-attr]
    return True


def cache_files(root: pathlib.Path | None = None) -> list[pathlib.Path]:
    """The engine's cache files (``*.nbi`` indexes, ``*.nbc`` code and the indexes'
    ``*.nbi.lock`` files) under the packages."""
    base = root or pathlib.Path(__file__).resolve().parents[2]
    found: list[pathlib.Path] = []
    for pkg in _PACKAGES:
        for pattern in ("*.nbi", "*.nbc", "*.nbi.lock"):
            found.extend(sorted((base / pkg / "__pycache__").glob(pattern)))
    return found


def clear(root: pathlib.Path | None = None) -> int:
    """Delete the engine's cache files; returns how many."""
    files = cache_files(root)
    for f in files:
        f.unlink(missing_ok=True)
    return len(files)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m estimators.compiled.cache", description=__doc__)
    ap.add_argument("--clear", action="store_true", help="delete the cached kernels")
    args = ap.parse_args(argv)
    if args.clear:
        print(f"deleted {clear()} cache files")
    else:
        for f in cache_files():
            print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
