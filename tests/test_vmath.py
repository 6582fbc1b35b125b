"""models.kernels.vmath: the vectorisable exp and sincos against numpy (ulp bounds) and by hand."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.kernels.vmath import KERNEL_FASTMATH as _FM
from models.kernels.vmath import vexp, vsincos


# Loops compiled with the kernels' own fastmath flags: the functions must stay accurate when
# inlined into such a caller (their Cody-Waite splits must survive reassociation).
@nb.njit(fastmath=_FM, error_model="numpy")
def _exp_loop(x: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = vexp(x[i])
    return out


@nb.njit(fastmath=_FM, error_model="numpy")
def _sincos_loop(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.empty_like(x)
    c = np.empty_like(x)
    for i in range(x.shape[0]):
        s[i], c[i] = vsincos(x[i])
    return s, c


def _ulps(got: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.abs(got - ref) / np.spacing(np.abs(ref))


def test_exp_hand_values() -> None:
    assert vexp(0.0) == 1.0
    assert vexp(1.0) == pytest.approx(math.e, rel=4.5e-16)
    assert vexp(-1.0) == pytest.approx(1.0 / math.e, rel=4.5e-16)
    assert vexp(math.log(2.0) * 10) == pytest.approx(1024.0, rel=4.5e-16)
    assert vexp(-np.inf) == 0.0
    assert vexp(-800.0) == 0.0  # below log(tiny): 0, not a subnormal
    assert vexp(np.inf) == np.inf and vexp(710.0) == np.inf
    assert math.isnan(vexp(np.nan))
    # Near the top, 2**k with k = 1024 is built from two factors.
    assert vexp(709.7) == pytest.approx(np.exp(709.7), rel=4.5e-16)


def test_exp_within_two_ulp_of_numpy() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            rng.uniform(-708.39, 709.7, 100_000),
            rng.uniform(-1, 1, 50_000),
            -rng.exponential(5, 50_000),
        ]
    )
    assert _ulps(_exp_loop(x), np.exp(x)).max() <= 2.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-708.3, max_value=709.7))
def test_exp_property(x: float) -> None:
    got = _exp_loop(np.array([x]))[0]
    assert abs(got - math.exp(x)) <= 2.0 * np.spacing(math.exp(x))


def test_sincos_hand_values() -> None:
    assert vsincos(0.0) == (0.0, 1.0)
    s, c = vsincos(math.pi / 2)
    assert s == 1.0 and abs(c) < 1e-16
    s, c = vsincos(-math.pi)
    assert abs(s) < 1.3e-16 and c == -1.0
    s, c = vsincos(math.pi / 6)
    assert s == pytest.approx(0.5, rel=2.3e-16) and c == pytest.approx(
        math.sqrt(3) / 2, rel=2.3e-16
    )
    s, c = vsincos(np.nan)
    assert math.isnan(s) and math.isnan(c)


@pytest.mark.parametrize("bound", [math.pi, 1e5])
def test_sincos_within_two_ulp_of_numpy(bound: float) -> None:
    x = np.random.default_rng(1).uniform(-bound, bound, 200_000)
    s, c = _sincos_loop(x)
    # Relative to the value where it is not tiny; absolute (one ulp of 1) near the zeros.
    assert np.all(np.abs(s - np.sin(x)) <= np.maximum(2 * np.spacing(np.abs(np.sin(x))), 1.2e-16))
    assert np.all(np.abs(c - np.cos(x)) <= np.maximum(2 * np.spacing(np.abs(np.cos(x))), 1.2e-16))


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e5, max_value=1e5))
def test_sincos_property(x: float) -> None:
    s, c = _sincos_loop(np.array([x]))
    assert abs(s[0] - math.sin(x)) <= max(2 * np.spacing(abs(math.sin(x))), 1.2e-16)
    assert abs(c[0] - math.cos(x)) <= max(2 * np.spacing(abs(math.cos(x))), 1.2e-16)
    assert abs(s[0] ** 2 + c[0] ** 2 - 1.0) < 5e-16


def test_vatan2_within_2_ulp_of_numpy() -> None:
    from models.kernels.vmath import vatan2

    @nb.njit(fastmath=_FM)
    def many(y: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
        for i in range(y.shape[0]):
            out[i] = vatan2(y[i], x[i])

    rng = np.random.default_rng(5)
    for scale in (1e-6, 1.0, 1e4):
        y, x = rng.normal(size=(2, 100_000)) * scale
        out = np.empty_like(y)
        many(y, x, out)
        ref = np.arctan2(y, x)
        assert np.max(np.abs(out - ref) / np.spacing(np.abs(ref))) <= 2.0
    # By hand: the axes, the diagonals, (0, 0) and a tiny angle.
    y = np.array([0.0, 1.0, 0.0, -1.0, 1.0, -1.0, 0.0, 1e-300])
    x = np.array([1.0, 0.0, -1.0, 0.0, 1.0, -1.0, 0.0, 1.0])
    out = np.empty_like(y)
    many(y, x, out)
    want = [0.0, np.pi / 2, np.pi, -np.pi / 2, np.pi / 4, -3 * np.pi / 4, 0.0, 1e-300]
    np.testing.assert_allclose(out, want, rtol=1e-15, atol=0.0)
