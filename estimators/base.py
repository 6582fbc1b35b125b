"""The estimator interface every filter implements (and students' submissions too).

Recommended import: ``from estimators.base import Estimator, Prior, StepOutput``.

An estimator is driven one time step at a time::

    est.reset(prior, rng)
    for k in range(T):
        out = est.step(dt[k], controls[k], measurements[k])   # predict, then update if K > 0

It never sees file names, configs or ground truth. ``step`` returns a :class:`StepOutput`
(estimate, covariance, diagnostics); :meth:`Estimator.snapshot` returns what a plot of the
belief needs (particles and weights, or a mean and covariance).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from models.arrays import FloatArray
from models.base import StateSpace
from models.errors import EstimationError


@dataclass(frozen=True, kw_only=True)
class Prior:
    """The initial belief over the pose ``[x, y, yaw]``.

    ``kind="known"``: every particle at ``pose`` (Kalman filters use ``pose_std`` as the initial
    standard deviation). ``kind="unknown"``: positions uniform over ``box = (xmin, xmax, ymin,
    ymax)``, yaw equal to ``pose[2]`` (the first compass reading) plus ``N(0, yaw_std^2)``, or
    uniform over ``[-pi, pi)`` with ``yaw_uniform`` (datasets without a compass).
    """

    kind: Literal["known", "unknown"]
    pose: FloatArray
    pose_std: tuple[float, float, float] = (0.01, 0.01, 0.01)
    box: tuple[float, float, float, float] | None = None
    yaw_std: float = 0.0
    yaw_uniform: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("known", "unknown"):
            raise EstimationError(f"start must be 'known' or 'unknown', got {self.kind!r}")
        if self.kind == "unknown":
            if self.box is None:
                raise EstimationError("an unknown start needs a bounding box")
            xmin, xmax, ymin, ymax = self.box
            if not (xmax > xmin and ymax > ymin):
                raise EstimationError(f"unknown start: empty bounding box {self.box}")
        object.__setattr__(self, "pose", np.asarray(self.pose, dtype=np.float64).reshape(3))

    def sample_poses(self, n: int, rng: np.random.Generator) -> FloatArray:
        """``(n, 3)`` poses drawn from the prior (``known``: ``n`` copies of ``pose``)."""
        if self.kind == "known":
            return np.tile(self.pose, (n, 1))
        assert self.box is not None
        xmin, xmax, ymin, ymax = self.box
        out = np.empty((n, 3))
        out[:, 0] = rng.uniform(xmin, xmax, n)
        out[:, 1] = rng.uniform(ymin, ymax, n)
        if self.yaw_uniform:
            out[:, 2] = rng.uniform(-np.pi, np.pi, n)
        else:
            out[:, 2] = self.pose[2] + self.yaw_std * rng.standard_normal(n)
        return out

    def mean_cov(self) -> tuple[FloatArray, FloatArray]:
        """Gaussian moments of the prior, for the EKF/UKF."""
        if self.kind == "known":
            return self.pose.copy(), np.diag(np.square(self.pose_std))
        assert self.box is not None
        xmin, xmax, ymin, ymax = self.box
        mean = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, self.pose[2]])
        var = [
            (xmax - xmin) ** 2 / 12,
            (ymax - ymin) ** 2 / 12,
            np.pi**2 / 3 if self.yaw_uniform else max(self.yaw_std, self.pose_std[2]) ** 2,
        ]
        return mean, np.diag(var)


@dataclass(frozen=True, kw_only=True)
class StepOutput:
    """What one step of an estimator reports.

    ``mean`` is the state estimate ``(d,)``; ``cov`` its covariance ``(d, d)`` (the weighted
    particle covariance for a PF); ``log_likelihood`` the predictive log-likelihood of this step's
    measurement (NaN when nothing was measured); ``ess`` the effective sample size before
    resampling (NaN for Kalman filters); ``recovered`` whether a degenerate belief was repaired;
    ``nis``/``nis_dof`` the Kalman filters' normalised innovation squared (chi-square with
    ``nis_dof`` degrees of freedom if the filter is consistent).
    """

    mean: FloatArray
    cov: FloatArray | None = None
    ess: float = float("nan")
    resampled: bool = False
    updated: bool = False
    log_likelihood: float = float("nan")
    recovered: bool = False
    #: Normalised innovation squared of the step's update, summed over its rows (Kalman filters;
    #: NaN otherwise), and its degrees of freedom (rows used x measurement dimension).
    nis: float = float("nan")
    nis_dof: int = 0
    #: Particles carried into the next step (particle filters; 0 otherwise). Constant unless
    #: the particle count adapts (KLD-sampling).
    particle_count: int = 0


@dataclass(frozen=True, kw_only=True)
class Snapshot:
    """The belief for a plot: particles ``(N, d)`` with weights, or a Gaussian."""

    particles: FloatArray | None = None
    weights: FloatArray | None = None
    mean: FloatArray | None = None
    cov: FloatArray | None = None
    extra: dict[str, float] = field(default_factory=dict)


@runtime_checkable
class Estimator(Protocol):
    """A recursive state estimator over one :class:`~models.base.StateSpace`."""

    @property
    def state_space(self) -> StateSpace:
        """The state the estimator tracks (dimension, angles, where the pose is)."""
        ...

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        """Initialise the belief from ``prior``; all later randomness comes from ``rng``."""
        ...

    def step(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
        """Predict over ``dt`` with ``control``, then update with the ``(K, r)`` rows."""
        ...

    def snapshot(self) -> Snapshot:
        """The current belief, for plots."""
        ...


@runtime_checkable
class PathReporting(Protocol):
    """A particle estimator that says which path it runs and can compile before timing.

    The runner calls :meth:`prepare` before the timed run (its seconds are ``jit_s`` in
    ``metrics.json``) and records ``pf_path`` from :attr:`uses_compiled`.
    """

    @property
    def uses_compiled(self) -> bool:
        """Whether steps run on compiled kernels."""
        ...

    @property
    def will_compile(self) -> bool:
        """Whether :meth:`prepare` will compile (numba's cache is cold for this filter)."""
        ...

    def prepare(self) -> float:
        """Compile or load what the run needs; returns the seconds it took (0 if nothing)."""
        ...


@dataclass(frozen=True, kw_only=True)
class EpisodeArrays:
    """Per-step outputs of a whole-episode run (the fields of a FilterResult)."""

    means: FloatArray
    covs: FloatArray
    ess: FloatArray
    log_likelihood: FloatArray
    resampled: np.ndarray
    updated: np.ndarray
    recovered: np.ndarray
    step_time: FloatArray
    snapshots: dict[int, Snapshot]
    particle_count: np.ndarray | None = None  #: (T,) int64 the count after each step


@runtime_checkable
class EpisodeRunner(Protocol):
    """An estimator that can run all steps of an episode in a few calls (after ``reset``).

    ``run_episode`` returns the per-step arrays, or ``None`` to make the caller step it one
    step at a time; ``rows`` are the cleaned ``(K, r)`` measurement rows of each step.
    """

    def run_episode(
        self,
        *,
        dt: FloatArray,
        controls: Sequence[FloatArray] | FloatArray,
        rows: Sequence[FloatArray],
        snapshot_every: int = 50,
        progress: Callable[[int], None] | None = None,
    ) -> EpisodeArrays | None:
        """All steps in as few calls as possible (see the class docstring)."""
        ...


def check_particle_settings(num_particles: int, resample_threshold: float | None) -> None:
    """The particle count and resampling threshold a particle filter takes, checked (one-line
    :class:`~models.errors.EstimationError`); shared by the numpy and the compiled filter."""
    if num_particles < 1:
        raise EstimationError(f"particles must be >= 1, got {num_particles}")
    if resample_threshold is not None and not 0 < resample_threshold <= 1:
        raise EstimationError(
            f"resample_threshold must be in (0, 1] or null, got {resample_threshold}"
        )
