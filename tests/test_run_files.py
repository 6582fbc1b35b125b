"""A run's saved files (eval/results.py): the fast steps.csv writer equals pandas', belief.npz
round-trips, and a run whose files do not have the sizes metrics.json records is not finished."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from eval.results import (
    BELIEF_FILE,
    STEPS_FILE,
    RunResult,
    finished_metrics,
    is_complete,
    load_run,
    npz_bytes,
    save_run,
    steps_csv,
)

FLOATS = hnp.arrays(
    np.float64,
    st.integers(0, 40),
    elements=st.floats(allow_nan=True, allow_infinity=True, width=64),
)


@settings(max_examples=200, deadline=None)
@given(FLOATS, st.data())
def test_steps_csv_equals_pandas(values: np.ndarray, data: st.DataObject) -> None:
    n = len(values)
    ints = data.draw(hnp.arrays(np.int64, n, elements=st.integers(-(2**40), 2**40)))
    bools = data.draw(hnp.arrays(np.bool_, n))
    df = pd.DataFrame({"t": values, "flag": bools, "k": ints, "x": values[::-1].copy()})
    assert steps_csv(df) == df.to_csv(index=False, float_format="%.6g")


def test_steps_csv_edge_values_and_other_columns() -> None:
    df = pd.DataFrame(
        {"a": [np.nan, -0.0, 1e-300, 123456789.0, np.inf, -np.inf], "b": [True, False] * 3}
    )
    assert steps_csv(df) == df.to_csv(index=False, float_format="%.6g")
    assert steps_csv(df).splitlines()[1] == ",True"  # NaN: an empty field, as pandas writes
    text = pd.DataFrame({"s": ["x", "nan"], "a": [1.0, 2.0]})  # strings: pandas itself
    assert steps_csv(text) == text.to_csv(index=False, float_format="%.6g")
    assert steps_csv(df.iloc[:0]) == "a,b\n"


def test_npz_bytes_round_trip() -> None:
    rng = np.random.default_rng(3)
    arrays = {
        "means": rng.normal(size=(50, 3)),
        "idx": np.arange(4, dtype=np.int64),
        "empty": np.zeros((0, 3)),
        "nan": np.array([np.nan, 1.0]),
    }
    with np.load(io.BytesIO(npz_bytes(arrays))) as z:
        assert sorted(z.files) == sorted(arrays)
        for k, v in arrays.items():
            np.testing.assert_array_equal(z[k], v)
            assert z[k].dtype == v.dtype and z[k].shape == v.shape


def _result() -> RunResult:
    steps = pd.DataFrame({"t": np.arange(5) * 0.1, "x": np.linspace(0, 1, 5)})
    return RunResult(metrics={"path_rmse": 0.5}, steps=steps, arrays={"t": np.arange(5.0)})


def test_saved_run_records_sizes_and_loads_back(tmp_path: Path) -> None:
    save_run(_result(), tmp_path)
    m = finished_metrics(tmp_path)
    assert m is not None and m["complete"] is True
    assert m["files"] == {
        STEPS_FILE: (tmp_path / STEPS_FILE).stat().st_size,
        BELIEF_FILE: (tmp_path / BELIEF_FILE).stat().st_size,
    }
    back = load_run(tmp_path)
    pd.testing.assert_frame_equal(back.steps, _result().steps)
    np.testing.assert_array_equal(back.arrays["t"], np.arange(5.0))


def test_a_file_that_did_not_reach_the_disk_makes_the_run_unfinished(tmp_path: Path) -> None:
    save_run(_result(), tmp_path)
    (tmp_path / BELIEF_FILE).write_bytes(b"")  # what a machine crash can leave
    assert not is_complete(tmp_path) and finished_metrics(tmp_path) is None
    save_run(_result(), tmp_path)
    (tmp_path / STEPS_FILE).unlink()
    assert not is_complete(tmp_path)
    # a run saved before sizes were recorded is still finished
    m = json.loads((tmp_path / "metrics.json").read_text())
    del m["files"]
    (tmp_path / "metrics.json").write_text(json.dumps(m))
    assert is_complete(tmp_path)
