"""numba's on-disk cache of the engine: is a specialisation ready, where is it, clearing it.

Recommended import: ``from estimators.compiled import cache``.

Every kernel is compiled with ``cache=True``: the machine code of each specialisation (one per
combination of model records, serial or parallel, plain or with the robustness techniques) is
written next to its source, under ``__pycache__`` (or ``NUMBA_CACHE_DIR``), the first time a
run needs it, and loaded by later runs in well under a second. numba invalidates a cached
function when its own source file changes, not when a function it calls from another file
does: after editing a kernel in :mod:`models.kernels` or :mod:`estimators.compiled`, run
:func:`clear` (``python -m estimators.compiled.cache --clear``).
"""

from __future__ import annotations

import argparse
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


def cache_files(root: pathlib.Path | None = None) -> list[pathlib.Path]:
    """The engine's cache files (``*.nbi`` indexes and ``*.nbc`` code) under the packages."""
    base = root or pathlib.Path(__file__).resolve().parents[2]
    found: list[pathlib.Path] = []
    for pkg in _PACKAGES:
        for pattern in ("*.nbi", "*.nbc"):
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
