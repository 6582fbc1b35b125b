"""Compile-time dispatch from a parameter record's type to its model's kernels.

Recommended import: ``from estimators.compiled import dispatch`` (used by
:mod:`estimators.compiled.step`).

Why a lookup by record type, not jitted functions passed as arguments: numba can pass a
jitted function to another as a first-class argument, but it cannot cache on disk a function
whose signature contains a dispatcher type, so every run would recompile the engine (about
20 s). Instead the engine calls three generic functions, :func:`motion_prepare`,
:func:`motion_sample` and :func:`row_loglik`; numba's ``@overload`` resolves each, while it
types the engine, to the kernels that :mod:`models.kernels.table` lists for the record's
class. The records are ordinary argument types, so each combination of models is compiled
once and cached like any other signature, and only the combinations a run uses are compiled.
A record type missing from the table is a typing error, which the filter turns into a clear
error before it compiles (:func:`check_registered`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba.core.errors import TypingError
from numba.extending import overload

from estimators.compiled.streams import draw_fixed
from models.kernels import records, table


def _entry(kind: str, rec: Any) -> Any:
    cls = getattr(rec, "instance_class", None)
    known: dict[Any, Any] = table.MOTION if kind == "motion" else table.MEASUREMENT
    found = known.get(cls)
    if found is None:
        raise TypingError(f"no {kind} kernel is registered for {cls!r} (models.kernels.table)")
    return found


def check_registered(motion: Any, measurement: Any) -> str | None:
    """``None`` if both records have kernels in :mod:`models.kernels.table`, else which not."""
    if type(motion) not in table.MOTION:
        return f"motion record {type(motion).__name__} (not in models.kernels.table)"
    if type(measurement) not in table.MEASUREMENT:
        return f"measurement record {type(measurement).__name__} (not in models.kernels.table)"
    return None


def draws_per_particle(motion: Any) -> tuple[int, int]:
    """``(uniforms, normals)`` one particle of ``motion``'s model draws per step."""
    entry = table.MOTION[type(motion)]
    return entry.uniforms, entry.normals


def gather_rows(motion: Any, rows: int) -> np.ndarray:
    """The rows (of ``rows``) of the survivors the engine gathers for ``motion``'s ``sample``:
    the entry's ``reads``, or all of them."""
    reads = table.MOTION[type(motion)].reads
    out = range(rows) if reads is None else [r for r in reads if 0 <= r < rows]
    return np.array(list(out), dtype=np.int64)


def motion_prepare(rec: Any, ctrl: Any, dt: Any, sv: Any) -> None:
    """The motion record's ``prepare`` (see :mod:`models.kernels.table`)."""
    raise NotImplementedError("called from compiled code only")


def motion_sample(
    rec: Any, sv: Any, src: Any, s0: Any, dst: Any, d0: Any, m: Any, U: Any, Z: Any
) -> None:
    """The motion record's ``sample`` (see :mod:`models.kernels.table`)."""
    raise NotImplementedError("called from compiled code only")


def motion_draws(rec: Any, st: Any, m: Any, U: Any, Z: Any) -> None:
    """The chunk's draws for the motion record's ``sample``
    (:func:`estimators.compiled.streams.draw_chunk`, the entry's counts compiled in)."""
    raise NotImplementedError("called from compiled code only")


def has_invert(measurement: Any) -> bool:
    """Whether the measurement record has an ``invert`` kernel (resetting's resets)."""
    entry = table.MEASUREMENT.get(type(measurement))
    return entry is not None and entry.invert is not None


def row_invert(rec: Any, row: Any, T: Any, j: Any, e0: Any, e1: Any) -> None:
    """The measurement record's ``invert`` of state ``j`` (a no-op for a record without one,
    which the filter never runs with resets)."""
    raise NotImplementedError("called from compiled code only")


@overload(row_invert)
def _row_invert(rec, row, T, j, e0, e1):
    fn = _entry("measurement", rec).invert
    if fn is None:

        def none(rec, row, T, j, e0, e1):
            return None

        return none

    def impl(rec, row, T, j, e0, e1):
        fn(rec, row, T, j, e0, e1)

    return impl


def row_loglik(lik: Any, rec: Any, row: Any, P: Any, lo: Any, m: Any, out: Any) -> None:
    """``out[j] = log p(row | particle lo + j)`` under the likelihood ``lik`` of ``rec``."""
    raise NotImplementedError("called from compiled code only")


@overload(motion_prepare)
def _motion_prepare(rec, ctrl, dt, sv):
    fn = _entry("motion", rec).prepare

    def impl(rec, ctrl, dt, sv):
        fn(rec, ctrl, dt, sv)

    return impl


@overload(motion_draws)
def _motion_draws(rec, st, m, U, Z):
    entry = _entry("motion", rec)
    nu, nz = entry.uniforms, entry.normals

    def impl(rec, st, m, U, Z):
        draw_fixed(st, m, U, Z, nu, nz)

    return impl


@overload(motion_sample)
def _motion_sample(rec, sv, src, s0, dst, d0, m, U, Z):
    fn = _entry("motion", rec).sample

    def impl(rec, sv, src, s0, dst, d0, m, U, Z):
        fn(rec, sv, src, s0, dst, d0, m, U, Z)

    return impl


@overload(row_loglik)
def _row_loglik(lik, rec, row, P, lo, m, out):
    entry = _entry("measurement", rec)
    kind = getattr(lik, "instance_class", None)
    loglik = entry.loglik
    if kind is records.GaussianLikelihood:

        def gaussian(lik, rec, row, P, lo, m, out):
            loglik(rec, row, P, lo, m, out)

        return gaussian
    if kind is records.MixtureLikelihood:
        mix = table.MIX

        def mixture(lik, rec, row, P, lo, m, out):
            loglik(rec, row, P, lo, m, out)
            mix(lik.log_keep, lik.log_out, out, m)

        return mixture
    if kind is records.StudentTLikelihood and entry.d2 is not None:
        d2 = entry.d2
        student = table.STUDENT_T

        def student_t(lik, rec, row, P, lo, m, out):
            d2(rec, row, P, lo, m, out)
            student(lik.const, lik.half_nu_m, lik.inv_nu, out, m)

        return student_t
    raise TypingError(f"no likelihood kernel for {kind!r} with {rec!r}")
