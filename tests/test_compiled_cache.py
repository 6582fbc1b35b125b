"""numba's on-disk cache of the engine under concurrent processes: with the index lock of
:func:`estimators.compiled.cache.lock_index_updates`, two processes that save different
entries into one cache index at the same time both keep theirs, each naming its own data."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

from estimators.compiled import cache

# One process's save of entry ``key`` into the index ``probe`` of folder ``where``. Reading the
# index is slowed by 1 s, so two such saves started together both read it before either
# writes, unless the lock makes them take turns.
_SAVER = """
import importlib.util, sys, time
from numba.core import caching

# the module alone (not the estimators package, whose imports take seconds)
spec = importlib.util.spec_from_file_location("cache", {path!r})
cache = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cache)

if {locked}:
    assert cache.lock_index_updates()
load = caching.IndexDataCacheFile._load_index

def slow_load(self):
    out = load(self)
    time.sleep(1.0)
    return out

caching.IndexDataCacheFile._load_index = slow_load
f = caching.IndexDataCacheFile({where!r}, "probe", ("stamp", 1))
print("ready", flush=True)
sys.stdin.readline()
f.save(("key", {key}), "data of {key}")
"""


def _save_together(where: Path, locked: bool) -> dict[object, str]:
    where.mkdir()
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                _SAVER.format(path=cache.__file__, locked=locked, where=str(where), key=k),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for k in (1, 2)
    ]
    for p in procs:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    for p in procs:  # both start their save now
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    for p in procs:
        assert p.wait(timeout=60) == 0
    from numba.core import caching

    f = caching.IndexDataCacheFile(str(where), "probe", ("stamp", 1))
    index = f._load_index()
    return {key: f.load(key) for key in index}


def test_concurrent_saves_into_one_index_keep_both_entries(tmp_path: Path) -> None:
    got = _save_together(tmp_path / "locked", locked=True)
    assert got == {("key", 1): "data of 1", ("key", 2): "data of 2"}
    assert (tmp_path / "locked" / "probe.nbi.lock").is_file()


def test_without_the_lock_one_of_two_concurrent_entries_is_lost(tmp_path: Path) -> None:
    """What the lock prevents (numba's own save): each process writes the index it read
    plus its own entry, so the last writer's index lacks the other's entry."""
    got = _save_together(tmp_path / "unlocked", locked=False)
    assert len(got) == 1


def test_the_lock_is_installed_once_and_clear_removes_its_files(tmp_path: Path) -> None:
    from numba.core import caching

    assert cache.lock_index_updates() and cache.lock_index_updates()
    assert getattr(caching.IndexDataCacheFile.save, "index_locked", False)
    cached = tmp_path / "estimators" / "compiled" / "__pycache__"
    cached.mkdir(parents=True)
    names = ["step.f-1.py311.nbi", "step.f-1.py311.1.nbc", "step.f-1.py311.nbi.lock", "keep.pyc"]
    for name in names:
        (cached / name).write_bytes(pickle.dumps(name))
    assert cache.clear(tmp_path) == 3
    assert [p.name for p in cached.iterdir()] == ["keep.pyc"]


def test_the_parallel_engine_starts_numba_threads_before_it_runs() -> None:
    """Asking for the parallel episode starts numba's threading layer: an engine whose
    parallel passes all load from the on-disk cache would otherwise call the scheduler
    through a null pointer (run in a fresh process, since the layer starts once)."""
    code = (
        "from numba.np.ufunc import parallel\n"
        "from estimators.compiled import step\n"
        "assert not parallel._is_initialized\n"
        "step.episode('serial', techniques=False)\n"
        "assert not parallel._is_initialized\n"
        "step.episode('parallel', techniques=False)\n"
        "assert parallel._is_initialized\n"
        "print('ok')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"
