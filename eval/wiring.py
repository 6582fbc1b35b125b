"""From a config to objects: every part is built from its config node's ``_target_``.

Recommended import: ``from eval import wiring``.

:func:`build_dataset`, :func:`build_estimator` and :func:`build_prior` turn the nodes of a
resolved config into typed objects through :func:`eval.parts.build` (Hydra's ``instantiate``
on the node's ``_target_``, completed with what only the run knows: the episode's values, the
models already built). There is no registry to edit: a config group option *is* the part's
registration, so the lists below (:data:`ESTIMATORS`, :data:`MOTIONS`, ...) are read from the
config groups, and what a part is for (its sensor suite, whether it takes particles) is asked
of the part itself. Unknown keys, wrong types and bad values raise one-line
:class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Callable, Mapping
from typing import Any

from datasets.types import Episode
from estimators import extraction
from estimators.base import Estimator, Prior
from estimators.kld import KLDSampling
from estimators.proposal import LinearisedProposal
from estimators.recovery import Recovery
from estimators.regularisation import Regularisation
from estimators.resetting import Resetting
from estimators.tempering import Tempering
from eval import builtin, parts
from eval.parts import ConfigError
from eval.settings import MAX_PARTICLES as MAX_PARTICLES  # the largest particle count
from eval.settings import check_particles, run_settings
from models.base import MeasurementModel, MotionModel
from models.errors import EstimationError
from models.motion import seed_mean_speed

#: Memory model of a PF step (see :func:`particle_memory_bytes`): float64 working copies of the
#: ``(N, d)`` particles (predicted, resampled, residuals for the covariance, motion temporaries)
#: and of ``(N,)`` vectors (log-weights, weights, likelihoods, cumulative sum, uniforms,
#: ancestors, speeds, noise).
STATE_COPIES = 6
VECTOR_COPIES = 8
#: Refuse a run whose estimate exceeds this fraction of the available memory.
MEMORY_FRACTION = 0.8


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


def _targets(group: str) -> dict[str, Callable[..., Any]]:
    """``{option: target}`` of a config group (imported on use)."""
    out: dict[str, Callable[..., Any]] = {}
    for option, node in parts.group_options(group).items():
        target = node.get("_target_")
        if target is not None:
            try:
                out[option] = parts.resolve(target, group)
            except ConfigError:
                continue
    return out


class _Lazy(Mapping[str, Any]):
    """A read-only view of a config group's targets, read on first use."""

    def __init__(self, group: str) -> None:
        self._group = group
        self._data: dict[str, Any] | None = None

    def _get(self) -> dict[str, Any]:
        if self._data is None:
            self._data = _targets(self._group)
        return self._data

    def __getitem__(self, key: str) -> Any:
        return self._get()[key]

    def __iter__(self) -> Any:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


#: The options of each config group and the part each one builds (read from ``configs/``).
DATASETS: Mapping[str, Callable[..., Any]] = _Lazy("dataset")
MOTIONS: Mapping[str, Callable[..., Any]] = _Lazy("motion")
MEASUREMENTS: Mapping[str, Callable[..., Any]] = _Lazy("measurement")
ESTIMATORS: Mapping[str, Callable[..., Any]] = _Lazy("estimator")


def model_kinds() -> dict[str, str]:
    """``{option: sensor suite}`` of the motion and measurement options whose model declares
    the ``Episode.kind`` it is written for (its ``episode_kind``)."""
    out: dict[str, str] = {}
    for registry in (MOTIONS, MEASUREMENTS):
        for name, target in registry.items():
            kind = parts.part_kind(target)
            if kind is not None:
                out[name] = kind
    return out


def uses_particles(node: Mapping[str, Any] | None) -> bool:
    """Whether the estimator of ``node`` takes a particle count (``num_particles``)."""
    if not isinstance(node, Mapping):
        return False
    try:
        fn, _ = parts.prepare("estimator", node)
    except ConfigError:
        return False
    if fn is None:
        return False
    accepted, _ = parts.signature_params(fn)
    return "num_particles" in accepted or bool(getattr(fn, "uses_particles", False))


def estimator_takes(node: Mapping[str, Any] | None, name: str) -> bool:
    """Whether the estimator of ``node`` takes the parameter ``name`` (e.g. ``resampler``)."""
    if not isinstance(node, Mapping):
        return False
    try:
        fn, _ = parts.prepare("estimator", node)
    except ConfigError:
        return False
    return fn is not None and name in parts.signature_params(fn)[0]


def is_particle_estimator(name: str) -> bool:
    """Whether the estimator option ``name`` takes particles (see :func:`uses_particles`)."""
    return uses_particles({"name": name})


def __getattr__(name: str) -> Any:
    if name == "MODEL_KINDS":
        return model_kinds()
    if name == "PARTICLE_ESTIMATORS":
        return frozenset(n for n in ESTIMATORS if is_particle_estimator(n))
    raise AttributeError(f"module 'eval.wiring' has no attribute {name!r}")


def _check_kind(group: str, node: Mapping[str, Any], episode: Episode) -> None:
    fn, _ = parts.prepare(group, node)
    kind = parts.part_kind(fn)
    if kind is not None and kind != episode.kind:
        kinds = model_kinds()
        registry = MOTIONS if group == "motion" else MEASUREMENTS
        fits = sorted(n for n in registry if kinds.get(n) == episode.kind)
        raise ConfigError(
            f"{group}={parts.label(node)} is for '{kind}' data, but dataset {episode.name!r} is "
            f"'{episode.kind}'; models for it: {', '.join(fits) or 'none registered'}"
        )


# -- building -------------------------------------------------------------------------------


def build_dataset(params: Mapping[str, Any]) -> Episode:
    """The episode of the ``dataset`` node."""
    episode = parts.build("dataset", params)
    if not isinstance(episode, Episode):
        raise ConfigError(
            f"dataset._target_ must return a datasets.types.Episode, got {type(episode).__name__}"
        )
    return episode


def _mean_speed(episode: Episode) -> Callable[[], float]:
    def value() -> float:
        if not episode.scenario.has_expected_path:
            raise ConfigError(
                "motion: eq. (2) needs an expected path; set motion.mean_speed "
                "or use a motion model for this dataset (e.g. motion=unicycle)"
            )
        return seed_mean_speed(episode.scenario.path_length, episode.n_steps, episode.nominal_dt)

    return value


def build_motion(params: Mapping[str, Any], episode: Episode) -> MotionModel:
    """The motion model; ``mean_speed`` (eq. 2) from the dataset when the config leaves it null."""
    _check_kind("motion", params, episode)
    model: MotionModel = parts.build(
        "motion", params, {"mean_speed": _mean_speed(episode), "episode": lambda: episode}
    )
    return model


def build_measurement(
    params: Mapping[str, Any], episode: Episode, motion: MotionModel
) -> MeasurementModel:
    """The measurement model on the motion model's state space; ``landmark``/``landmarks``
    from the dataset when the config leaves them null."""
    _check_kind("measurement", params, episode)
    landmarks = episode.scenario.landmarks
    model: MeasurementModel = parts.build(
        "measurement",
        params,
        {
            "state_space": lambda: motion.state_space,
            "landmark": lambda: tuple(float(v) for v in landmarks[0]),
            "landmarks": lambda: tuple(tuple(float(v) for v in lm) for lm in landmarks),
            "episode": lambda: episode,
        },
    )
    return model


def build_likelihood(params: Mapping[str, Any] | None, measurement: MeasurementModel) -> Any:
    """The measurement model wrapped in the configured likelihood (``_target_: null``:
    unchanged)."""
    wrapped = parts.build("likelihood", params, {"base": lambda: measurement})
    return measurement if wrapped is None else wrapped


def build_recovery(params: Mapping[str, Any] | None, region_points: Any) -> Recovery | None:
    """The configured recovery strategy over the bounding box of ``region_points`` plus
    ``margin`` (``None`` params or ``_target_: null``: no strategy)."""
    recovery: Recovery | None = parts.build(
        "recovery", params, {"region_points": lambda: region_points}
    )
    return recovery


def build_prior(params: Mapping[str, Any], episode: Episode) -> Prior:
    """The initial belief of the ``start`` node (see :func:`eval.builtin.start`)."""
    prior = parts.build("start", params, {"episode": lambda: episode})
    if not isinstance(prior, Prior):
        raise ConfigError(
            f"start._target_ must return an estimators.base.Prior, got {type(prior).__name__}"
        )
    return prior


def build_extractor(params: Mapping[str, Any]) -> Any:
    """The extractor function with its options bound (validated by the extractor module when
    it is a built-in)."""
    fn = parts.function("extractor", params)
    base = getattr(fn, "func", fn)
    name = getattr(base, "__name__", "")
    if extraction.EXTRACTORS.get(name) is base:
        try:
            extraction.make(name, **getattr(fn, "keywords", {}))
        except ConfigError:
            raise
        except Exception as exc:
            raise ConfigError(str(exc).splitlines()[0]) from None
    return fn


def build_estimator(cfg: Mapping[str, Any], episode: Episode) -> Estimator:
    """The estimator of a resolved config (``cfg`` as a plain dict).

    The estimator's constructor asks for what it needs by name: ``motion``, ``measurement``
    (with its likelihood), ``num_particles`` (the top-level ``particles``),
    ``resample_threshold``, ``resampler``, ``extractor``, ``recovery``, ``episode``, ``start``
    (the start kind).
    """
    motion = build_motion(cfg["motion"], episode)
    measurement = build_likelihood(
        cfg.get("likelihood"), build_measurement(cfg["measurement"], episode, motion)
    )
    wants_particles = uses_particles(cfg["estimator"])
    particles = check_particles(cfg.get("particles")) if wants_particles else None
    if particles is not None:
        every = int((cfg.get("output") or {}).get("snapshot_every", 50))
        n_snapshots = episode.n_steps // every + 2 if every > 0 else 0
        check_particle_memory(particles, motion.state_space.dim, n_snapshots)
    techniques = build_pf_techniques(cfg.get("pf"), particles) if particles is not None else {}
    threshold = cfg.get("resample_threshold")
    context: dict[str, Callable[[], Any]] = {
        "motion": lambda: motion,
        "measurement": lambda: measurement,
        "num_particles": lambda: particles,
        "resample_threshold": lambda: None if threshold is None else float(threshold),
        "resampler": lambda: parts.function("resampler", cfg["resampler"]),
        "extractor": lambda: build_extractor(cfg["extractor"]),
        "recovery": lambda: build_recovery(cfg.get("recovery"), builtin.region_points(episode)),
        "episode": lambda: episode,
        "start": lambda: parts.label(cfg.get("start")) or "unknown",
        # the ``pf`` block's enabled robustness techniques (None: off)
    }
    for name in PF_TECHNIQUES:  # the ``pf`` block's enabled robustness techniques (None: off)
        context[name] = functools.partial(techniques.get, name)
    estimator: Estimator = parts.build("estimator", cfg["estimator"], context)
    return estimator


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


# -- validation before any work ---------------------------------------------------------------


def number_list(value: Any, n: int, key: str, what: str) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats, or a :class:`ConfigError` naming ``key``."""
    if not isinstance(value, list | tuple) or len(value) != n or not all(map(_is_number, value)):
        raise ConfigError(f"{key} must be {what}, got {value!r}")
    return tuple(float(v) for v in value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


#: The run supplies these parameters by name (see docs/how-to/plugins.md), so the schema check
#: before the data is read does not ask the config for them.
SUPPLIED: dict[str, set[str]] = {
    "dataset": set(),
    "motion": {"mean_speed", "episode"},
    "measurement": {"state_space", "landmark", "landmarks", "episode"},
    "likelihood": {"base"},
    "recovery": {"region_points"},
    "start": {"episode"},
    "estimator": {
        "motion",
        "measurement",
        "num_particles",
        "resample_threshold",
        "resampler",
        "extractor",
        "recovery",
        "episode",
        "start",
        *PF_TECHNIQUES,
    },
}


def validate_config(cfg: Mapping[str, Any]) -> None:
    """Check a resolved config before any work: every part's target, keys and types (against
    its signature), the top-level values and the particle memory. One-line :class:`ConfigError`.

    The parts' own constructors check their values when they are built (after the dataset is
    read, since some values come from it).
    """
    for group, supplied in SUPPLIED.items():
        node = cfg.get(group)
        if node is None and group in ("likelihood", "recovery"):
            continue
        fn, params = parts.prepare(group, node)
        if fn is not None:
            parts.check_params(fn, params, group, supplied)
    for group in ("resampler", "extractor"):
        if group in cfg:
            parts.function(group, cfg[group])
    if "seed" not in cfg:
        raise ConfigError("seed must be an integer >= 0, got None")
    run_settings(cfg)  # particles, seed, resample_threshold, evaluation, output
    if uses_particles(cfg["estimator"]):
        particles = check_particles(cfg.get("particles"))
        build_pf_techniques(cfg.get("pf"), particles)
        check_particle_memory(particles, 3)  # the smallest state
