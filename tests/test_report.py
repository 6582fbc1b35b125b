"""Report building blocks: the CI statistics, the comparison table, rerun commands, figures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from eval import report_figures as rf
from eval.report import comparison_table, dedupe_seeds, format_table, rerun_command
from eval.stats import bootstrap_ci, ci_table, format_ci, mean_ci
from eval.sweep import count_jobs


def test_mean_ci_hand_computed() -> None:
    # x = 1, 2, 3, 4: mean 2.5, s = sqrt(5/3) = 1.2909944, t(0.975, 3) = 3.1824463;
    # half-width = 3.1824463 * 1.2909944 / 2 = 2.0542603.
    ci = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert ci.n == 4
    assert ci.mean == pytest.approx(2.5)
    assert ci.half_width == pytest.approx(2.0542603, abs=1e-6)
    assert (ci.lo, ci.hi) == pytest.approx((0.4457397, 4.5542603), abs=1e-6)


def test_mean_ci_missing_values_and_single_seed() -> None:
    ci = mean_ci([2.0, None, float("nan"), 4.0])
    assert ci.n == 2 and ci.mean == pytest.approx(3.0)
    # n = 2: t(0.975, 1) = 12.7062047, s = sqrt(2), half = 12.7062047 * sqrt(2) / sqrt(2)
    assert ci.half_width == pytest.approx(12.7062047, abs=1e-6)
    one = mean_ci([0.7])
    assert one.n == 1 and one.mean == 0.7 and math.isnan(one.lo) and math.isnan(one.hi)
    none = mean_ci([None])
    assert none.n == 0 and math.isnan(none.mean)
    assert format_ci(0.7, math.nan, math.nan) == "0.700 (n=1)"
    assert format_ci(math.nan, math.nan, math.nan) == "—"
    assert format_ci(0.1234, 0.1, 0.15) == "0.123 [0.100, 0.150]"
    with pytest.raises(ValueError):
        mean_ci([1.0, 2.0], confidence=1.0)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=30),
    st.sampled_from([0.8, 0.9, 0.95, 0.99]),
)
def test_mean_ci_matches_scipy_interval(xs: list[float], conf: float) -> None:
    ci = mean_ci(xs, conf)
    x = np.asarray(xs)
    sem = stats.sem(x)
    if sem == 0:
        assert ci.lo == pytest.approx(ci.mean) and ci.hi == pytest.approx(ci.mean)
        return
    lo, hi = stats.t.interval(conf, len(x) - 1, loc=x.mean(), scale=sem)
    assert (ci.lo, ci.hi) == pytest.approx((lo, hi), rel=1e-9, abs=1e-9)


def test_ci_table_groups_and_values() -> None:
    df = pd.DataFrame(
        {
            "start": ["known"] * 4 + ["unknown"] * 2,
            "particles": [10, 10, 10, 10, 10, 10],
            "path_rmse": [1.0, 2.0, 3.0, 4.0, 5.0, None],
            "mean_log_likelihood": [1.0, 2.0, 3.0, 4.0, 5.0, None],
        }
    )
    t = ci_table(df, ["start", "particles"], ["path_rmse", "mean_log_likelihood"])
    assert list(t["start"]) == ["known", "unknown"]
    assert list(t["runs"]) == [4, 2]
    known = t.iloc[0]
    assert known["path_rmse_mean"] == pytest.approx(2.5)
    # an RMSE (nonnegative, skewed) gets the bootstrap; an unbounded metric Student t
    boot = bootstrap_ci([1.0, 2.0, 3.0, 4.0])
    assert known["path_rmse_method"] == "bootstrap"
    assert (known["path_rmse_lo"], known["path_rmse_hi"]) == pytest.approx((boot.lo, boot.hi))
    assert known["mean_log_likelihood_method"] == "t"
    assert known["mean_log_likelihood_hi"] - 2.5 == pytest.approx(2.0542603, abs=1e-6)
    unknown = t.iloc[1]
    assert unknown["path_rmse_n"] == 1 and unknown["path_rmse_mean"] == 5.0
    assert math.isnan(unknown["path_rmse_lo"])


def test_comparison_table_other_column_and_kf_dedupe() -> None:
    base = {
        "dataset_id": "d",
        "dataset": "sim",
        "resampler": "multinomial",
        "extractor": "max_weight",
        "models": "seed / seed",
        "start": "known",
        "ate_rmse": None,
        "nees_in_bounds": 0.5,
        "runtime_s": 0.1,
    }
    rows = []
    # PF at two resample thresholds (a key the table's columns do not describe), 2 seeds each
    for thr, vals in ((None, (0.2, 0.4)), (0.5, (0.3, 0.5))):
        for seed, v in enumerate(vals):
            rows.append(
                {
                    **base,
                    "estimator": "pf",
                    "particles": 100,
                    "seed": seed,
                    "path_rmse": v,
                    "variant": f"pf{thr}",
                    "config.resample_threshold": thr,
                    "config.particles": 100,
                }
            )
    # EKF swept over particles=10,100 (which it ignores): the same run twice per seed
    for p in (10, 100):
        for seed in (0, 1):
            rows.append(
                {
                    **base,
                    "estimator": "ekf",
                    "resampler": None,
                    "extractor": None,
                    "particles": None,
                    "seed": seed,
                    "path_rmse": 0.25 + 0.1 * seed,
                    "variant": "ekf",
                    "config.resample_threshold": None,
                    "config.particles": p,
                }
            )
    df = pd.DataFrame(rows)
    df["particles"] = df["particles"].astype("Int64")
    kept, dupes = dedupe_seeds(df)
    assert dupes == 2 and len(kept) == 6
    table = comparison_table(kept)
    assert list(table["estimator"]) == ["ekf", "pf", "pf"]
    assert list(table["runs"]) == [2, 2, 2]
    assert table.iloc[0]["other"] == ""  # the ignored particles are not a difference
    assert table.iloc[1]["other"] == "" and table.iloc[2]["other"] == "resample_threshold=0.5"
    assert table.iloc[1]["path_rmse_mean"] == pytest.approx(0.3)
    assert table.iloc[2]["path_rmse_mean"] == pytest.approx(0.4)
    shown = format_table(table)
    assert "other settings" in shown.columns
    assert shown.iloc[0]["particles"] == "—" and shown.iloc[0]["ATE RMSE [m]"] == "—"
    # EKF 0.25, 0.35: Student t would give 0.300 [-0.335, 0.935], below the RMSE's range;
    # two seeds are too few for a bootstrap, so no interval is shown
    assert shown.iloc[0]["path RMSE [m]"] == "0.300 (n=2)"


def test_rerun_command_single_and_seed_sweep() -> None:
    assert rerun_command([["particles=10", "start=known", "seed=3"]]) == (
        "python -m eval particles=10 start=known seed=3"
    )
    runs = [["particles=10", f"seed={s}", "dataset.path=/a b/x.csv"] for s in (2, 0, 1, 3)]
    assert rerun_command(runs) == (
        "python -m eval -m particles=10 'seed=range(4)' 'dataset.path=/a b/x.csv'"
    )
    assert rerun_command([["seed=1"], ["seed=5"]]) == "python -m eval -m seed=1,5"
    assert rerun_command([["seed=1"], None]) is None


def test_count_jobs() -> None:
    assert count_jobs(["particles=10,20,50", "seed=range(10)", "start=known,unknown"]) == 60
    assert count_jobs(["estimator=pf"]) == 1
    assert count_jobs(["particles=[1"]) is None


def test_band_over_runs_is_the_t_interval_clipped_to_the_runs_range() -> None:
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([3.0, 2.0, 5.0, 9.0])  # longer: truncated to the shortest
    c = np.array([1.5, 2.5, 3.5])
    mean, lo, hi = rf.band_over_runs([a, b, c])
    assert mean.shape == (3,)
    for k in range(3):
        vals = [a[k], b[k], c[k]]
        ci = mean_ci(vals)
        assert mean[k] == pytest.approx(ci.mean)
        assert lo[k] == pytest.approx(max(ci.lo, min(vals)))
        assert hi[k] == pytest.approx(min(ci.hi, max(vals)))


@settings(max_examples=50, deadline=None)
@given(
    runs=st.lists(st.lists(st.floats(1e-4, 1e3), min_size=4, max_size=4), min_size=2, max_size=6)
)
def test_band_over_runs_never_leaves_the_data_range(runs: list[list[float]]) -> None:
    _mean, lo, hi = rf.band_over_runs([np.array(r) for r in runs])
    y = np.array(runs)
    assert np.all(lo >= y.min(axis=0) - 1e-12) and np.all(hi <= y.max(axis=0) + 1e-12)
    assert np.all(lo > 0)  # a log axis can show every band


def test_identical_seeds_show_one_value_not_a_zero_width_interval() -> None:
    rows = [
        {
            "dataset_id": "d",
            "estimator": "ekf",
            "resampler": None,
            "extractor": None,
            "models": "seed / seed",
            "particles": None,
            "start": "known",
            "seed": s,
            "path_rmse": 0.036,
            "ate_rmse": 0.096,
            "nees_in_bounds": 0.39,
            "runtime_s": 1.0 + 0.1 * s,
            "variant": "ekf",
        }
        for s in range(3)
    ]
    df = pd.DataFrame(rows)
    df["particles"] = df["particles"].astype("Int64")
    shown = format_table(comparison_table(df)).iloc[0]
    assert shown["path RMSE [m]"] == "0.036 (all 3 seeds equal)"
    assert shown["NEES in 95% bounds"] == "0.39 (all 3 seeds equal)"
    # timings do vary: they keep their interval (a bootstrap: times are nonnegative, skewed)
    boot = bootstrap_ci([1.0, 1.1, 1.2])
    assert shown["filter time [s]"] == f"1.100 [{boot.lo:.3f}, {boot.hi:.3f}]"
    assert 1.0 <= boot.lo < 1.1 < boot.hi <= 1.2


def test_running_rmse_skips_missing_errors_and_primary_metric() -> None:
    from eval.metrics import running_rmse
    from eval.report import primary_metric

    r = running_rmse(np.array([np.nan, 3.0, np.nan, 4.0]))
    assert np.isnan(r[0])
    # eq. (6) over the finite errors so far: 3, 3, sqrt((9 + 16) / 2)
    assert r[1:] == pytest.approx([3.0, 3.0, math.sqrt(12.5)])
    no_path = pd.DataFrame({"path_rmse": [None, None], "ate_rmse": [0.2, 0.3]})
    assert primary_metric(no_path) == ("ate_rmse", "ate_error", "ATE RMSE")
    both = pd.DataFrame({"path_rmse": [0.1], "ate_rmse": [0.2]})
    assert primary_metric(both) == ("path_rmse", "path_error", "path RMSE")
    assert primary_metric(pd.DataFrame({"path_rmse": [None], "ate_rmse": [None]})) is None
