"""Shared fixtures: fixed seeds, short simulated episodes, paths to the shared real data; two
test workers when pytest-xdist is installed (:func:`pytest_cmdline_main`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from datasets.simulate import SimConfig, simulate_episode
from datasets.types import Episode

REPO = Path(__file__).resolve().parents[1]
#: The real datasets lie beside the checkout (never copied into the repository).
SHARED_DATA = REPO.parent / "shared" / "data"
#: Test worker processes when pytest-xdist (the test extra) is installed and neither ``-n`` nor
#: ``--dist`` is given: the suite is mostly single-threaded (numba compiling, Hydra composing,
#: one CLI subprocess at a time), so two workers use both cores of a 2-core CI machine.
WORKERS = 2
#: The files that take longest on a fresh clone (measured: 1.5-5 min each), handed to the
#: workers first and longest first, so the two finish together instead of one waiting for the
#: other's last long file; the other files follow in their usual order.
LONGEST_FIRST = (
    "test_fuzz.py",
    "test_docs.py",
    "test_combinations.py",
    "test_sweeps.py",
    "test_grade_cli.py",
    "test_slurm_cluster.py",
    "test_grading_workflow.py",
    "test_compiled_techniques.py",
    "test_compiled_models.py",
    "test_sweeper.py",
)


def _cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config: pytest.Config) -> None:
    """The whole suite (``python -m pytest`` with no paths: the testpaths) runs on
    :data:`WORKERS` workers, whole files each (``--dist loadfile``: a file's module fixtures,
    such as the SLURM cluster of tests/test_slurm_cluster.py, are set up once, and its tests
    run in their order). Named files or tests (``python -m pytest tests/test_cli.py``), ``-n``
    or ``--dist`` given, ``-p no:xdist``, ``--pdb``, a machine with fewer cores and the workers
    themselves run as pytest alone would."""
    opt = config.option
    if (
        config.args_source != pytest.Config.ArgsSource.TESTPATHS
        or not config.pluginmanager.hasplugin("xdist")
        or hasattr(config, "workerinput")
        or os.environ.get("PYTEST_XDIST_WORKER")
        or getattr(opt, "numprocesses", None) is not None
        or getattr(opt, "dist", "no") != "no"
        or getattr(opt, "tx", None)
        or getattr(opt, "usepdb", False)
        or _cores() < WORKERS
    ):
        return
    opt.numprocesses = WORKERS
    opt.dist = "loadfile"
    opt.loadscopereorder = False  # keep the order of pytest_collection_modifyitems


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """On the workers, the files of :data:`LONGEST_FIRST` first (each file's tests keep their
    order; every worker collects the same order, as pytest-xdist requires)."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_configure(config: pytest.Config) -> None:
    # Worker processes compile kernels side by side: each update of a numba cache index is
    # locked (estimators.compiled.cache.lock_index_updates), whether or not the engine is
    # imported first.
    from estimators.compiled import cache

    cache.lock_index_updates()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def short_episode() -> Episode:
    """A 400-step simulated run (the square driven in 40 s)."""
    return simulate_episode(SimConfig(n_steps=400), seed=7)


@pytest.fixture(scope="session")
def full_episode() -> Episode:
    """The default-length simulated run (1010 steps), seed 3."""
    return simulate_episode(SimConfig(), seed=3)


def shared_data(*parts: str) -> Path:
    """A path under ../shared/data; skips locally if absent, fails in CI (it must be there)."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"shared data missing in CI: {path}")
        pytest.skip(f"shared data not found: {path}")
    return path
