"""The unicycle odometry and range-bearing models: hand values, Jacobians, noise, robustness."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators import gaussian
from models.base import GaussianMeasurementModel
from models.errors import ModelError
from models.odometry import UnicycleOdometry, integrate_segments
from models.range_bearing import RangeBearingMeasurement

LANDMARKS = ((3.0, 4.0), (-1.0, 2.0))


def quiet() -> UnicycleOdometry:
    return UnicycleOdometry(sigma_v=0.0, sigma_w=0.0, alpha_v=0.0, alpha_w=0.0, alpha_vw=0.0)


def test_straight_line_hand_value() -> None:
    m = quiet()
    seg = np.array([[1.0, 0.5, 0.0], [2.0, 0.25, 0.0]])
    out = m.mean(np.array([[1.0, 2.0, np.pi / 2]]), seg, 3.0)
    # 0.5 m + 0.5 m north.
    np.testing.assert_allclose(out, [[1.0, 3.0, np.pi / 2]], atol=1e-12)


def test_constant_turn_is_the_exact_arc() -> None:
    v, w, t = 0.08, 0.4, 2.5
    delta, _ = integrate_segments(np.array([[t, v, w]]))
    exact = [v / w * np.sin(w * t), v / w * (1 - np.cos(w * t)), w * t]
    np.testing.assert_allclose(delta, exact, atol=1e-14)
    # On the spot: a pure rotation.
    delta, _ = integrate_segments(np.array([[1.0, 0.0, -0.3]]))
    np.testing.assert_allclose(delta, [0.0, 0.0, -0.3], atol=1e-15)


def test_relative_motion_does_not_depend_on_the_odometry_rate() -> None:
    m = UnicycleOdometry()

    def cut(n: int) -> np.ndarray:
        return np.array([[0.6 / n, 0.07, 0.2]] * n + [[0.4 / n, 0.03, -0.5]] * n)

    d1, c1, _ = m.relative_motion(cut(1))
    d10, c10, _ = m.relative_motion(cut(10))
    d100, c100, _ = m.relative_motion(cut(100))
    # The mean is exact whatever the cut.
    np.testing.assert_allclose(d1, d100, atol=1e-12)
    np.testing.assert_allclose(d10, d100, atol=1e-12)
    # The noise is additive over time: at odometry-like segments (10 vs 100 per second) the
    # covariance agrees to 1 %; two 0.5 s segments with 0.1-0.2 rad turns are still within
    # 1 % of the largest entry (the linearisation is second order in the turn per segment).
    np.testing.assert_allclose(c10, c100, rtol=0.01, atol=1e-9)
    np.testing.assert_allclose(c1, c100, atol=0.01 * np.abs(c100).max())


def test_scalar_loop_matches_the_vectorised_reference() -> None:
    rng = np.random.default_rng(3)
    m = UnicycleOdometry(sigma_v=0.02, sigma_w=0.03, alpha_v=0.1, alpha_w=0.2, alpha_vw=0.05)
    seg = np.column_stack(
        [rng.uniform(0, 0.05, 30), rng.uniform(0, 0.09, 30), rng.normal(0, 0.4, 30)]
    )
    delta, cov, chol = m.relative_motion(seg)
    dt, v, w = seg.T
    var_d = 0.02**2 * dt + 0.1**2 * np.abs(v * dt)
    var_w = 0.03**2 * dt + 0.2**2 * np.abs(w * dt) + 0.05**2 * np.abs(v * dt)
    d_ref, c_ref = integrate_segments(seg, var_d, var_w)
    np.testing.assert_allclose(delta, d_ref, atol=1e-14)
    np.testing.assert_allclose(cov, c_ref, atol=1e-15)
    np.testing.assert_allclose(chol @ chol.T, cov, atol=1e-15)


def test_covariance_matches_monte_carlo_over_segments() -> None:
    """Sigma (linearised) against perturbing every segment and integrating exactly."""
    rng = np.random.default_rng(0)
    m = UnicycleOdometry(sigma_v=0.0, sigma_w=0.0, alpha_v=0.1, alpha_w=0.1, alpha_vw=0.1)
    seg = np.array([[0.5, 0.08, 0.3]] * 6)
    _, cov, _ = m.relative_motion(seg)
    dd = np.abs(seg[:, 1] * seg[:, 0])
    var_d = 0.01 * dd
    var_w = 0.01 * np.abs(seg[:, 2] * seg[:, 0]) + 0.01 * dd
    samples = []
    for _ in range(4000):
        s = seg.copy()
        s[:, 1] += rng.standard_normal(6) * np.sqrt(var_d) / s[:, 0]
        s[:, 2] += rng.standard_normal(6) * np.sqrt(var_w) / s[:, 0]
        samples.append(integrate_segments(s)[0])
    emp = np.cov(np.array(samples).T)
    np.testing.assert_allclose(emp, cov, rtol=0.15, atol=2e-6)


def test_pf_samples_have_the_model_moments(rng: np.random.Generator) -> None:
    m = UnicycleOdometry(sigma_v=0.05, sigma_w=0.05)
    seg = np.array([[1.0, 0.08, 0.2], [1.0, 0.08, -0.1]])
    x0 = np.array([1.0, -2.0, 0.7])
    out = m.sample(np.tile(x0, (40000, 1)), seg, 2.0, rng)
    mean = m.mean(x0[None], seg, 2.0)[0]
    np.testing.assert_allclose(out.mean(axis=0), mean, atol=3e-3)
    # Sample-covariance standard error here is ~3e-5: 4 of them.
    np.testing.assert_allclose(np.cov(out.T), m.noise_cov(x0, seg, 2.0), rtol=0.05, atol=1.2e-4)


def test_motion_jacobian_matches_finite_differences() -> None:
    m = UnicycleOdometry()
    seg = np.array([[0.7, 0.08, 0.3], [0.5, 0.05, -0.4]])
    x = np.array([0.5, 1.5, 2.9])
    jac = m.jacobian(x, seg, 1.2)
    eps = 1e-6
    num = np.zeros((3, 3))
    for i in range(3):
        dx = np.zeros(3)
        dx[i] = eps
        hi = m.mean((x + dx)[None], seg, 1.2)[0]
        lo = m.mean((x - dx)[None], seg, 1.2)[0]
        num[:, i] = (hi - lo) / (2 * eps)
    np.testing.assert_allclose(jac, num, atol=1e-7)


def test_empty_control_stays_put_and_bad_controls_fail() -> None:
    m = UnicycleOdometry()
    x = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(m.mean(x, np.empty((0, 3)), 0.0), x)
    with pytest.raises(ModelError, match=r"\(K, 3\)"):
        m.mean(x, np.zeros((2, 2)), 0.0)
    with pytest.raises(ModelError, match="negative dt"):
        m.mean(x, np.array([[-1.0, 0.1, 0.0]]), 0.0)
    with pytest.raises(ModelError, match="sigma_v"):
        UnicycleOdometry(sigma_v=-1.0)


def test_range_bearing_hand_values_and_wrapping() -> None:
    m = RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.0)
    states = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, np.pi], [-1.0, 0.0, -3.0]])
    # Landmark 0 at (3, 4): range 5, bearing atan2(4, 3); from (3, 0) facing west: 4 m, -pi/2.
    np.testing.assert_allclose(
        m.predict(states[:2], np.array([0.0, 0, 0])),
        [[5.0, np.arctan2(4, 3)], [4.0, -np.pi / 2]],
        atol=1e-12,
    )
    # Landmark 1 straight north of (-1, 0) facing -3 rad: bearing pi/2 + 3 wraps to < pi.
    b = m.predict(states[2:], np.array([1.0, 0, 0]))[0, 1]
    assert b == pytest.approx(np.pi / 2 + 3.0 - 2 * np.pi)
    r = m.residual(np.array([1.0, 3.1]), np.array([1.0, -3.1]))
    assert r[1] == pytest.approx(6.2 - 2 * np.pi)
    with pytest.raises(ModelError, match="landmark index"):
        m.predict(states, np.array([2.0, 1.0, 0.0]))


def test_range_bearing_jacobian_matches_finite_differences() -> None:
    m = RangeBearingMeasurement(landmarks=LANDMARKS)
    x = np.array([0.4, -0.7, 0.3])
    row = np.array([0.0, 5.0, 0.1])
    jac = m.jacobian(x, row)
    eps = 1e-6
    num = np.zeros((2, 3))
    for i in range(3):
        dx = np.zeros(3)
        dx[i] = eps
        diff = m.residual(m.predict((x + dx)[None], row)[0], m.predict((x - dx)[None], row)[0])
        num[:, i] = diff / (2 * eps)
    np.testing.assert_allclose(jac, num, atol=1e-7)


class _Generic(GaussianMeasurementModel):
    """The project's generic Gaussian likelihood over the same row-wise methods."""

    def __init__(self, m: RangeBearingMeasurement) -> None:
        self.m = m
        self.dim = 2
        self.angle_indices = (1,)

    def observed(self, row, states):  # type: ignore[no-untyped-def]
        return self.m.observed(row, states)

    def predict(self, states, row):  # type: ignore[no-untyped-def]
        return self.m.predict(states, row)

    def noise_cov(self, row):  # type: ignore[no-untyped-def]
        return self.m.noise_cov(row)


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(-5, 5),
    y=st.floats(-5, 5),
    yaw=st.floats(-3.1, 3.1),
    rng_seed=st.integers(0, 1000),
)
def test_vectorised_likelihood_matches_generic_gaussian(
    x: float, y: float, yaw: float, rng_seed: int
) -> None:
    m = RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.0)
    rng = np.random.default_rng(rng_seed)
    states = np.array([[x, y, yaw]]) + rng.normal(0, 0.5, (4, 3))
    rows = np.array([[0.0, 4.0, 0.2], [1.0, 2.5, -3.0], [0.0, 4.1, 3.1]])
    np.testing.assert_allclose(
        m.log_likelihood(rows, states), _Generic(m).log_likelihood(rows, states), rtol=1e-10
    )


def test_robust_likelihood_caps_an_outlier() -> None:
    plain = RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.0)
    robust = RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.01)
    truth = np.array([[0.0, 0.0, 0.0]])
    good = np.array([[0.0, 5.0, np.arctan2(4, 3)]])
    bad = np.array([[0.0, 1.0, -0.5]])  # 4 m short: a misread
    # Near a correct row: (1 - eps) times the Gaussian plus eps times the outlier density.
    u = 1.0 / (10.0 * 2 * np.pi)
    expected = np.log(0.99 * np.exp(plain.log_likelihood(good, truth)[0]) + 0.01 * u)
    assert robust.log_likelihood(good, truth)[0] == pytest.approx(expected, abs=1e-12)
    # An outlier costs at most log(eps / (max_range * 2 pi)) with the robust model.
    floor = np.log(0.01 / (10.0 * 2 * np.pi))
    assert robust.log_likelihood(bad, truth)[0] == pytest.approx(floor, abs=1e-6)
    assert plain.log_likelihood(bad, truth)[0] < floor - 300


def test_gate_rejects_the_outlier_for_kalman_filters() -> None:
    m = RangeBearingMeasurement(landmarks=LANDMARKS)
    rows = np.array([[0.0, 5.02, np.arctan2(4, 3) + 0.01], [0.0, 1.0, -0.5]])
    p = np.diag([0.01, 0.01, 0.001])
    kept = [row for row in rows if gaussian.within_gate(m, row, np.zeros(3), p)]
    np.testing.assert_allclose(np.array(kept), rows[:1])
    # With no state uncertainty the NIS is the measurement residual over its own noise.
    assert gaussian.linearised_nis(m, rows[0], np.zeros(3), np.zeros((3, 3))) == pytest.approx(
        (0.02 / 0.15) ** 2 + (0.01 / 0.05) ** 2, rel=1e-6
    )
