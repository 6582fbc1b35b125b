"""From a config to objects: the only place that turns names into datasets, models, estimators.

Recommended import: ``from eval import wiring``.

Every config group has a registry here: ``DATASETS``, ``MOTIONS``, ``MEASUREMENTS``,
``ESTIMATORS``; resamplers and extractors are resolved through their own registries in
:mod:`estimators`. A builder takes the group's parameters as a plain dict (and the episode where
a model needs data-derived values, like eq. (2)'s mean speed) and returns a typed object. Unknown
names and unknown keys raise :class:`ConfigError` listing what is valid, before any work starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from datasets import DEFAULT_DATASET
from datasets.csv_format import load_csv
from datasets.simulate import SimConfig, simulate_episode
from datasets.types import Episode
from estimators import extraction, resampling
from estimators.base import Estimator, Prior
from estimators.ekf import EKF
from estimators.particle_filter import ParticleFilter
from estimators.ukf import UKF
from models.base import MeasurementModel, MotionModel
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement, SeedPylonMeasurement
from models.motion import ImuAccelMotion, SeedMotion, SpeedStateMotion, seed_mean_speed

#: Particle counts above this need more memory than a laptop has for the state arrays.
MAX_PARTICLES = 50_000_000


class ConfigError(EstimationError):
    """A config value or name is invalid (exit code 2)."""


def construct(cls: type, params: dict[str, Any], section: str, **derived: Any) -> Any:
    """``cls(**params, **derived)`` with a clear error for unknown keys and bad values."""
    fields = {f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")}
    unknown = sorted(set(params) - fields)
    if unknown:
        raise ConfigError(
            f"{section}: unknown key(s) {unknown}; valid: {sorted(fields - set(derived))}"
        )
    try:
        return cls(**{**params, **derived})
    except EstimationError as exc:
        raise ConfigError(f"{section}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{section}: {exc}") from None


def _pop_name(params: dict[str, Any], section: str) -> tuple[str, dict[str, Any]]:
    p = dict(params)
    name = p.pop("name", None)
    if not isinstance(name, str):
        raise ConfigError(f"{section}: missing 'name'")
    return name, p


def _choose(registry: dict[str, Any], name: str, section: str) -> Any:
    if name not in registry:
        raise ConfigError(f"unknown {section} {name!r}; valid: {', '.join(sorted(registry))}")
    return registry[name]


# -- datasets ---------------------------------------------------------------------------------


def _dataset_csv(params: dict[str, Any]) -> Episode:
    unknown = sorted(set(params) - {"path"})
    if unknown:
        raise ConfigError(f"dataset: unknown key(s) {unknown}; valid: ['path']")
    path = params.get("path")
    return load_csv(Path(path) if path else DEFAULT_DATASET)


def _dataset_sim(params: dict[str, Any]) -> Episode:
    p = dict(params)
    seed = p.pop("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError(f"dataset.seed must be an integer, got {seed!r}")
    for key in ("accel_sigma", "kidnap_offset"):
        if key in p and p[key] is not None:
            p[key] = tuple(p[key])
    return simulate_episode(construct(SimConfig, p, "dataset (sim)"), seed=seed)


DATASETS: dict[str, Callable[[dict[str, Any]], Episode]] = {
    "csv": _dataset_csv,
    "sim": _dataset_sim,
}


def build_dataset(params: dict[str, Any]) -> Episode:
    name, p = _pop_name(params, "dataset")
    return _choose(DATASETS, name, "dataset")(p)


# -- models -----------------------------------------------------------------------------------


def _motion_seed(params: dict[str, Any], episode: Episode) -> MotionModel:
    p = dict(params)
    if p.get("mean_speed") is None:
        p["mean_speed"] = seed_mean_speed(
            episode.scenario.path_length, episode.n_steps, episode.nominal_dt
        )
    return construct(SeedMotion, p, "motion (seed)")


def _motion_speed_state(params: dict[str, Any], episode: Episode) -> MotionModel:
    return construct(SpeedStateMotion, dict(params), "motion (speed_state)")


def _motion_imu_accel(params: dict[str, Any], episode: Episode) -> MotionModel:
    p = dict(params)
    if p.get("accel_var") is not None:
        if not isinstance(p["accel_var"], list | tuple) or len(p["accel_var"]) != 2:
            raise ConfigError(
                f"motion (imu_accel): accel_var must be [var_x, var_y], got {p['accel_var']!r}"
            )
        p["accel_var"] = tuple(float(v) for v in p["accel_var"])
    return construct(ImuAccelMotion, p, "motion (imu_accel)")


def _landmark_params(params: dict[str, Any], episode: Episode) -> dict[str, Any]:
    p = dict(params)
    if p.get("landmark") is None:
        p["landmark"] = tuple(float(v) for v in episode.scenario.landmarks[0])
    else:
        p["landmark"] = tuple(p["landmark"])
    return p


def _measurement_seed(
    params: dict[str, Any], episode: Episode, motion: MotionModel
) -> MeasurementModel:
    return construct(
        SeedPylonMeasurement,
        _landmark_params(params, episode),
        "measurement (seed)",
        state_space=motion.state_space,
    )


def _measurement_lidar_frame(
    params: dict[str, Any], episode: Episode, motion: MotionModel
) -> MeasurementModel:
    return construct(
        LidarFrameMeasurement,
        _landmark_params(params, episode),
        "measurement (lidar_frame)",
        state_space=motion.state_space,
    )


MOTIONS: dict[str, Callable[[dict[str, Any], Episode], MotionModel]] = {
    "seed": _motion_seed,
    "speed_state": _motion_speed_state,
    "imu_accel": _motion_imu_accel,
}
MEASUREMENTS: dict[str, Callable[[dict[str, Any], Episode, MotionModel], MeasurementModel]] = {
    "seed": _measurement_seed,
    "lidar_frame": _measurement_lidar_frame,
}


# -- estimators -------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Parts:
    """The models and filter settings an estimator builder receives."""

    motion: MotionModel
    measurement: MeasurementModel
    particles: int
    resampler: str
    extractor: str
    resample_threshold: float | None
    options: dict[str, Any]
    #: Keyword options of the extractor (``extractor.radius`` for ``subtractive``).
    extractor_options: dict[str, Any] = field(default_factory=dict)


def _estimator_pf(parts: Parts) -> Estimator:
    unknown = sorted(set(parts.options))
    if unknown:
        raise ConfigError(f"estimator (pf): unknown key(s) {unknown}")
    try:
        resampler = resampling.get(parts.resampler)
        extractor = extraction.make(parts.extractor, **parts.extractor_options)
    except EstimationError as exc:
        raise ConfigError(str(exc)) from None
    try:
        return ParticleFilter(
            motion=parts.motion,
            measurement=parts.measurement,
            num_particles=parts.particles,
            resampler=resampler,
            extractor=extractor,
            resample_threshold=parts.resample_threshold,
        )
    except EstimationError as exc:
        raise ConfigError(str(exc)) from None


def _estimator_ekf(parts: Parts) -> Estimator:
    if parts.options:
        raise ConfigError(f"estimator (ekf): unknown key(s) {sorted(parts.options)}")
    return EKF(motion=parts.motion, measurement=parts.measurement)


def _estimator_ukf(parts: Parts) -> Estimator:
    return construct(
        UKF,
        parts.options,
        "estimator (ukf)",
        motion=parts.motion,
        measurement=parts.measurement,
    )


ESTIMATORS: dict[str, Callable[[Parts], Estimator]] = {
    "pf": _estimator_pf,
    "ekf": _estimator_ekf,
    "ukf": _estimator_ukf,
}
#: Estimators that use particles (the others ignore ``particles``, resampler and extractor).
PARTICLE_ESTIMATORS = {"pf"}


def build_prior(params: dict[str, Any], episode: Episode) -> Prior:
    """``start=known``: the scenario's start pose. ``start=unknown``: the expected path's
    bounding box plus ``margin`` (m), yaw from the first compass reading."""
    p = dict(params)
    kind = p.pop("kind", None)
    if kind == "known":
        allowed = {"pose_std"}
    elif kind == "unknown":
        allowed = {"margin", "yaw_std"}
    else:
        raise ConfigError(f"start: kind must be 'known' or 'unknown', got {kind!r}")
    unknown = sorted(set(p) - allowed)
    if unknown:
        raise ConfigError(f"start ({kind}): unknown key(s) {unknown}; valid: {sorted(allowed)}")
    if kind == "known":
        std = tuple(float(v) for v in p.get("pose_std", (0.01, 0.01, 0.01)))
        if len(std) != 3 or min(std) < 0:
            raise ConfigError(f"start.pose_std must be three numbers >= 0, got {std}")
        return Prior(kind="known", pose=episode.scenario.start_pose, pose_std=std)
    margin = float(p.get("margin", 1.0))
    yaw_std = float(p.get("yaw_std", 0.0))
    if margin < 0 or yaw_std < 0:
        raise ConfigError(f"start: margin and yaw_std must be >= 0, got {margin}, {yaw_std}")
    path = episode.scenario.expected_path
    lo, hi = path.min(axis=0) - margin, path.max(axis=0) + margin
    pose = np.array([*(lo + hi) / 2, episode.first_yaw])
    return Prior(kind="unknown", pose=pose, box=(lo[0], hi[0], lo[1], hi[1]), yaw_std=yaw_std)


def build_estimator(cfg: dict[str, Any], episode: Episode) -> Estimator:
    """The estimator of a resolved config (``cfg`` as a plain dict)."""
    est_name, est_opts = _pop_name(cfg["estimator"], "estimator")
    builder = _choose(ESTIMATORS, est_name, "estimator")
    motion_name, motion_params = _pop_name(cfg["motion"], "motion")
    motion = _choose(MOTIONS, motion_name, "motion")(motion_params, episode)
    meas_name, meas_params = _pop_name(cfg["measurement"], "measurement")
    measurement = _choose(MEASUREMENTS, meas_name, "measurement")(meas_params, episode, motion)
    particles = cfg.get("particles")
    if (
        not isinstance(particles, int)
        or isinstance(particles, bool)
        or not 1 <= particles <= MAX_PARTICLES
    ):
        raise ConfigError(
            f"particles must be an integer in [1, {MAX_PARTICLES:,}], got {particles!r}"
        )
    threshold = cfg.get("resample_threshold")
    if threshold is not None and not (isinstance(threshold, int | float) and 0 < threshold <= 1):
        raise ConfigError(f"resample_threshold must be in (0, 1] or null, got {threshold!r}")
    res_name, res_opts = _pop_name(cfg["resampler"], "resampler")
    ext_name, ext_opts = _pop_name(cfg["extractor"], "extractor")
    if res_opts:
        raise ConfigError(f"resampler: unknown key(s) {sorted(res_opts)}")
    _choose(resampling.RESAMPLERS, res_name, "resampler")
    _choose(extraction.EXTRACTORS, ext_name, "extractor")
    try:
        extraction.make(ext_name, **ext_opts)
    except EstimationError as exc:
        raise ConfigError(str(exc)) from None
    parts = Parts(
        motion=motion,
        measurement=measurement,
        particles=particles,
        resampler=res_name,
        extractor=ext_name,
        resample_threshold=None if threshold is None else float(threshold),
        options=est_opts,
        extractor_options=ext_opts,
    )
    return builder(parts)
