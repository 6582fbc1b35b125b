"""Shared fixtures: fixed seeds, short simulated episodes, paths to the shared real data."""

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
