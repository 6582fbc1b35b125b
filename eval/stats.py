"""Summary statistics over repeated runs: intervals that respect each metric, paired tests.

Recommended import: ``from eval.stats import metric_interval, ci_table, compare_groups``.

* :func:`metric_interval`: the interval that fits a metric's range (:func:`metric_spec`):
  Wilson score for fractions (:func:`fraction_ci`), a BCa bootstrap of the mean for skewed
  nonnegative metrics such as RMSEs (:func:`bootstrap_ci`), Student t for unbounded ones
  (:func:`mean_ci`). No bound ever leaves the metric's range.
* :func:`paired_comparison` / :func:`compare_groups`: two estimators over the same datasets and
  seeds: the median difference with its order-statistic interval and the Wilcoxon signed-rank
  test (Holm-adjusted over several pairs); :func:`verdict` says it in words.

The Student-t interval (:func:`mean_ci`) is the classic one for the mean of ``n`` runs::

    mean ± t_{(1 + confidence) / 2, n - 1} · s / sqrt(n),    s = sample std (ddof = 1)

With ``n = 1`` the interval is undefined (NaN bounds, not a zero-width interval); missing
values (``None``/NaN, e.g. ATE without ground truth) are left out and ``n`` counts the rest.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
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


#: Per-run trial counts behind a fraction metric (columns of metrics.json / results.csv).
COUNT_COLUMNS: dict[str, str] = {"nees_in_bounds": "nees_steps", "nis_in_bounds": "nis_steps"}


def ci_table(
    df: pd.DataFrame,
    by: Sequence[str],
    metrics: Sequence[str],
    confidence: float = 0.95,
) -> pd.DataFrame:
    """One row per group of ``by``: ``runs`` and, per metric, ``<m>_mean``, ``<m>_lo``,
    ``<m>_hi``, ``<m>_n`` (the finite values used) and ``<m>_method`` (see
    :func:`metric_interval`; a fraction's trials come from :data:`COUNT_COLUMNS`). Groups keep
    their first-seen order; missing ``by`` values (None/NaN) form groups of their own."""
    rows = []
    for key, group in df.groupby(list(by), dropna=False, sort=False):
        keys = key if isinstance(key, tuple) else (key,)
        row: dict[str, object] = dict(zip(by, keys, strict=True))
        row["runs"] = len(group)
        for m in metrics:
            values = group[m].tolist() if m in group else []
            count_col = COUNT_COLUMNS.get(m)
            counts = (
                pd.to_numeric(group[count_col], errors="coerce").tolist()
                if count_col is not None and count_col in group and m in group
                else None
            )
            ci = metric_interval(m, values, counts, confidence)
            row[f"{m}_mean"] = ci.mean
            row[f"{m}_lo"] = ci.lo
            row[f"{m}_hi"] = ci.hi
            row[f"{m}_n"] = ci.n
            row[f"{m}_method"] = ci.method
        rows.append(row)
    columns = [*by, "runs"] + [
        f"{m}_{s}" for m in metrics for s in ("mean", "lo", "hi", "n", "method")
    ]
    return pd.DataFrame(rows, columns=columns)


def format_ci(mean: float, lo: float, hi: float, digits: int = 3, n: int | None = None) -> str:
    """``"0.131 [0.119, 0.143]"``; ``"0.131 (n=1)"`` without an interval (``n`` values, 1 if
    not given); ``"—"`` if no value."""
    if not math.isfinite(mean):
        return "—"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{mean:.{digits}f} (n={n if n is not None else 1})"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


# -- intervals that respect the metric ----------------------------------------------------------

#: Kinds of metric and the interval each gets: ``fraction`` (in [0, 1]: Wilson score interval),
#: ``nonnegative`` (errors, times: skewed and >= 0: BCa bootstrap of the mean), ``real``
#: (unbounded, e.g. log-likelihoods: Student t).
FRACTION, NONNEGATIVE, REAL = "fraction", "nonnegative", "real"


@dataclass(frozen=True)
class MetricSpec:
    """What a metric's values can be: its ``kind`` and its range ``[lo, hi]``."""

    kind: str
    lo: float = -math.inf
    hi: float = math.inf


_FRACTION = MetricSpec(FRACTION, 0.0, 1.0)
_NONNEG = MetricSpec(NONNEGATIVE, 0.0, math.inf)
_REAL = MetricSpec(REAL)

#: The range of every metric the reports show; a metric not listed here is treated by its name
#: (``*_rmse``, ``*_s``, ``*_ms``: nonnegative; ``*_in_bounds``, ``*_fraction``: fractions).
METRIC_SPECS: dict[str, MetricSpec] = {
    "nees_in_bounds": _FRACTION,
    "nis_in_bounds": _FRACTION,
    "ate_time_above_0_5m": _FRACTION,
    "nees_mean": _NONNEG,
    "nis_mean_per_dof": _NONNEG,
    "mean_ess": _NONNEG,
    "mean_log_likelihood": _REAL,
    "mean_log_likelihood_per_row": _REAL,
}


def metric_spec(metric: str) -> MetricSpec:
    """The :class:`MetricSpec` of ``metric`` (see :data:`METRIC_SPECS`)."""
    if metric in METRIC_SPECS:
        return METRIC_SPECS[metric]
    if metric.endswith(("_in_bounds", "_fraction")):
        return _FRACTION
    if metric.endswith(("_rmse", "_s", "_ms", "_m")):
        return _NONNEG
    return _REAL


@dataclass(frozen=True)
class Interval:
    """A point estimate with its two-sided ``confidence`` interval and how it was made.

    ``method``: ``t`` (Student t), ``bootstrap`` (BCa bootstrap of the mean), ``wilson``
    (Wilson score interval at the effective number of trials), ``equal`` (every value equal:
    a zero-width interval at that value), ``none`` (too few values: NaN bounds)."""

    mean: float
    lo: float
    hi: float
    n: int
    method: str
    confidence: float = 0.95


#: Fewest values a bootstrap interval is computed from (below it: NaN bounds, never a
#: resample of two points that looks like an interval).
MIN_BOOTSTRAP = 3
#: Resamples of the bootstrap; a fixed generator makes a report's intervals reproducible.
N_RESAMPLES = 4999
_BOOTSTRAP_SEED = 20240


def _finite(values: Iterable[float | None]) -> np.ndarray:
    x = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return x[np.isfinite(x)]


def bootstrap_ci(
    values: Iterable[float | None],
    confidence: float = 0.95,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
) -> Interval:
    """Mean of the finite ``values`` with a BCa bootstrap interval (``scipy.stats.bootstrap``),
    clipped to the metric's range ``[lo, hi]``; percentile bootstrap where BCa is undefined.

    A bootstrap of the mean never leaves ``[min(values), max(values)]``, so it respects the
    range of a skewed nonnegative metric where ``mean ± t·s/√n`` does not; with few values it
    is narrower than its nominal level (it cannot see spread it has not sampled)."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = _finite(values)
    n = int(x.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, "none", confidence)
    mean = float(np.clip(np.mean(x), lo, hi))
    if n == 1:
        return Interval(mean, math.nan, math.nan, 1, "none", confidence)
    if np.ptp(x) == 0:
        return Interval(mean, mean, mean, n, "equal", confidence)
    if n < MIN_BOOTSTRAP:
        return Interval(mean, math.nan, math.nan, n, "none", confidence)
    b_lo, b_hi = math.nan, math.nan
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa's degenerate-data warning: we fall back
            res = _st.bootstrap(
                (x,),
                np.mean,
                confidence_level=confidence,
                n_resamples=N_RESAMPLES,
                method=method,
                rng=np.random.default_rng(_BOOTSTRAP_SEED),
            )
        b_lo, b_hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(b_lo) and math.isfinite(b_hi):
            break
    floor, ceil = max(lo, float(x.min())), min(hi, float(x.max()))
    return Interval(
        mean,
        float(np.clip(b_lo, floor, ceil)),
        float(np.clip(b_hi, floor, ceil)),
        n,
        "bootstrap",
        confidence,
    )


def wilson_interval(p: float, n: float, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``p`` observed over ``n`` (> 0) trials::

        (p + z²/2n ± z·sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)

    Always inside [0, 1] (unlike the Wald interval ``p ± z·sqrt(p(1-p)/n)``); ``n`` may be an
    effective, non-integer number of trials."""
    if not n > 0:
        return math.nan, math.nan
    p = min(max(float(p), 0.0), 1.0)
    z = float(_st.norm.ppf((1 + confidence) / 2))
    z2 = z * z
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def fraction_ci(
    fractions: Iterable[float | None],
    counts: Iterable[float | None] | None = None,
    confidence: float = 0.95,
) -> Interval:
    """Mean of per-run fractions (e.g. NEES in bounds: in-bound steps / steps) with a Wilson
    score interval at the *effective* number of trials.

    The steps of one run are correlated, so they are not independent trials: the effective
    number is Kish's, ``n_eff = p(1 - p) / Var(mean)`` with the between-run variance
    ``Var(mean) = s² / runs`` (``s``: standard deviation of the runs' fractions), capped at the
    total number of steps ``sum(counts)``. With one run, or runs that all agree, it is the total
    number of steps (the most the data can say). Without ``counts`` a single run has no
    interval."""
    p_i = np.array([np.nan if v is None else float(v) for v in fractions], dtype=np.float64)
    if counts is None:
        m_i = np.full(p_i.shape, np.nan)
    else:
        m_i = np.array([np.nan if v is None else float(v) for v in counts], dtype=np.float64)
        if m_i.shape != p_i.shape:
            raise ValueError("fractions and counts must have the same length")
    ok = np.isfinite(p_i)
    p_i, m_i = np.clip(p_i[ok], 0.0, 1.0), m_i[ok]
    runs = int(p_i.size)
    if runs == 0:
        return Interval(math.nan, math.nan, math.nan, 0, "none", confidence)
    p = float(np.mean(p_i))
    total = float(np.sum(m_i)) if np.all(np.isfinite(m_i)) and np.all(m_i > 0) else math.nan
    var_mean = float(np.var(p_i, ddof=1)) / runs if runs >= 2 else math.nan
    if runs >= 2 and var_mean > 0 and 0 < p < 1:
        n_eff = p * (1 - p) / var_mean
        n_eff = min(n_eff, total) if math.isfinite(total) else n_eff
    else:
        n_eff = total
    if not (math.isfinite(n_eff) and n_eff > 0):
        return Interval(p, math.nan, math.nan, runs, "none", confidence)
    lo, hi = wilson_interval(p, n_eff, confidence)
    return Interval(p, min(lo, p), max(hi, p), runs, "wilson", confidence)


def metric_interval(
    metric: str,
    values: Iterable[float | None],
    counts: Iterable[float | None] | None = None,
    confidence: float = 0.95,
) -> Interval:
    """The interval that fits ``metric`` (see :func:`metric_spec`): Wilson for fractions
    (``counts``: the trials behind each fraction), bootstrap for nonnegative metrics, Student
    t for unbounded ones. Every bound lies in the metric's range."""
    spec = metric_spec(metric)
    if spec.kind == FRACTION:
        return fraction_ci(values, counts, confidence)
    if spec.kind == NONNEGATIVE:
        return bootstrap_ci(values, confidence, lo=spec.lo, hi=spec.hi)
    ci = mean_ci(values, confidence)
    method = "t" if math.isfinite(ci.lo) else "none"
    if ci.n >= 2 and ci.lo == ci.hi:
        method = "equal"
    return Interval(ci.mean, ci.lo, ci.hi, ci.n, method, confidence)


# -- paired comparisons ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Paired:
    """A paired comparison of ``a`` against ``b`` (differences ``a - b`` over matched runs).

    ``median_diff`` with its distribution-free interval ``[lo, hi]`` (order statistics of the
    differences, actual coverage ``coverage`` >= the requested level where ``n`` allows it),
    and the two-sided Wilcoxon signed-rank ``p_value`` (1 when every difference is 0)."""

    n: int
    median_diff: float
    lo: float
    hi: float
    coverage: float
    p_value: float


def median_ci(values: Iterable[float | None], confidence: float = 0.95) -> Interval:
    """Median with the distribution-free order-statistic interval ``[x_(k), x_(n+1-k)]``.

    Its coverage is ``1 - 2 P(B <= k - 1)`` with ``B ~ Binomial(n, 1/2)``; ``k`` is the largest
    with coverage >= ``confidence``. Below 6 values (95%) no ``k`` reaches it: the interval is
    then ``[min, max]`` and ``confidence`` holds its actual, lower coverage."""
    x = np.sort(_finite(values))
    n = int(x.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, "none", confidence)
    med = float(np.median(x))
    k = 1
    for cand in range(1, n // 2 + 1):
        if 1 - 2 * float(_st.binom.cdf(cand - 1, n, 0.5)) >= confidence:
            k = cand
        else:
            break
    coverage = 1 - 2 * float(_st.binom.cdf(k - 1, n, 0.5))
    return Interval(med, float(x[k - 1]), float(x[n - k]), n, "order", coverage)


def paired_comparison(a: ArrayLike, b: ArrayLike, confidence: float = 0.95) -> Paired:
    """Compare matched values ``a[i]`` and ``b[i]`` (same dataset, same seed); pairs with a
    non-finite side are left out."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError("a and b must be paired (same length)")
    d = (x - y)[np.isfinite(x) & np.isfinite(y)]
    n = int(d.size)
    if n == 0:
        return Paired(0, math.nan, math.nan, math.nan, math.nan, math.nan)
    med = median_ci(d, confidence)
    if np.all(d == 0):
        p = 1.0
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy's note on small samples with ties
            p = float(_st.wilcoxon(d, zero_method="wilcox").pvalue)
    return Paired(n, med.mean, med.lo, med.hi, med.confidence, p)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (family-wise error over several comparisons)."""
    p = np.asarray(p_values, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    order = ok[np.argsort(p[ok], kind="stable")]
    m, running = len(order), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(p[i])))
        out[i] = running
    return out.tolist()


def pair_runs(
    df: pd.DataFrame, group: str, a: str, b: str, metric: str, keys: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """The ``metric`` of groups ``a`` and ``b`` matched on ``keys`` (e.g. dataset and seed).

    Where both sides give one value at every seed of a ``keys[0]`` (deterministic filters, such
    as two Kalman filters), that ``keys[0]`` counts once: repeating one run is not evidence."""
    cols = [*keys, metric]
    left = df[df[group] == a][cols].drop_duplicates(list(keys))
    right = df[df[group] == b][cols].drop_duplicates(list(keys))
    m = left.merge(right, on=list(keys), suffixes=("_a", "_b"))
    m[f"{metric}_a"] = pd.to_numeric(m[f"{metric}_a"], errors="coerce")
    m[f"{metric}_b"] = pd.to_numeric(m[f"{metric}_b"], errors="coerce")
    if len(keys) > 1 and len(m):
        first = keys[0]
        parts = []
        for _, g in m.groupby(first, sort=False):
            const = g[f"{metric}_a"].nunique() <= 1 and g[f"{metric}_b"].nunique() <= 1
            parts.append(g.iloc[:1] if const else g)
        m = pd.concat(parts)
    return m[f"{metric}_a"].to_numpy(), m[f"{metric}_b"].to_numpy()


def compare_groups(
    df: pd.DataFrame,
    group: str,
    metric: str,
    keys: Sequence[str] = ("dataset_id", "seed"),
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Every pair of ``group`` values compared on ``metric`` over runs matched on ``keys``:
    columns ``a``, ``b``, the :class:`Paired` fields and ``p_holm`` (Holm-adjusted over the
    pairs of this metric)."""
    names = [g for g in dict.fromkeys(df[group].tolist()) if not pd.isna(g)]
    rows = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            x, y = pair_runs(df, group, a, b, metric, keys)
            res = paired_comparison(x, y, confidence)
            rows.append({"a": a, "b": b, "metric": metric, **res.__dict__})
    out = pd.DataFrame(rows, columns=["a", "b", "metric", *Paired.__dataclass_fields__.keys()])
    out["p_holm"] = holm(out["p_value"].tolist()) if len(out) else []
    return out


def evidence_words(p: float) -> str:
    """How sure a paired test is, in words (``p`` after adjustment)."""
    if not math.isfinite(p):
        return "no test possible"
    if p < 0.001:
        return "very strong evidence"
    if p < 0.01:
        return "strong evidence"
    if p < 0.05:
        return "evidence"
    return "no significant difference"


def min_p_value(n: int) -> float:
    """The smallest two-sided p-value a Wilcoxon signed-rank test can give over ``n`` pairs
    (every difference of one sign): ``2 / 2^n``; below 6 pairs it is above 0.05."""
    return min(1.0, 2.0 / 2.0**n) if n > 0 else math.nan


def verdict(row: dict[str, Any] | pd.Series, label: str, unit: str = "", digits: int = 3) -> str:
    """One sentence on a :func:`compare_groups` row (lower is better), e.g. ``"pf is better
    than ekf on ATE RMSE (very strong evidence: median difference -0.021 m, Wilcoxon p =
    0.0004, Holm-adjusted, 20 paired runs)."``"""
    a, b, n = row["a"], row["b"], int(row["n"])
    if n < 2:
        return f"{a} and {b}: {n} paired run(s) on {label}, too few to compare."
    med = float(row["median_diff"])
    p = float(row["p_holm"]) if "p_holm" in row else float(row["p_value"])
    u = f" {unit}" if unit else ""
    adj = ", Holm-adjusted" if "p_holm" in row else ""
    detail = f"median difference {med:+.{digits}f}{u}, Wilcoxon p = {p:.2g}{adj}, {n} paired runs"
    words = evidence_words(p)
    if words in ("no significant difference", "no test possible") or med == 0:
        floor = min_p_value(n)
        limit = (
            f"; with {n} pairs no result can reach p < 0.05 (the smallest possible p is "
            f"{floor:.2g})"
            if floor >= 0.05
            else ""
        )
        return f"{a} against {b} on {label}: {words} ({a} − {b}: {detail}{limit})."
    better, worse = (a, b) if med < 0 else (b, a)
    return f"{better} is better than {worse} on {label} ({words}: {a} − {b} {detail})."


def comparison_rows(cmp: pd.DataFrame, label: str, unit: str = "", digits: int = 3) -> list[dict]:
    """:func:`compare_groups` rows as table cells: metric, pair, median difference with its
    interval, pairs, p (Holm-adjusted) and the evidence in words."""
    out = []
    for _, r in cmp.iterrows():
        n = int(r["n"])
        cell = (
            f"{float(r['median_diff']):+.{digits}f} [{float(r['lo']):+.{digits}f}, "
            f"{float(r['hi']):+.{digits}f}] ({float(r['coverage']):.0%})"
            if n >= 2
            else "—"
        )
        out.append(
            {
                "metric": label + (f" [{unit}]" if unit else ""),
                "a − b": f"{r['a']} − {r['b']}",
                "median difference [interval] (coverage)": cell,
                "pairs": n,
                "p (Holm)": f"{float(r['p_holm']):.2g}" if n >= 2 else "—",
                "evidence": evidence_words(float(r["p_holm"])) if n >= 2 else "too few pairs",
            }
        )
    return out


def ranking(
    df: pd.DataFrame,
    group: str,
    metric: str,
    label: str,
    keys: Sequence[str] = ("dataset_id", "seed"),
    alpha: float = 0.05,
) -> tuple[str, pd.DataFrame]:
    """The groups ranked by their median ``metric`` (lower is better) and whether the ranking
    is significant: every adjacent pair differs at level ``alpha`` after Holm's adjustment over
    all pairs. Returns the sentence and the :func:`compare_groups` table."""
    cmp = compare_groups(df, group, metric, keys)
    med = (
        df.assign(_v=pd.to_numeric(df[metric], errors="coerce"))
        .groupby(group, sort=False)["_v"]
        .median()
        .dropna()
        .sort_values(kind="stable")
    )
    order = [str(g) for g in med.index]
    if len(order) < 2:
        return f"Only {len(order)} group has {label}: no ranking.", cmp
    adjacent = []
    for a, b in itertools.pairwise(order):
        hit = cmp[((cmp["a"] == a) & (cmp["b"] == b)) | ((cmp["a"] == b) & (cmp["b"] == a))]
        adjacent.append(float(hit["p_holm"].iloc[0]) if len(hit) else math.nan)
    chain = " < ".join(order)
    significant = all(math.isfinite(p) and p < alpha for p in adjacent)
    ps = ", ".join(
        f"{a} vs {b} p = {p:.2g}"
        for (a, b), p in zip(itertools.pairwise(order), adjacent, strict=True)
    )
    if significant:
        return (
            f"Ranking on {label} (median, lower is better): {chain}; significant (every "
            f"neighbouring pair differs at the {alpha:.0%} level, Holm-adjusted: {ps}).",
            cmp,
        )
    return (
        f"Ranking on {label} (median, lower is better): {chain}; not significant as a whole "
        f"(Holm-adjusted: {ps}; a pair at p >= {alpha:g} may be in either order).",
        cmp,
    )
