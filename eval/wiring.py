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
import math
import os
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
from estimators.kld import KLDSampling
from estimators.particle_filter import ParticleFilter
from estimators.proposal import LinearisedProposal
from estimators.recovery import Recovery, Region
from estimators.regularisation import Regularisation
from estimators.resetting import Resetting
from estimators.tempering import Tempering
from models.base import MeasurementModel, MotionModel
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement, SeedPylonMeasurement
from models.motion import ImuAccelMotion, SeedMotion, SpeedStateMotion, seed_mean_speed
from models.robust import RobustMeasurement

#: Particle counts above this need more memory than a laptop has for the state arrays.
MAX_PARTICLES = 50_000_000
#: Memory model of a PF step (see :func:`particle_memory_bytes`): float64 working copies of the
#: ``(N, d)`` particles (predicted, resampled, residuals for the covariance, motion temporaries)
#: and of ``(N,)`` vectors (log-weights, weights, likelihoods, cumulative sum, uniforms,
#: ancestors, speeds, noise).
STATE_COPIES = 6
VECTOR_COPIES = 8
#: Refuse a run whose estimate exceeds this fraction of the available memory.
MEMORY_FRACTION = 0.8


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


def available_memory_bytes() -> int | None:
    """Memory available to a new process (``MemAvailable`` on Linux), or ``None`` if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def particle_memory_bytes(n: int, d: int, n_snapshots: int = 0) -> int:
    """Estimated peak bytes of an ``n``-particle PF over a ``d``-dimensional state.

    ``STATE_COPIES`` float64 copies of the ``(n, d)`` particles and ``VECTOR_COPIES`` of
    ``(n,)`` vectors during a step, plus ``n_snapshots`` saved clouds (particles and weights).
    """
    return 8 * n * (STATE_COPIES * d + VECTOR_COPIES) + 8 * n_snapshots * n * (d + 1)


def check_particle_memory(n: int, d: int, n_snapshots: int = 0) -> None:
    """Raise :class:`ConfigError` if ``n`` particles would not fit in the available memory."""
    avail = available_memory_bytes()
    if avail is None:
        return
    need = particle_memory_bytes(n, d, n_snapshots)
    if need > MEMORY_FRACTION * avail:
        per = particle_memory_bytes(1, d, n_snapshots)
        most = int(MEMORY_FRACTION * avail // per)
        snaps = f" and {n_snapshots} saved snapshots (output.snapshot_every)" if n_snapshots else ""
        raise ConfigError(
            f"particles={n:,} needs about {need / 1e9:.1f} GB (state dim {d}{snaps}), more than "
            f"{MEMORY_FRACTION:.0%} of the {avail / 1e9:.1f} GB available; use at most about "
            f"{most:,} particles here"
        )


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
    unknown = sorted(set(params) - {"path", "max_gap"})
    if unknown:
        raise ConfigError(f"dataset: unknown key(s) {unknown}; valid: ['max_gap', 'path']")
    path = params.get("path")
    max_gap = params.get("max_gap")
    if max_gap is not None and (
        not isinstance(max_gap, int | float) or isinstance(max_gap, bool) or not max_gap > 0
    ):
        raise ConfigError(
            f"dataset.max_gap must be a number of seconds > 0 or null, got {max_gap!r}"
        )
    return load_csv(Path(path) if path else DEFAULT_DATASET, max_gap=max_gap)


def _dataset_sim(params: dict[str, Any]) -> Episode:
    p = dict(params)
    seed = p.pop("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError(f"dataset.seed must be an integer, got {seed!r}")
    for key in ("accel_sigma", "kidnap_offset", "lidar_outlier_range"):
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
        p["accel_var"] = number_list(p["accel_var"], 2, "motion.accel_var", "[var_x, var_y]")
    return construct(ImuAccelMotion, p, "motion (imu_accel)")


def _landmark_params(params: dict[str, Any], episode: Episode) -> dict[str, Any]:
    p = dict(params)
    if p.get("landmark") is None:
        p["landmark"] = tuple(float(v) for v in episode.scenario.landmarks[0])
    else:
        p["landmark"] = number_list(p["landmark"], 2, "measurement.landmark", "[x, y] (m)")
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


# -- robust likelihoods and recovery ----------------------------------------------------------

#: ``likelihood`` group: ``gaussian`` keeps the measurement model's own likelihood; the others
#: wrap it in :class:`~models.robust.RobustMeasurement` of that kind.
LIKELIHOODS = ("gaussian", "mixture", "student_t")
#: ``recovery`` group (:mod:`estimators.recovery`): ``none`` drops a degenerate update;
#: ``respread`` re-spreads the particles when every weight vanishes; ``augmented`` adds
#: augmented-MCL injection of random particles when the likelihood drops (kidnapping).
RECOVERIES: dict[str, dict[str, Any]] = {
    "none": {},
    "respread": {"on_degenerate": "respread", "inject": False},
    "augmented": {"on_degenerate": "respread", "uniform_fraction": 1.0, "inject": True},
}


def build_likelihood(params: dict[str, Any] | None, measurement: MeasurementModel) -> Any:
    """The measurement model with the configured likelihood (``None``: unchanged)."""
    if params is None:
        return measurement
    name, p = _pop_name(params, "likelihood")
    _choose(dict.fromkeys(LIKELIHOODS), name, "likelihood")
    if name == "gaussian":
        if p:
            raise ConfigError(f"likelihood (gaussian): unknown key(s) {sorted(p)}; valid: []")
        return measurement
    fields = {"mixture": {"outlier_prob", "outlier_radius"}, "student_t": {"dof"}}[name]
    unknown = sorted(set(p) - fields)
    if unknown:
        raise ConfigError(f"likelihood ({name}): unknown key(s) {unknown}; valid: {sorted(fields)}")
    return construct(RobustMeasurement, p, f"likelihood ({name})", base=measurement, kind=name)


def build_recovery(params: dict[str, Any] | None, region_points: Any) -> Recovery | None:
    """The configured recovery strategy over the bounding box of ``region_points`` plus
    ``margin`` (``None`` params or ``recovery=none``: no strategy)."""
    if params is None:
        return None
    name, p = _pop_name(params, "recovery")
    fixed = _choose(RECOVERIES, name, "recovery")
    if name == "none":
        if p:
            raise ConfigError(f"recovery (none): unknown key(s) {sorted(p)}; valid: []")
        return None
    margin = p.pop("margin", 1.0)
    if not _is_number(margin) or margin < 0:
        raise ConfigError(f"recovery.margin must be a number >= 0 (m), got {margin!r}")
    fixed_keys = sorted(set(p) & set(fixed))
    if fixed_keys:
        raise ConfigError(f"recovery ({name}): {fixed_keys} fixed by the option; choose another")
    if "spread" in p:
        spread = p["spread"]
        if not isinstance(spread, list | tuple) or not all(_is_number(v) for v in spread):
            raise ConfigError(f"recovery.spread must be [sx, sy, syaw] (m, m, rad), got {spread!r}")
        p["spread"] = tuple(spread)
    region = Region.around(region_points, float(margin))
    return construct(Recovery, {**p, **fixed}, f"recovery ({name})", region=region)


#: The ``pf`` block: the particle filter's robustness techniques (numpy path), each a
#: sub-block whose ``enabled`` key (``resetting``: ``init_fraction > 0`` or ``reset``) turns it
#: on; see docs/explanation/pf-robustness.md.
PF_TECHNIQUES: dict[str, type] = {
    "regularisation": Regularisation,
    "tempering": Tempering,
    "kld": KLDSampling,
    "resetting": Resetting,
    "proposal": LinearisedProposal,
}


def build_pf_techniques(params: dict[str, Any] | None, particles: int) -> dict[str, Any]:
    """``{technique: object}`` of the enabled ``pf`` sub-blocks (keyword arguments of
    :class:`~estimators.particle_filter.ParticleFilter`); ``None`` params: none."""
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise ConfigError(f"pf: expected a block of techniques, got {params!r}")
    unknown = sorted(set(params) - set(PF_TECHNIQUES))
    if unknown:
        raise ConfigError(f"pf: unknown key(s) {unknown}; valid: {sorted(PF_TECHNIQUES)}")
    out: dict[str, Any] = {}
    for name, cls in PF_TECHNIQUES.items():
        block = params.get(name)
        if block is None:
            continue
        if not isinstance(block, dict):
            raise ConfigError(f"pf.{name}: expected a block of options, got {block!r}")
        p = dict(block)
        if name != "resetting":
            enabled = p.pop("enabled", False)
            if not isinstance(enabled, bool):
                raise ConfigError(f"pf.{name}.enabled must be true or false, got {enabled!r}")
            if not enabled:  # an unused technique: only its key names are checked
                fields = {f.name for f in dataclasses.fields(cls) if f.init}
                unknown_keys = sorted(set(p) - fields)
                if unknown_keys:
                    raise ConfigError(
                        f"pf.{name}: unknown key(s) {unknown_keys}; valid: {sorted(fields)}"
                    )
                continue
        if name == "kld":
            if p.get("max_particles") is None:
                p["max_particles"] = particles
            if "bin_size" in p:
                p["bin_size"] = number_list(p["bin_size"], 3, "pf.kld.bin_size", "[m, m, rad]")
        if name == "regularisation" and p.get("dims") is not None:
            dims = p["dims"]
            if not isinstance(dims, list | tuple) or not all(
                isinstance(i, int) and not isinstance(i, bool) for i in dims
            ):
                raise ConfigError(f"pf.regularisation.dims must be a list of indices, got {dims!r}")
            p["dims"] = tuple(dims)
        obj = construct(cls, p, f"pf.{name}")
        if name == "resetting":
            if obj.active:
                out[name] = obj
        elif enabled:
            out[name] = obj
    return out


def number_list(value: Any, n: int, key: str, what: str) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats, or a :class:`ConfigError` naming ``key``."""
    if not isinstance(value, list | tuple) or len(value) != n or not all(map(_is_number, value)):
        raise ConfigError(f"{key} must be {what}, got {value!r}")
    return tuple(float(v) for v in value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


# -- validation before any work ---------------------------------------------------------------


def _group_name(cfg: dict[str, Any], group: str, registry: Any, required: bool = True) -> None:
    params = cfg.get(group)
    if params is None and not required:
        return
    if not isinstance(params, dict):
        raise ConfigError(f"{group}: expected a config group, got {params!r}")
    name, _ = _pop_name(params, group)
    _choose(registry, name, group)


def _check_sigmas(params: Any, section: str) -> None:
    """Every ``sigma*`` key of a group is a standard deviation: a finite number >= 0."""
    if not isinstance(params, dict):
        return
    for key, value in params.items():
        if not str(key).startswith("sigma") or value is None:
            continue
        values = value if isinstance(value, list | tuple) else [value]
        if not values or not all(_is_number(v) and v >= 0 for v in values):
            raise ConfigError(
                f"{section}.{key} must be a standard deviation (a finite number >= 0), "
                f"got {value!r}"
            )


def validate_config(cfg: dict[str, Any]) -> None:
    """Check names, ranges and the particle memory of a resolved config before any work.

    Raises :class:`ConfigError` (one line, naming the key and the valid choices or range).
    What needs the data (eq. 2's mean speed, the landmark, the state dimension of other
    models) is checked again when the parts are built.
    """
    _group_name(cfg, "dataset", DATASETS)
    _group_name(cfg, "estimator", ESTIMATORS)
    _group_name(cfg, "motion", MOTIONS)
    _group_name(cfg, "measurement", MEASUREMENTS)
    _group_name(cfg, "resampler", resampling.RESAMPLERS)
    _group_name(cfg, "extractor", extraction.EXTRACTORS)
    _group_name(cfg, "likelihood", dict.fromkeys(LIKELIHOODS), required=False)
    _group_name(cfg, "recovery", RECOVERIES, required=False)
    for group in ("motion", "measurement", "dataset"):
        _check_sigmas(cfg.get(group), group)
    particles = _check_particles(cfg.get("particles"))
    threshold = cfg.get("resample_threshold")
    if threshold is not None and not (_is_number(threshold) and 0 < threshold <= 1):
        raise ConfigError(f"resample_threshold must be in (0, 1] or null, got {threshold!r}")
    seed = cfg.get("seed")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    start = cfg.get("start")
    kind = start.get("kind") if isinstance(start, dict) else None
    if kind not in ("known", "unknown"):
        raise ConfigError(f"start: kind must be 'known' or 'unknown', got {kind!r}")
    if cfg.get("likelihood") is not None:
        dummy: Any = SeedPylonMeasurement()  # only the likelihood's own parameters are checked
        build_likelihood(cfg["likelihood"], dummy)
    if cfg.get("recovery") is not None:
        build_recovery(cfg["recovery"], [[0.0, 0.0], [1.0, 1.0]])
    build_pf_techniques(cfg.get("pf"), particles)
    output = cfg.get("output") or {}
    every = output.get("snapshot_every", 50)
    if not isinstance(every, int) or isinstance(every, bool) or every < 0:
        raise ConfigError(f"output.snapshot_every must be an integer >= 0, got {every!r}")
    if cfg["estimator"].get("name") in PARTICLE_ESTIMATORS:
        check_particle_memory(particles, 3)  # the pose is the smallest state


def _check_particles(particles: Any) -> int:
    if (
        not isinstance(particles, int)
        or isinstance(particles, bool)
        or not 1 <= particles <= MAX_PARTICLES
    ):
        raise ConfigError(
            f"particles must be an integer in [1, {MAX_PARTICLES:,}], got {particles!r}"
        )
    return particles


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
    recovery: Recovery | None = None
    #: The enabled robustness techniques of the ``pf`` block (:func:`build_pf_techniques`).
    techniques: dict[str, Any] = field(default_factory=dict)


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
            recovery=parts.recovery,
            **parts.techniques,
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
        raw = p.get("pose_std", (0.01, 0.01, 0.01))
        std = number_list(raw, 3, "start.pose_std", "three numbers >= 0 (m, m, rad)")
        if min(std) < 0:
            raise ConfigError(f"start.pose_std must be three numbers >= 0, got {raw!r}")
        return Prior(
            kind="known", pose=episode.scenario.start_pose, pose_std=(std[0], std[1], std[2])
        )
    margin_raw, yaw_raw = p.get("margin", 1.0), p.get("yaw_std", 0.0)
    if not (_is_number(margin_raw) and _is_number(yaw_raw)):
        raise ConfigError(
            f"start: margin and yaw_std must be numbers >= 0, got {margin_raw!r}, {yaw_raw!r}"
        )
    margin, yaw_std = float(margin_raw), float(yaw_raw)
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
    measurement = build_likelihood(cfg.get("likelihood"), measurement)
    particles = _check_particles(cfg.get("particles"))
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
    recovery = None
    techniques: dict[str, Any] = {}
    if est_name in PARTICLE_ESTIMATORS:
        techniques = build_pf_techniques(cfg.get("pf"), particles)
        every = int((cfg.get("output") or {}).get("snapshot_every", 50))
        n_snapshots = episode.n_steps // every + 2 if every > 0 else 0
        check_particle_memory(particles, motion.state_space.dim, n_snapshots)
        sc = episode.scenario
        points = [sc.landmarks]
        if sc.expected_path is not None:
            points.append(sc.expected_path)
        if sc.area is not None:
            points.append(np.array([[sc.area[0], sc.area[2]], [sc.area[1], sc.area[3]]]))
        recovery = build_recovery(cfg.get("recovery"), np.concatenate(points))
    parts = Parts(
        motion=motion,
        measurement=measurement,
        particles=particles,
        resampler=res_name,
        extractor=ext_name,
        resample_threshold=None if threshold is None else float(threshold),
        options=est_opts,
        extractor_options=ext_opts,
        recovery=recovery,
        techniques=techniques,
    )
    return builder(parts)
