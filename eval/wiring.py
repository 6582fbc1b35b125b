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
from estimators.particle_filter import ParticleFilter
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


def _dataset_e205(params: dict[str, Any]) -> Episode:
    from datasets.e205 import load_e205

    allowed = {"path", "time_base", "fixed_dt", "nominal_dt", "gps_lag"}
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ConfigError(f"dataset (e205): unknown key(s) {unknown}; valid: {sorted(allowed)}")
    path = params.get("path")
    if not path:
        raise ConfigError("dataset (e205): set dataset.path=FILE (a raw *_filtered.csv lab log)")
    opts = {k: params[k] for k in sorted(allowed - {"path"}) if k in params}
    return load_e205(Path(path), **opts)


def _dataset_mrclam(params: dict[str, Any]) -> Episode:
    from datasets.mrclam import MrclamOptions, load_mrclam

    p = dict(params)
    root = p.pop("root", None)
    if not root:
        raise ConfigError("dataset (mrclam): set dataset.root=DIR (the MRCLAM_Dataset6 folder)")
    robot = p.pop("robot", 1)
    opts = construct(MrclamOptions, p, "dataset (mrclam)")
    return load_mrclam(Path(root), robot=robot, options=opts)


#: Dataset adapters: ``name -> builder(params) -> Episode`` (``params``: the ``dataset`` group
#: without ``name``). To add a dataset, register a function here and add configs/dataset/NAME.yaml.
DATASETS: dict[str, Callable[[dict[str, Any]], Episode]] = {
    "csv": _dataset_csv,
    "sim": _dataset_sim,
    "e205": _dataset_e205,
    "mrclam": _dataset_mrclam,
}


def build_dataset(params: dict[str, Any]) -> Episode:
    name, p = _pop_name(params, "dataset")
    return _choose(DATASETS, name, "dataset")(p)


# -- models -----------------------------------------------------------------------------------


def _motion_seed(params: dict[str, Any], episode: Episode) -> MotionModel:
    p = dict(params)
    if p.get("mean_speed") is None:
        if not episode.scenario.has_expected_path:
            raise ConfigError(
                "motion (seed): eq. (2) needs an expected path; set motion.mean_speed "
                "or use a motion model for this dataset (e.g. motion=unicycle)"
            )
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


def _motion_unicycle(params: dict[str, Any], episode: Episode) -> MotionModel:
    from models.odometry import UnicycleOdometry

    return construct(UnicycleOdometry, dict(params), "motion (unicycle)")


def _measurement_range_bearing(
    params: dict[str, Any], episode: Episode, motion: MotionModel
) -> MeasurementModel:
    from models.range_bearing import RangeBearingMeasurement

    p = dict(params)
    if p.get("landmarks") is None:
        p["landmarks"] = tuple(tuple(float(v) for v in lm) for lm in episode.scenario.landmarks)
    else:
        p["landmarks"] = tuple(tuple(float(v) for v in lm) for lm in p["landmarks"])
    return construct(
        RangeBearingMeasurement,
        p,
        "measurement (range_bearing)",
        state_space=motion.state_space,
    )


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
    "unicycle": _motion_unicycle,
}
MEASUREMENTS: dict[str, Callable[[dict[str, Any], Episode, MotionModel], MeasurementModel]] = {
    "seed": _measurement_seed,
    "lidar_frame": _measurement_lidar_frame,
    "range_bearing": _measurement_range_bearing,
}

#: The sensor suite (``Episode.kind``) each model is written for. A dataset adapter sets its
#: episode's kind; a model is only built on an episode of its kind (a clear error otherwise).
MODEL_KINDS: dict[str, str] = {
    "seed": "pylon",
    "speed_state": "pylon",
    "imu_accel": "pylon",
    "lidar_frame": "pylon",
    "unicycle": "odometry_range_bearing",
    "range_bearing": "odometry_range_bearing",
}


def _check_kind(group: str, name: str, episode: Episode) -> None:
    kind = MODEL_KINDS.get(name)
    if kind is not None and kind != episode.kind:
        fits = sorted(n for n, k in MODEL_KINDS.items() if k == episode.kind)
        raise ConfigError(
            f"{group}={name} is for '{kind}' data, but dataset {episode.name!r} is "
            f"'{episode.kind}'; models for it: {', '.join(fits) or 'none registered'}"
        )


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
    unknown = sorted(set(parts.options) - {"compiled"})
    if unknown:
        raise ConfigError(f"estimator (pf): unknown key(s) {unknown}; valid: ['compiled']")
    compiled = parts.options.get("compiled", "auto")
    if not (isinstance(compiled, bool) or compiled == "auto"):
        raise ConfigError(f"estimator.compiled must be true, false or auto, got {compiled!r}")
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
            compiled=compiled,
        )
    except EstimationError as exc:
        raise ConfigError(str(exc)) from None


def _estimator_ekf(parts: Parts) -> Estimator:
    if parts.options:
        raise ConfigError(f"estimator (ekf): unknown key(s) {sorted(parts.options)}")
    from estimators.ekf import EKF  # filterpy imports scipy.stats (~1 s): only when used

    return EKF(motion=parts.motion, measurement=parts.measurement)


def _estimator_ukf(parts: Parts) -> Estimator:
    from estimators.ukf import UKF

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
    bounding box (or, without one, the scenario's ``area``, else the landmarks' bounding box)
    plus ``margin`` (m), yaw from the first compass reading (uniform when the dataset has no
    compass: ``first_yaw`` is NaN)."""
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
    sc = episode.scenario
    if sc.expected_path is not None:
        lo, hi = sc.expected_path.min(axis=0) - margin, sc.expected_path.max(axis=0) + margin
    elif sc.area is not None:
        lo = np.array([sc.area[0], sc.area[2]]) - margin
        hi = np.array([sc.area[1], sc.area[3]]) + margin
    else:
        lo, hi = sc.landmarks.min(axis=0) - margin, sc.landmarks.max(axis=0) + margin
    no_compass = not np.isfinite(episode.first_yaw)
    pose = np.array([*(lo + hi) / 2, 0.0 if no_compass else episode.first_yaw])
    return Prior(
        kind="unknown",
        pose=pose,
        box=(lo[0], hi[0], lo[1], hi[1]),
        yaw_std=yaw_std,
        yaw_uniform=no_compass,
    )


def build_estimator(cfg: dict[str, Any], episode: Episode) -> Estimator:
    """The estimator of a resolved config (``cfg`` as a plain dict)."""
    est_name, est_opts = _pop_name(cfg["estimator"], "estimator")
    builder = _choose(ESTIMATORS, est_name, "estimator")
    motion_name, motion_params = _pop_name(cfg["motion"], "motion")
    meas_name, meas_params = _pop_name(cfg["measurement"], "measurement")
    _check_kind("motion", motion_name, episode)
    _check_kind("measurement", meas_name, episode)
    motion = _choose(MOTIONS, motion_name, "motion")(motion_params, episode)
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
