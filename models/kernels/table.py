"""Which jitted functions belong to which parameter record (numba; imported by the engine).

Recommended import: ``from models.kernels import table``.

The compiled engine (:mod:`estimators.compiled`) finds a model's kernels here by the type of
the record its ``motion_kernel()`` / ``measurement_kernel()`` returns. A model of your own gets
a kernel by defining a record and two functions and registering them (see
:func:`register_motion` and :func:`register_measurement`; the docs' compiled-path page has a
worked example).

Kernel signatures (``m`` particles of a chunk; rows as in :mod:`models.kernels.records`):

* motion ``prepare(rec, ctrl, dt, sv)``: once per step, serially; ``ctrl`` is the step's
  control as a 2-D array (one row for a 1-D control, ``K`` rows for segments), ``sv`` a
  float64 scratch vector of :data:`STEP_VALUES` entries the sample function reads;
* motion ``sample(rec, sv, src, s0, dst, d0, m, U, Z)``: particles ``src[:, s0:s0+m]`` moved
  into ``dst[:, d0:d0+m]`` (possibly the same memory), every state row and the yaw's cos/sin
  rows written; ``U`` ``(uniforms, m)`` and ``Z`` ``(normals, m)`` are the chunk's draws.
  ``src`` is read only on the entry's ``reads`` rows: after a resampling the engine gathers
  just those rows of the survivors into ``src`` (a random-access copy per row, the dearest
  memory traffic of a multinomial step), and the others hold garbage;
* measurement ``loglik(rec, row, P, lo, m, out)``: ``out[j] = log p(row | P[:, lo + j])``;
* measurement ``d2(rec, row, P, lo, m, out)``: the squared Mahalanobis distance of the row
  (what the Student-t likelihood needs; ``None`` if the model has none);
* measurement ``invert(rec, row, T, j, e0, e1)``: state ``j`` of ``T`` moved to a pose
  consistent with the row, given its yaw, with the row's noise from the standard normals
  ``e0, e1`` (what resetting's per-update resets need; ``None`` if the model has none).

The linearised proposal (:mod:`estimators.compiled.proposal`) needs four more, ``None`` where
a model has none (a filter with the proposal and such a model runs on the numpy path):

* motion ``mean(rec, sv, src, s0, dst, d0, m)``: the noise-free move (the model's ``mean``),
  every state row and the yaw's cos/sin rows of ``dst`` written, reading only ``reads``;
* motion ``noise(rec, sv, q)``: the step's additive Gaussian noise covariance ``(d, d)`` (the
  model's ``noise_cov``), the same for every particle: only a model whose noise is additive,
  Gaussian and state-independent has these two;
* measurement ``residual(rec, row, P, lo, m, out, o0)``: the row's residual
  ``observed - predict`` (``res_dim`` components) into ``out[o0:o0 + res_dim, :m]``;
* measurement ``noise(rec, row, R, o0)``: the row's noise covariance into the block of ``R``
  at ``o0``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from models.kernels import range_bearing, records, robust, seed, speed, unicycle

#: Length of the per-step scratch vector a motion ``prepare`` fills.
STEP_VALUES = 16


class MotionEntry(NamedTuple):
    """A motion record's kernels, how many draws each particle takes per step, and the rows
    of ``src`` its ``sample`` reads (``None``: every row)."""

    prepare: Callable[..., Any]
    sample: Callable[..., Any]
    uniforms: int
    normals: int
    reads: tuple[int, ...] | None = None
    mean: Callable[..., Any] | None = None
    noise: Callable[..., Any] | None = None


class MeasurementEntry(NamedTuple):
    """A measurement record's kernels."""

    loglik: Callable[..., Any]
    d2: Callable[..., Any] | None
    invert: Callable[..., Any] | None = None
    residual: Callable[..., Any] | None = None
    noise: Callable[..., Any] | None = None
    res_dim: int = 0


MOTION: dict[type, MotionEntry] = {
    records.SeedMotionRecord: MotionEntry(
        seed.seed_prepare, seed.seed_sample, seed.SEED_UNIFORMS, seed.SEED_NORMALS, seed.SEED_READS
    ),
    records.SpeedStateRecord: MotionEntry(
        speed.speed_prepare,
        speed.speed_sample,
        speed.SPEED_UNIFORMS,
        speed.SPEED_NORMALS,
        speed.SPEED_READS,
        speed.speed_mean,
        speed.speed_noise,
    ),
    records.ImuAccelRecord: MotionEntry(
        speed.imu_prepare, speed.imu_sample, speed.IMU_UNIFORMS, speed.IMU_NORMALS, speed.IMU_READS
    ),
    records.UnicycleRecord: MotionEntry(
        unicycle.unicycle_prepare,
        unicycle.unicycle_sample,
        unicycle.UNICYCLE_UNIFORMS,
        unicycle.UNICYCLE_NORMALS,
    ),
}

MEASUREMENT: dict[type, MeasurementEntry] = {
    records.PylonRecord: MeasurementEntry(
        seed.pylon_loglik,
        seed.pylon_d2,
        seed.pylon_invert,
        seed.pylon_residual,
        seed.pylon_noise,
        seed.PYLON_RESIDUAL_DIM,
    ),
    records.RangeBearingRecord: MeasurementEntry(
        range_bearing.range_bearing_loglik, range_bearing.range_bearing_d2
    ),
}

#: The likelihood wrappers' kernels (:mod:`models.kernels.robust`), by record type.
MIX = robust.mix_chunk
STUDENT_T = robust.student_chunk


def register_motion(
    record: type,
    *,
    prepare: Callable[..., Any],
    sample: Callable[..., Any],
    uniforms: int,
    normals: int,
    reads: tuple[int, ...] | None = None,
    mean: Callable[..., Any] | None = None,
    noise: Callable[..., Any] | None = None,
) -> None:
    """Make the engine run ``prepare``/``sample`` (jitted) for motion records of type
    ``record`` (a flat ``NamedTuple``), drawing ``uniforms`` and ``normals`` per particle;
    ``reads`` lists the rows of ``src`` that ``sample`` (and ``mean``) read (``None``, the
    default: all, always safe; a row left out but read gives wrong particles after a
    resampling). ``mean`` and ``noise``: the linearised proposal's kernels (module
    docstring)."""
    rows = None if reads is None else tuple(sorted({int(r) for r in reads}))
    MOTION[record] = MotionEntry(prepare, sample, int(uniforms), int(normals), rows, mean, noise)


def register_measurement(
    record: type,
    *,
    loglik: Callable[..., Any],
    d2: Callable[..., Any] | None = None,
    invert: Callable[..., Any] | None = None,
    residual: Callable[..., Any] | None = None,
    noise: Callable[..., Any] | None = None,
    res_dim: int = 0,
) -> None:
    """Make the engine run ``loglik`` (``d2`` for a Student-t likelihood, ``invert`` for
    resetting's per-update resets; ``residual``, ``noise`` and ``res_dim`` for the linearised
    proposal) for measurement records of type ``record``."""
    MEASUREMENT[record] = MeasurementEntry(loglik, d2, invert, residual, noise, int(res_dim))
