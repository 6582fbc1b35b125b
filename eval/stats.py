"""Summary statistics over repeated runs: mean and a Student-t confidence interval.

Recommended import: ``from eval.stats import mean_ci, ci_table``.

The interval is the classic one for the mean of ``n`` independent runs (seeds)::

    mean ± t_{(1 + confidence) / 2, n - 1} · s / sqrt(n),    s = sample std (ddof = 1)

With ``n = 1`` the interval is undefined (NaN bounds, not a zero-width interval); missing
values (``None``/NaN, e.g. ATE without ground truth) are left out and ``n`` counts the rest.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as _st


@dataclass(frozen=True)
class MeanCI:
    """Mean of ``n`` finite values with the two-sided ``confidence`` interval ``[lo, hi]``."""

    mean: float
    lo: float
    hi: float
    n: int
    confidence: float = 0.95

    @property
    def half_width(self) -> float:
        return (self.hi - self.lo) / 2


def mean_ci(values: Iterable[float | None], confidence: float = 0.95) -> MeanCI:
    """Mean and Student-t confidence interval of the finite entries of ``values``."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return MeanCI(math.nan, math.nan, math.nan, 0, confidence)
    mean = float(np.mean(x))
    if n == 1:
        return MeanCI(mean, math.nan, math.nan, 1, confidence)
    sem = float(np.std(x, ddof=1)) / math.sqrt(n)
    half = float(_st.t.ppf((1 + confidence) / 2, n - 1)) * sem
    return MeanCI(mean, mean - half, mean + half, n, confidence)


def ci_table(
    df: pd.DataFrame,
    by: Sequence[str],
    metrics: Sequence[str],
    confidence: float = 0.95,
) -> pd.DataFrame:
    """One row per group of ``by``: ``runs`` and, per metric, ``<m>_mean``, ``<m>_lo``,
    ``<m>_hi`` and ``<m>_n`` (the finite values used). Groups keep their first-seen order;
    missing ``by`` values (None/NaN) form groups of their own."""
    rows = []
    for key, group in df.groupby(list(by), dropna=False, sort=False):
        keys = key if isinstance(key, tuple) else (key,)
        row: dict[str, object] = dict(zip(by, keys, strict=True))
        row["runs"] = len(group)
        for m in metrics:
            ci = mean_ci(group[m].tolist() if m in group else [], confidence)
            row[f"{m}_mean"] = ci.mean
            row[f"{m}_lo"] = ci.lo
            row[f"{m}_hi"] = ci.hi
            row[f"{m}_n"] = ci.n
        rows.append(row)
    columns = [*by, "runs"] + [f"{m}_{s}" for m in metrics for s in ("mean", "lo", "hi", "n")]
    return pd.DataFrame(rows, columns=columns)


def format_ci(mean: float, lo: float, hi: float, digits: int = 3) -> str:
    """``"0.131 [0.119, 0.143]"``; ``"0.131 (n=1)"`` without an interval; ``"—"`` if no value."""
    if not math.isfinite(mean):
        return "—"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{mean:.{digits}f} (n=1)"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
