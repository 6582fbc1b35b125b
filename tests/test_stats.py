"""Intervals that respect each metric's range, and paired comparisons between estimators."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from eval import stats as es

finite = st.floats(0.0, 1e3, allow_nan=False, allow_infinity=False)
fractions = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(xs=st.lists(finite, min_size=1, max_size=12), conf=st.floats(0.5, 0.99))
def test_bootstrap_interval_of_a_nonnegative_metric_never_leaves_its_range(
    xs: list[float], conf: float
) -> None:
    ci = es.metric_interval("ate_rmse", xs, confidence=conf)
    assert ci.lo >= 0 or math.isnan(ci.lo)
    if math.isfinite(ci.lo):
        assert min(xs) - 1e-9 <= ci.lo <= ci.mean + 1e-9 <= ci.hi + 2e-9
        assert ci.hi <= max(xs) + 1e-9


@settings(max_examples=80, deadline=None)
@given(
    ps=st.lists(fractions, min_size=1, max_size=10),
    steps=st.integers(1, 5000),
    conf=st.floats(0.5, 0.999),
)
def test_fraction_interval_stays_in_zero_one(ps: list[float], steps: int, conf: float) -> None:
    ci = es.metric_interval("nees_in_bounds", ps, [steps] * len(ps), conf)
    assert 0.0 <= ci.lo <= ci.mean <= ci.hi <= 1.0


@settings(max_examples=60, deadline=None)
@given(p=fractions, n=st.floats(0.01, 1e6), conf=st.floats(0.01, 0.9999))
def test_wilson_bounds_lie_in_zero_one_around_p(p: float, n: float, conf: float) -> None:
    lo, hi = es.wilson_interval(p, n, conf)
    assert 0.0 <= lo <= p + 1e-12 and p - 1e-12 <= hi <= 1.0


def test_wilson_hand_computed() -> None:
    # p = 0.5 over 10 trials, z = 1.959964: (0.5 + z²/20 ± z sqrt(0.025 + z²/400)) / (1 + z²/10)
    lo, hi = es.wilson_interval(0.5, 10)
    assert (lo, hi) == pytest.approx((0.236593, 0.763407), abs=1e-6)
    # p = 0: the Wald interval collapses to [0, 0]; Wilson gives [0, z²/(n + z²)]
    lo, hi = es.wilson_interval(0.0, 20)
    assert lo == 0.0 and hi == pytest.approx(1.959964**2 / (20 + 1.959964**2), rel=1e-6)


def test_the_fraction_that_came_out_below_zero_with_a_t_interval() -> None:
    # 0.02 [-0.04, 0.08] with Student t over three seeds
    vals = [0.0, 0.0, 0.06]
    t = es.mean_ci(vals)
    assert t.lo < 0  # the old interval
    ci = es.metric_interval("nees_in_bounds", vals, [500, 500, 500])
    assert ci.method == "wilson" and 0.0 <= ci.lo < 0.02 < ci.hi <= 1.0
    # Kish's effective trials: p(1-p) / (s²/3) with s² the seeds' variance
    n_eff = 0.02 * 0.98 / (np.var(vals, ddof=1) / 3)
    assert (ci.lo, ci.hi) == pytest.approx(es.wilson_interval(0.02, n_eff))


def test_fraction_of_one_run_uses_its_steps_and_agreeing_runs_their_total() -> None:
    one = es.fraction_ci([0.9], [100])
    assert (one.lo, one.hi) == pytest.approx(es.wilson_interval(0.9, 100))
    same = es.fraction_ci([0.9, 0.9], [100, 300])
    assert (same.lo, same.hi) == pytest.approx(es.wilson_interval(0.9, 400))
    assert math.isnan(es.fraction_ci([0.9]).lo)  # no counts, one run: no interval


def test_bootstrap_matches_scipy_and_is_reproducible() -> None:
    x = [0.11, 0.13, 0.12, 0.45, 0.14, 0.12]
    ci = es.bootstrap_ci(x)
    ref = stats.bootstrap(
        (np.array(x),), np.mean, n_resamples=es.N_RESAMPLES, rng=np.random.default_rng(20240)
    ).confidence_interval
    assert (ci.lo, ci.hi) == pytest.approx((ref.low, ref.high))
    assert es.bootstrap_ci(x) == ci
    assert ci.method == "bootstrap"


def test_bootstrap_of_equal_values_and_of_too_few() -> None:
    eq = es.bootstrap_ci([0.2, 0.2, 0.2])
    assert eq.method == "equal" and eq.lo == eq.hi == pytest.approx(0.2)
    two = es.bootstrap_ci([0.1, 0.3])
    assert two.method == "none" and math.isnan(two.lo) and two.mean == pytest.approx(0.2)


def test_metric_specs_by_name() -> None:
    assert es.metric_spec("nees_in_bounds").kind == es.FRACTION
    assert es.metric_spec("rpe_dist_trans_rmse").kind == es.NONNEGATIVE
    assert es.metric_spec("runtime_s").kind == es.NONNEGATIVE
    assert es.metric_spec("mean_log_likelihood").kind == es.REAL


def test_median_interval_order_statistics_hand_computed() -> None:
    # n = 10: P(B <= 1) = 11/1024, so k = 2 gives coverage 1 - 22/1024 = 0.978515625;
    # k = 3 gives 1 - 112/1024 < 0.95
    ci = es.median_ci(range(10))
    assert (ci.lo, ci.hi) == (1.0, 8.0)
    assert ci.confidence == pytest.approx(1 - 22 / 1024)
    small = es.median_ci([3.0, 1.0, 2.0])  # too few for 95 %: [min, max] at coverage 0.75
    assert (small.lo, small.hi) == (1.0, 3.0) and small.confidence == pytest.approx(0.75)


def test_paired_comparison_matches_scipy_wilcoxon() -> None:
    rng = np.random.default_rng(1)
    a = rng.gamma(2.0, 0.1, 15)
    b = a + rng.normal(0.03, 0.02, 15)
    res = es.paired_comparison(a, b)
    assert res.n == 15
    assert res.p_value == pytest.approx(stats.wilcoxon(a - b).pvalue)
    assert res.median_diff == pytest.approx(np.median(a - b))
    assert res.lo <= res.median_diff <= res.hi < 0
    zero = es.paired_comparison([1.0, 2.0], [1.0, 2.0])
    assert zero.p_value == 1.0 and zero.median_diff == 0.0


def test_holm_adjustment_hand_computed() -> None:
    assert es.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    out = es.holm([0.5, float("nan")])
    assert out[0] == 0.5 and math.isnan(out[1])


def test_compare_groups_pairs_by_dataset_and_seed_and_says_who_wins() -> None:
    rows = []
    for ds in ("d1", "d2"):
        for seed in range(8):
            rows.append(
                {"estimator": "pf", "dataset_id": ds, "seed": seed, "ate": 0.10 + 0.01 * seed}
            )
            rows.append({"estimator": "ekf", "dataset_id": ds, "seed": seed, "ate": 0.30})
    df = pd.DataFrame(rows)
    table = es.compare_groups(df, "estimator", "ate")
    row = table.iloc[0]
    assert (row["a"], row["b"], row["n"]) == ("pf", "ekf", 16)
    assert row["median_diff"] == pytest.approx(np.median(0.10 + 0.01 * np.arange(8) - 0.30))
    text = es.verdict(row, "ATE RMSE", "m")
    assert text.startswith("pf is better than ekf on ATE RMSE (very strong evidence")


def test_deterministic_filters_count_each_dataset_once() -> None:
    rows = []
    for ds, (x, y) in {"d1": (0.2, 0.3), "d2": (0.25, 0.2)}.items():
        for seed in range(5):
            rows.append({"estimator": "ekf", "dataset_id": ds, "seed": seed, "ate": x})
            rows.append({"estimator": "ukf", "dataset_id": ds, "seed": seed, "ate": y})
    table = es.compare_groups(pd.DataFrame(rows), "estimator", "ate")
    assert int(table.iloc[0]["n"]) == 2  # two datasets, not ten repeated runs
    assert "no significant difference" in es.verdict(table.iloc[0], "ATE RMSE")
