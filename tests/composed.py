"""Test helper: the resolved config of ``python -m eval OVERRIDES`` as a plain dict."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]

#: A short simulated run with a known start: seconds, not minutes.
SIM = ("dataset=sim", "dataset.n_steps=300", "start=known", "output.progress=false")


def config(*overrides: str) -> dict[str, Any]:
    """Compose ``configs/config.yaml`` with ``overrides`` and resolve it (no ``hydra`` node)."""
    with initialize_config_dir(str(REPO / "configs"), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    plain = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(plain, dict)
    plain.pop("hydra", None)
    return plain  # type: ignore[return-value]
