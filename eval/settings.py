"""The typed schema of ``python -m eval``'s own keys: everything in ``configs/config.yaml`` that
is not a part.

Recommended import: ``from eval.settings import RunSettings``.

The parts (``dataset``, ``estimator``, ``motion``, ...) are checked against the signatures of
their ``_target_`` (:mod:`eval.parts`); the run's own keys (``particles``, ``seed``,
``resample_threshold``, ``evaluation``, ``output``) are checked against these frozen
dataclasses the same way: the YAML node is validated against the dataclass's annotations (an
unknown key, a value of the wrong type or an option outside a ``Literal`` is one
:class:`~eval.parts.ConfigError` line naming the key), then the dataclass is built, and its
``__post_init__`` checks the ranges. The defaults here equal those of ``configs/config.yaml``
(a test compares them), so the Python API without a config gets the command line's run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from eval.parts import ConfigError, check_params

#: Particle counts above this need more memory than a laptop has for the state arrays.
MAX_PARTICLES = 50_000_000


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True, kw_only=True)
class EvaluationSettings:
    """``evaluation``: how runs are scored (see :mod:`eval.trajectory`)."""

    rpe_distance: float = 1.0  #: m, window of the distance RPE (along the ground truth)
    rpe_time: float = 1.0  #: s, window of the time RPE
    align: bool = False  #: SE(2)-align the estimate onto the truth before ATE/RPE/NEES

    def __post_init__(self) -> None:
        for key in ("rpe_distance", "rpe_time"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"evaluation.{key} must be > 0, got {getattr(self, key)!r}")


@dataclass(frozen=True, kw_only=True)
class OutputSettings:
    """``output``: which files a run writes and how it reports progress."""

    plots: bool = True  #: trajectory.png and error.png
    diagnostics: bool = True  #: with plots: diagnostics.png
    tum: bool = True  #: estimate.tum (and truth.tum)
    animation: bool = False  #: belief.gif
    animation_every: int = 10  #: steps between two frames of belief.gif
    snapshot_every: int = 50  #: keep the belief every N steps (0: none)
    progress: Literal["auto", True, False] = "auto"  #: progress bar (auto: only on a terminal)
    resume: bool = True  #: skip a run whose directory holds a finished run of this config

    def __post_init__(self) -> None:
        if self.snapshot_every < 0:
            raise ConfigError(
                f"output.snapshot_every must be an integer >= 0, got {self.snapshot_every!r}"
            )
        if self.animation_every < 1:
            raise ConfigError(
                f"output.animation_every must be an integer >= 1, got {self.animation_every!r}"
            )


@dataclass(frozen=True, kw_only=True)
class RunSettings:
    """The run's own top-level keys."""

    particles: int | None = 1000  #: number of particles (particle estimators only)
    seed: int = 0  #: seed of the run's numpy Generator
    resample_threshold: float | None = None  #: None: resample after every update
    evaluation: EvaluationSettings = field(default_factory=EvaluationSettings)
    output: OutputSettings = field(default_factory=OutputSettings)

    def __post_init__(self) -> None:
        if self.particles is not None:
            check_particles(self.particles)
        if not _integer(self.seed) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        f = self.resample_threshold
        if f is not None and (isinstance(f, bool) or not _number(f) or not 0 < f <= 1):
            raise ConfigError(f"resample_threshold must be in (0, 1] or null, got {f!r}")


def check_particles(value: Any) -> int:
    """The particle count of a particle estimator: an integer in [1, :data:`MAX_PARTICLES`]."""
    if not _integer(value) or not 1 <= value <= MAX_PARTICLES:
        raise ConfigError(f"particles must be an integer in [1, {MAX_PARTICLES:,}], got {value!r}")
    return int(value)


#: The top-level keys :class:`RunSettings` types (the others are parts or app-specific).
KEYS = ("particles", "seed", "resample_threshold", "evaluation", "output")


def _section(cls: type, node: Any, section: str) -> dict[str, Any]:
    if node is None:
        return {}
    if not isinstance(node, Mapping):
        raise ConfigError(f"{section}: expected a mapping of keys, got {node!r}")
    params = dict(node)
    check_params(cls, params, section, set())
    return params


def run_settings(cfg: Mapping[str, Any]) -> RunSettings:
    """The run's own keys of a resolved config, validated (one-line :class:`ConfigError`).

    A key missing from ``cfg`` takes the schema's default.
    """
    top = {k: cfg[k] for k in ("particles", "seed", "resample_threshold") if k in cfg}
    evaluation = EvaluationSettings(
        **_section(EvaluationSettings, cfg.get("evaluation"), "evaluation")
    )
    output = OutputSettings(**_section(OutputSettings, cfg.get("output"), "output"))
    return RunSettings(**top, evaluation=evaluation, output=output)


def _number(value: Any) -> bool:
    return isinstance(value, int | float)
