"""Outliers and missed detections: the robust likelihood keeps the PF on track when the lidar
reports wrong detections metres away; NaN rows skip the update for every estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from datasets.simulate import SimConfig, simulate_episode
from estimators import Prior, run_filter
from estimators.base import Snapshot, StepOutput
from eval import metrics, wiring
from eval.runner import make_rng
from models import POSE_SPACE, SeedPylonMeasurement
from models.errors import ModelError
from models.frames import lidar_to_global
from models.robust import RobustMeasurement, ball_volume


def test_ball_volume() -> None:
    assert ball_volume(2, 3.0) == pytest.approx(math.pi * 9.0)
    assert ball_volume(1, 2.0) == pytest.approx(4.0)
    assert ball_volume(3, 1.0) == pytest.approx(4.0 / 3.0 * math.pi)


def test_mixture_matches_the_hand_computed_density() -> None:
    base = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.2)
    robust = RobustMeasurement(base=base, kind="mixture", outlier_prob=0.1, outlier_radius=4.0)
    # Facing east at the origin, the pylon straight at lidar (5, 5) is global offset (5, -5).
    row = np.array([[5.0, 5.0]])
    states = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [3.0, 2.0, 0.0]])
    r2 = np.array([0.0, 0.09, 13.0])  # squared residuals (m^2)
    gauss = np.exp(-r2 / (2 * 0.04)) / (2 * math.pi * 0.04)
    expected = np.log(0.9 * gauss + 0.1 / (math.pi * 16.0))
    np.testing.assert_allclose(robust.log_likelihood(row, states), expected, rtol=1e-12)
    # Far away it is the uniform floor log(eps / (pi R^2)); the Gaussian is -163 nats there.
    assert robust.log_likelihood(row, states)[2] == pytest.approx(math.log(0.1 / (16 * math.pi)))
    assert base.log_likelihood(row, states)[2] < -160


def test_student_t_matches_scipy() -> None:
    base = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.2)
    robust = RobustMeasurement(base=base, kind="student_t", dof=3.0)
    row = np.array([[5.0, 5.0]])
    states = np.array([[0.0, 0.0, 0.1], [0.3, -0.2, 0.0], [3.0, 2.0, -0.4]])
    z = base.observed(row[0], states)
    pred = base.predict(states, row[0])
    ref = [
        stats.multivariate_t(loc=pred[i], shape=0.04 * np.eye(2), df=3.0).logpdf(z[i])
        for i in range(3)
    ]
    np.testing.assert_allclose(robust.log_likelihood(row, states), ref, rtol=1e-10)


def test_robust_model_keeps_the_base_geometry() -> None:
    base = SeedPylonMeasurement(landmark=(1.0, 2.0), sigma=0.3)
    robust = RobustMeasurement(base=base)
    state = np.array([0.5, -0.5, 0.3])
    row = np.array([1.0, 2.0])
    assert robust.dim == 2 and robust.angle_indices == ()
    np.testing.assert_array_equal(robust.jacobian(state, row), base.jacobian(state, row))
    np.testing.assert_array_equal(robust.noise_cov(row), base.noise_cov(row))
    np.testing.assert_array_equal(robust.predict(state[None], row), base.predict(state[None], row))
    np.testing.assert_array_equal(
        robust.observed(row, state[None]), lidar_to_global(row[None], np.array([0.3]))
    )
    # Two rows sum their log-likelihoods.
    rows = np.array([[1.0, 2.0], [0.5, 1.5]])
    both = robust.log_likelihood(rows, state[None])
    each = robust.log_likelihood(rows[:1], state[None]) + robust.log_likelihood(
        rows[1:], state[None]
    )
    np.testing.assert_allclose(both, each)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kind": "huber"}, "mixture' or 'student_t"),
        ({"outlier_prob": 0.0}, "outlier_prob"),
        ({"outlier_radius": float("inf")}, "outlier_radius"),
        ({"kind": "student_t", "dof": -1.0}, "dof"),
    ],
)
def test_robust_model_rejects_bad_parameters(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ModelError, match=message):
        RobustMeasurement(base=SeedPylonMeasurement(), **kwargs)  # type: ignore[arg-type]


def test_simulated_outliers_are_wrong_detections_metres_away() -> None:
    clean = simulate_episode(SimConfig(), seed=5)
    dirty = simulate_episode(SimConfig(lidar_outlier=0.1, lidar_outlier_range=(1.0, 5.0)), seed=5)
    a, b = clean.extras["lidar"], dirty.extras["lidar"]
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))  # misses unchanged
    seen = ~np.isnan(a[:, 0])
    shift = np.hypot(*(b[seen] - a[seen]).T)
    wrong = shift > 0
    assert np.all(shift[~wrong] == 0)  # every other reading is bit for bit the same
    assert shift[wrong].min() >= 1.0 and shift[wrong].max() <= 5.0
    frac = wrong.mean()  # Binomial(~980, 0.1): within 4 standard deviations of 0.1
    assert abs(frac - 0.1) < 4 * math.sqrt(0.1 * 0.9 / seen.sum())
    np.testing.assert_array_equal(clean.controls, dirty.controls)


def _ate(likelihood: dict[str, object], outliers: float, seed: int) -> float:
    ep = simulate_episode(SimConfig(lidar_outlier=outliers), seed=seed)
    assert ep.truth is not None
    cfg = {
        # The numpy path: the bounds below were measured on its draws (the compiled path's
        # robust likelihoods equal it fed the same draws: tests/test_compiled_models.py).
        "estimator": {"name": "pf", "compiled": False},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": 500,
        "resample_threshold": None,
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
        "likelihood": dict(likelihood),
    }
    fr = run_filter(
        wiring.build_estimator(cfg, ep),
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=wiring.build_prior({"kind": "known"}, ep),
        rng=make_rng(seed),
        snapshot_every=0,
    )
    return metrics.rmse(metrics.ate(fr.means, ep.truth))


MIXTURE = {"name": "mixture", "outlier_prob": 0.05, "outlier_radius": 10.0}
STUDENT = {"name": "student_t", "dof": 3.0}


def test_robust_likelihood_keeps_the_estimate_on_track_with_10_percent_outliers() -> None:
    # Measured (500 particles, known start, seeds 0-4), ATE RMSE in m:
    #   no outliers, Gaussian            0.195-0.213
    #   10 % outliers 1-5 m, Gaussian    0.306-0.378
    #   10 % outliers, mixture (5 %)     0.199-0.215
    #   10 % outliers, Student-t (3 dof) 0.200-0.227
    seeds = range(3)
    gauss = [_ate({"name": "gaussian"}, 0.1, s) for s in seeds]
    mixture = [_ate(MIXTURE, 0.1, s) for s in seeds]
    student = [_ate(STUDENT, 0.1, s) for s in seeds]
    assert max(mixture) < 0.25, mixture
    assert max(student) < 0.25, student
    assert min(gauss) > 0.28, gauss  # the outliers do hurt the plain Gaussian
    assert np.mean(gauss) - np.mean(mixture) > 0.07


def test_robust_likelihood_costs_nothing_without_outliers() -> None:
    clean = [_ate({"name": "gaussian"}, 0.0, s) for s in range(2)]
    robust = [_ate(MIXTURE, 0.0, s) for s in range(2)]
    assert max(robust) < max(clean) + 0.03, (clean, robust)


class _Recorder:
    """A minimal estimator that records the rows it is given."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    @property
    def state_space(self):  # type: ignore[no-untyped-def]
        return POSE_SPACE

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        self.seen = []

    def step(self, dt: float, control: np.ndarray, measurement: np.ndarray) -> StepOutput:
        self.seen.append(np.array(measurement))
        return StepOutput(mean=np.zeros(3), updated=len(measurement) > 0)

    def snapshot(self) -> Snapshot:
        return Snapshot(mean=np.zeros(3), cov=np.eye(3))


def test_missed_detections_never_reach_any_estimator() -> None:
    # run_filter drops NaN rows before the estimator sees them: the PF, EKF and UKF all get a
    # (0, r) array on a missed step and skip the update the same way.
    rows = [
        np.array([[1.0, 2.0]]),
        np.array([[np.nan, np.nan]]),
        np.empty((0, 2)),
        np.array([[1.0, 2.0], [np.nan, 3.0], [np.inf, 0.0], [4.0, 5.0]]),
    ]
    rec = _Recorder()
    fr = run_filter(
        rec,  # type: ignore[arg-type]
        t=np.arange(4) * 0.1,
        dt=np.array([0.0, 0.1, 0.1, 0.1]),
        controls=np.zeros((4, 3)),
        measurements=rows,
        prior=Prior(kind="known", pose=np.zeros(3)),
        rng=np.random.default_rng(0),
    )
    assert [m.shape for m in rec.seen] == [(1, 2), (0, 2), (0, 2), (2, 2)]
    np.testing.assert_array_equal(rec.seen[3], [[1.0, 2.0], [4.0, 5.0]])
    assert fr.updated.tolist() == [True, False, False, True]


def test_one_outlier_mixture_for_every_model() -> None:
    import math

    from models.range_bearing import RangeBearingMeasurement
    from models.robust import RobustMeasurement, mix_outliers

    # log((1 - eps) p + eps u), hand-computed for p = e^-2, eps = 0.1, u = 1/20.
    got = mix_outliers(np.array([-2.0, np.nan]), 0.1, -math.log(20.0))
    assert got[0] == pytest.approx(math.log(0.9 * math.exp(-2.0) + 0.1 / 20.0))
    assert got[1] == pytest.approx(math.log(0.1 / 20.0))  # NaN: only the outlier term is left
    lm = np.array([[3.0, 4.0]])
    own = RangeBearingMeasurement(landmarks=lm, outlier_prob=0.01)
    # Wrapping a model that already mixes would mix twice: refused in one line.
    with pytest.raises(ModelError, match="already mixes in outliers"):
        RobustMeasurement(base=own, kind="mixture", outlier_prob=0.01)
    # The wrapper around the plain model gives the model's own mixture, with its own support.
    plain = RangeBearingMeasurement(landmarks=lm, outlier_prob=0.0)
    wrapped = RobustMeasurement(base=plain, kind="mixture", outlier_prob=0.01)
    rows = np.array([[0.0, 5.0, np.arctan2(4, 3)], [0.0, 1.0, -0.5]])
    states = np.array([[0.0, 0.0, 0.0], [0.2, -0.1, 0.05]])
    np.testing.assert_allclose(
        wrapped.log_likelihood(rows, states), own.log_likelihood(rows, states), rtol=1e-12
    )
