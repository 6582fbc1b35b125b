"""EKF/UKF covariance health: a covariance that loses positive definiteness is repaired
(symmetrised, eigenvalues floored) and flagged; one that is no longer finite is reported as a
FilterDivergence; NaN is never propagated."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datasets.simulate import SimConfig, simulate_episode
from datasets.types import Episode
from estimators import Prior, run_filter
from estimators.covariance import REL_FLOOR, is_positive_definite, repair_covariance
from estimators.ekf import EKF
from estimators.gaussian import FilterDivergence
from estimators.ukf import UKF
from eval import metrics, wiring
from eval.runner import make_rng
from models import SeedMotion, SeedPylonMeasurement


def test_indefinite_matrix_is_clipped_to_the_nearest_psd() -> None:
    # [[1, 2], [2, 1]] has eigenvalues 3 and -1 (eigenvectors (1, 1) and (1, -1) / sqrt 2):
    # clipping -1 to the floor gives 3/2 [[1, 1], [1, 1]] (+ floor/2 [[1, -1], [-1, 1]]).
    fix = repair_covariance(np.array([[1.0, 2.0], [2.0, 1.0]]))
    assert fix.repaired and fix.min_eigenvalue == pytest.approx(-1.0)
    floor = REL_FLOOR * 3.0
    expected = 1.5 * np.ones((2, 2)) + floor / 2 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    np.testing.assert_allclose(fix.cov, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.eigvalsh(fix.cov), [floor, 3.0], rtol=1e-12, atol=1e-14)
    assert is_positive_definite(fix.cov)


def test_positive_definite_matrix_is_only_symmetrised() -> None:
    p = np.array([[2.0, 0.1], [0.3, 1.0]])  # asymmetric by "round-off"
    fix = repair_covariance(p)
    assert not fix.repaired
    np.testing.assert_array_equal(fix.cov, [[2.0, 0.2], [0.2, 1.0]])


def test_singular_covariance_gets_the_floor() -> None:
    fix = repair_covariance(np.diag([4.0, 0.0, 1.0]))
    assert fix.repaired and fix.min_eigenvalue == 0.0
    np.testing.assert_allclose(np.diag(fix.cov), [4.0, 4.0 * REL_FLOOR, 1.0])
    assert is_positive_definite(fix.cov)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_covariance_is_reported_not_repaired(bad: float) -> None:
    p = np.eye(3)
    p[1, 2] = bad
    with pytest.raises(FilterDivergence, match="ekf update: the covariance is no longer finite"):
        repair_covariance(p, what="ekf update")
    with pytest.raises(ValueError, match="square"):
        repair_covariance(np.ones((2, 3)))


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False), min_size=9, max_size=9)
)
def test_repair_gives_a_positive_definite_matrix_closest_among_shifts(values: list[float]) -> None:
    a = np.array(values).reshape(3, 3)
    sym = 0.5 * (a + a.T)
    fix = repair_covariance(a)
    assert np.all(np.isfinite(fix.cov))
    np.testing.assert_allclose(fix.cov, fix.cov.T, rtol=0, atol=0)
    assert is_positive_definite(fix.cov)  # a Cholesky factor exists
    scale = max(float(np.max(np.abs(np.linalg.eigvalsh(sym)))), 1e-18)
    if not fix.repaired:
        np.testing.assert_array_equal(fix.cov, sym)
    else:
        w = np.linalg.eigvalsh(fix.cov)
        assert w.min() >= 0.5 * REL_FLOOR * scale
        # Never farther from the input than the shift sym + (|lambda_min| + floor) I, another
        # PSD candidate (the clipped eigen-decomposition is the Frobenius-nearest PSD matrix).
        lam = float(np.linalg.eigvalsh(sym)[0])
        shift = sym + (abs(lam) + REL_FLOOR * scale) * np.eye(3)
        assert np.linalg.norm(fix.cov - sym) <= np.linalg.norm(shift - sym) * (1 + 1e-9) + 1e-12


def _run(est: object, ep: Episode, prior: Prior) -> object:
    return run_filter(
        est,  # type: ignore[arg-type]
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=prior,
        rng=make_rng(0),
        snapshot_every=0,
    )


@pytest.fixture(scope="module")
def episode() -> Episode:
    return simulate_episode(SimConfig(n_steps=300), seed=1)


def test_ukf_with_a_singular_process_noise_is_repaired_not_diverged(episode: Episode) -> None:
    # sigma_yaw = 0: the seed motion's yaw row of F and Q are zero, so the predicted yaw variance
    # is exactly 0 and filterpy's sigma points have no Cholesky factor. Before the repair this
    # run stopped with "ukf predict: the covariance is not positive definite".
    speed = episode.scenario.path_length / (episode.n_steps * episode.nominal_dt)
    motion = SeedMotion(mean_speed=speed, sigma_yaw=0.0)
    meas = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.1)
    prior = wiring.build_prior({"kind": "known"}, episode)
    ukf = _run(UKF(motion=motion, measurement=meas), episode, prior)
    ekf = _run(EKF(motion=motion, measurement=meas), episode, prior)
    for fr in (ukf, ekf):
        assert np.all(np.isfinite(fr.means)) and np.all(np.isfinite(fr.covs))  # type: ignore[attr-defined]
        assert fr.recovered.all()  # type: ignore[attr-defined]  # every step had a zero variance
        assert all(is_positive_definite(c) for c in fr.covs)  # type: ignore[attr-defined]
    assert episode.truth is not None
    ate = metrics.rmse(metrics.ate(ukf.means, episode.truth))  # type: ignore[attr-defined]
    assert ate < 0.2
    # The seed model is linear in x, y: the two filters agree closely.
    np.testing.assert_allclose(ukf.means[:, :2], ekf.means[:, :2], atol=0.02)  # type: ignore[attr-defined]


def test_healthy_filters_are_not_flagged(episode: Episode) -> None:
    speed = episode.scenario.path_length / (episode.n_steps * episode.nominal_dt)
    motion = SeedMotion(mean_speed=speed, sigma_yaw=0.024)
    meas = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.1)
    prior = wiring.build_prior({"kind": "known"}, episode)
    for cls in (EKF, UKF):
        fr = _run(cls(motion=motion, measurement=meas), episode, prior)
        assert not fr.recovered.any()  # type: ignore[attr-defined]


class _BrokenNoise(SeedPylonMeasurement):
    """A model whose noise covariance turns NaN mid-run (a numerical accident)."""

    calls: int = 0

    def noise_cov(self, row: np.ndarray) -> np.ndarray:
        object.__setattr__(self, "calls", self.calls + 1)
        return np.full((2, 2), np.nan) if self.calls > 20 else np.eye(2) * 0.01


@pytest.mark.parametrize("cls", [EKF, UKF])
def test_nan_is_reported_never_propagated(episode: Episode, cls: type) -> None:
    speed = episode.scenario.path_length / (episode.n_steps * episode.nominal_dt)
    est = cls(motion=SeedMotion(mean_speed=speed), measurement=_BrokenNoise())
    # EKF: caught before filterpy inverts a NaN S; UKF: the updated covariance is NaN.
    with pytest.raises(FilterDivergence, match=r"non-finite z or R|no longer finite") as info:
        _run(est, episode, wiring.build_prior({"kind": "known"}, episode))
    assert "\n" not in str(info.value) and info.value.exit_code == 2
