"""The compiled (numba) particle filter, and the factory that picks the path.

Recommended import: ``from estimators.compiled import make_particle_filter``.

:func:`make_particle_filter` (the ``_target_`` of ``configs/estimator/pf.yaml``) builds a
:class:`~estimators.compiled.filter.CompiledParticleFilter` when every part has a kernel, and
the numpy :class:`~estimators.particle_filter.ParticleFilter` otherwise:

* each model is asked for its kernel (:class:`models.base.CompilableMotion`,
  :class:`models.base.CompilableMeasurement`); the likelihood wrappers (``mixture``,
  ``student_t``) come with their base model's kernel;
* the four resamplers of :mod:`estimators.resampling` and the ``max_weight``, ``mean`` and
  (fast) ``subtractive`` extractors have kernels, the latter with any bound ``radius`` and
  ``candidates`` (``subtractive_exact`` runs on the numpy path);
* the recovery's re-spread of a degenerate update runs in Python between compiled calls; its
  augmented-MCL injection is tracked by the kernel, which returns at each step that injects;
* of the robustness techniques of the ``pf`` block (:func:`compiled_technique`),
  regularisation (without ``shrink``) runs in the kernel
  (:mod:`~estimators.compiled.techniques`); resetting's initialisation from the first
  measurement after an unknown start runs that one step on the numpy path's code between
  compiled calls, and its per-update test runs in the kernel for measurement models with an
  ``invert`` kernel (the pylon models), the rare step where it fires finishing on the numpy
  path's code; KLD-sampling draws its ancestors and count in the kernel, the survivors
  gathered into buffers of the new count between compiled calls; tempering's test runs in
  the kernel, the stages of an update that needs them on the numpy path's code; the
  linearised proposal runs in the kernel (:mod:`~estimators.compiled.proposal`) for models
  whose kernels offer its pieces (the speed-state motion with the pylon models). Resets with
  a model without an invert kernel, and the proposal with models without its kernels (the
  Lab 3 IMU motion, whose noise is not additive; the unicycle and range-bearing models), run
  on the numpy path.

``compiled="auto"`` (default) takes the compiled path whenever it can, ``True`` insists (a
one-line error naming the part without a kernel), ``False`` is numpy. The two paths draw
different random numbers (the compiled one from per-chunk streams, so a run is the same with
any number of threads): they agree statistically, and exactly when fed the same draws
(``tests/test_compiled.py``, ``tests/test_compiled_models.py``).

Importing this package does not import numba: the engine (:mod:`~estimators.compiled.step`,
:mod:`~estimators.compiled.streams`, :mod:`~estimators.compiled.resample`,
:mod:`~estimators.compiled.dispatch`) loads at the first compiled run, and compiles (or loads
from numba's on-disk cache) only the specialisation that run needs.
"""

from __future__ import annotations

import functools
from typing import Any

from estimators import extraction, resampling
from estimators.compiled.filter import CompiledParticleFilter, proposal_kernel, reset_kernel
from estimators.extraction import Extractor, max_weight
from estimators.kld import KLDSampling
from estimators.particle_filter import ParticleFilter
from estimators.proposal import LinearisedProposal
from estimators.recovery import Recovery
from estimators.regularisation import Regularisation
from estimators.resampling import Resampler, multinomial
from estimators.resetting import Resetting
from estimators.tempering import Tempering
from models.base import CompilableMeasurement, CompilableMotion, MeasurementModel, MotionModel
from models.errors import EstimationError

#: Resamplers and extractors that have kernels (by identity: a wrapped or user function takes
#: the numpy path; see :func:`compiled_extractor` for bound options).
COMPILED_RESAMPLERS: dict[Any, str] = {
    resampling.multinomial: "multinomial",
    resampling.stratified: "stratified",
    resampling.systematic: "systematic",
    resampling.residual: "residual",
}
COMPILED_EXTRACTORS: dict[Any, str] = {
    extraction.max_weight: "max_weight",
    extraction.mean: "mean",
    extraction.subtractive: "subtractive",
}


def compiled_extractor(extractor: Any) -> tuple[str, dict[str, Any]] | None:
    """``(name, options)`` if ``extractor`` has a kernel, else ``None``.

    A kernel extractor is one of :data:`COMPILED_EXTRACTORS` itself or a ``functools.partial``
    of one with keyword options only (what :func:`estimators.extraction.make` returns, e.g.
    ``make("subtractive", radius=0.5)``); the options are validated as ``make`` does.
    """
    func, opts = extractor, {}
    if isinstance(extractor, functools.partial):
        if extractor.args:
            return None
        func, opts = extractor.func, dict(extractor.keywords)
    try:
        name = COMPILED_EXTRACTORS.get(func)
    except TypeError:  # an unhashable callable
        return None
    if name is None or set(opts) - set(extraction.options(name)):
        return None
    extraction.make(name, **opts)  # the clear error of an invalid option value
    return name, opts


def _name(part: Any) -> str:
    fn = part.func if isinstance(part, functools.partial) else part
    return str(getattr(fn, "__name__", type(fn).__name__))


def compiled_support(
    motion: Any, measurement: Any, resampler: Any, extractor: Any, recovery: Any = None
) -> str | None:
    """``None`` if the compiled path covers these parts, else the part that has no kernel."""
    if not isinstance(motion, CompilableMotion) or motion.motion_kernel() is None:
        return f"motion model {type(motion).__name__}"
    if (
        not isinstance(measurement, CompilableMeasurement)
        or measurement.measurement_kernel() is None
    ):
        return f"measurement model {type(measurement).__name__}"
    if getattr(motion, "state_space", None) != getattr(measurement, "state_space", None):
        return "measurement model (its state space differs from the motion model's)"
    if resampler not in COMPILED_RESAMPLERS:
        return f"resampler {_name(resampler)!r}"
    if compiled_extractor(extractor) is None:
        return f"extractor {_name(extractor)!r}"
    if recovery is not None and type(recovery) is not Recovery:
        return f"recovery {type(recovery).__name__}"
    return None


def compiled_technique(name: str, value: Any, measurement: Any = None, motion: Any = None) -> bool:
    """Whether the ``pf`` block's technique ``name`` with settings ``value`` runs on the
    compiled engine: regularisation without ``shrink``; resetting (its initialisation from the
    first measurement with any measurement model, its per-update resets with a measurement
    model whose kernel can invert the measurement: the pylon models); KLD-sampling;
    tempering; the linearised proposal with models whose kernels offer its pieces
    (:func:`~estimators.compiled.filter.proposal_kernel`)."""
    if name == "proposal":
        return isinstance(value, LinearisedProposal) and proposal_kernel(motion, measurement)
    if name == "regularisation":
        return isinstance(value, Regularisation) and not value.shrink
    if name == "resetting":
        if not isinstance(value, Resetting):
            return False
        return not value.reset or reset_kernel(measurement)
    if name == "tempering":
        return isinstance(value, Tempering)
    return name == "kld" and isinstance(value, KLDSampling)


def make_particle_filter(
    *,
    motion: MotionModel,
    measurement: MeasurementModel,
    num_particles: int,
    resampler: Resampler = multinomial,
    extractor: Extractor = max_weight,
    resample_threshold: float | None = None,
    compiled: bool | str = "auto",
    recovery: Recovery | None = None,
    regularisation: Regularisation | None = None,
    tempering: Tempering | None = None,
    kld: KLDSampling | None = None,
    resetting: Resetting | None = None,
    proposal: LinearisedProposal | None = None,
    start: str | None = None,
) -> ParticleFilter | CompiledParticleFilter:
    """The bootstrap particle filter on the compiled or the numpy path (module docstring).

    The parameters are :class:`~estimators.particle_filter.ParticleFilter`'s, plus
    ``compiled`` (``True``, ``False`` or ``"auto"``) and ``start``, the run's start kind
    (``"known"``: a ``resetting`` that only initialises from the first measurement, which it
    does after an unknown start only, does nothing and does not force the numpy path).
    """
    if not (isinstance(compiled, bool) or compiled == "auto"):
        raise EstimationError(f"compiled must be true, false or auto, got {compiled!r}")
    common: dict[str, Any] = {
        "motion": motion,
        "measurement": measurement,
        "num_particles": num_particles,
        "resampler": resampler,
        "extractor": extractor,
        "resample_threshold": resample_threshold,
        "recovery": recovery,
    }
    techniques: dict[str, Any] = {
        "regularisation": regularisation,
        "tempering": tempering,
        "kld": kld,
        "resetting": resetting,
        "proposal": proposal,
    }
    inert_reset = resetting is not None and (
        not resetting.active or (start == "known" and not resetting.reset)
    )
    detail = {"resetting": ".reset", "regularisation": ".shrink"}
    on = [
        name + detail.get(name, "")
        for name, value in techniques.items()
        if value is not None
        and not (name == "resetting" and inert_reset)
        and not compiled_technique(name, value, measurement, motion)
    ]
    reason = None
    if compiled is not False:
        reason = compiled_support(motion, measurement, resampler, extractor, recovery)
        if reason is None and on:
            reason = f"pf.{', pf.'.join(on)} (these robustness techniques run on numpy)"
    if compiled is not False and reason is None:
        return CompiledParticleFilter(
            **common,
            regularisation=regularisation,
            resetting=None if inert_reset else resetting,
            kld=kld,
            tempering=tempering,
            proposal=proposal,
        )
    if compiled is True:
        raise EstimationError(f"compiled=true: no compiled kernel for the {reason}")
    return ParticleFilter(**common, **techniques)


__all__ = [
    "COMPILED_EXTRACTORS",
    "COMPILED_RESAMPLERS",
    "CompiledParticleFilter",
    "compiled_extractor",
    "compiled_support",
    "compiled_technique",
    "make_particle_filter",
]
