"""Measurement rows with a NaN (a missed detection) are dropped before the filter sees them."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators.run import clean_all_rows, clean_rows


def test_clean_rows_drops_the_row_with_a_nan_and_keeps_the_rest() -> None:
    rows = np.array([[1.0, 2.0], [np.nan, 3.0], [4.0, 5.0]])
    assert clean_rows(rows).tolist() == [[1.0, 2.0], [4.0, 5.0]]
    assert clean_rows(np.array([1.0, 2.0])).tolist() == [[1.0, 2.0]]  # one row, 1-D
    assert clean_rows(np.zeros((0, 3))).shape == (0, 3)


def test_clean_all_rows_passes_clean_steps_on_unchanged() -> None:
    steps = [np.ones((2, 3)), np.zeros((0, 3)), np.array([[1.0, np.inf, 0.0]])]
    out = clean_all_rows(steps)
    assert out[0] is steps[0]  # no copy of a step without a missing value
    assert out[1].shape == (0, 3)
    assert out[2].shape == (0, 3)  # inf is not a reading either


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.lists(
            st.tuples(*[st.sampled_from([0.0, 1.5, -2.0, np.nan]) for _ in range(3)]),
            max_size=3,
        ),
        max_size=12,
    ),
    st.booleans(),
)
def test_clean_all_rows_equals_cleaning_each_step(
    steps: list[list[tuple[float, ...]]], ragged: bool
) -> None:
    arrays: list[np.ndarray] = [np.array(s, dtype=np.float64).reshape(-1, 3) for s in steps]
    if ragged and arrays:
        arrays[0] = arrays[0][:, :2]  # another width: the step-by-step path
    out = clean_all_rows(arrays)
    assert len(out) == len(arrays)
    for got, step in zip(out, arrays, strict=True):
        want = clean_rows(step)
        assert got.shape == want.shape
        assert np.array_equal(got, want)
