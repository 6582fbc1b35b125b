"""The CSV format: the bundled data, round trips, and one clear error per malformed file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datasets import DEFAULT_DATASET
from datasets.csv_format import load_csv, write_csv
from datasets.simulate import SimConfig, simulate_episode, simulate_table
from datasets.types import DatasetError

HEADER = "t,yaw,lidar_x,lidar_y,gps_x,gps_y,accel_x,accel_y"


def _write(tmp_path: Path, text: str, name: str = "run.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_default_dataset_loads_with_truth() -> None:
    ep = load_csv(DEFAULT_DATASET)
    assert ep.n_steps == 1010
    assert ep.has_truth
    np.testing.assert_allclose(ep.scenario.landmarks, [[5.0, -5.0]])
    assert ep.scenario.path_length == pytest.approx(40.0)
    assert ep.dt[0] == 0.0 and ep.nominal_dt == pytest.approx(0.1)
    missed = sum(len(m) == 0 for m in ep.measurements)
    assert 0 < missed < 0.1 * ep.n_steps


def test_default_dataset_is_what_the_simulator_makes(tmp_path: Path) -> None:
    data, scenario = simulate_table(SimConfig(profile="fixed"), seed=0)
    write_csv(tmp_path / "again.csv", data, scenario)
    assert (tmp_path / "again.csv").read_text() == DEFAULT_DATASET.read_text()


def test_simulator_is_deterministic_and_seeded() -> None:
    a = simulate_episode(SimConfig(n_steps=300), seed=4)
    b = simulate_episode(SimConfig(n_steps=300), seed=4)
    c = simulate_episode(SimConfig(n_steps=300), seed=5)
    np.testing.assert_array_equal(a.controls, b.controls)
    assert not np.array_equal(a.controls, c.controls)


def test_simulated_truth_drives_the_square() -> None:
    ep = simulate_episode(SimConfig(profile="fixed"), seed=0)
    truth = ep.truth
    assert truth is not None
    np.testing.assert_allclose(truth[0], [0, 0, 0], atol=1e-12)
    for corner in ([10, 0], [10, -10], [0, -10]):
        assert np.min(np.linalg.norm(truth[:, :2] - corner, axis=1)) < 0.05
    # Wander stays within 0.1 m of the square.
    from eval.metrics import point_to_polyline

    assert point_to_polyline(truth[:, :2], ep.scenario.expected_path).max() < 0.1


def test_round_trip_with_sidecar(tmp_path: Path) -> None:
    data, scenario = simulate_table(SimConfig(n_steps=300), seed=1)
    out = tmp_path / "x.csv"
    write_csv(out, data, scenario)
    ep = load_csv(out)
    np.testing.assert_allclose(ep.t, data["t"], atol=1e-6)
    assert (tmp_path / "x.yaml").exists()


def test_sidecar_overrides_scenario(tmp_path: Path) -> None:
    p = _write(tmp_path, f"{HEADER}\n0,0,1,2,0,0,0,0\n0.1,0,1,2,0,0,0,0\n")
    (tmp_path / "run.yaml").write_text(
        "landmarks: [[1, 2], [3, 4]]\nexpected_path: [[0, 0], [3, 4]]\nstart_pose: [1, 1, 0.5]\n"
    )
    ep = load_csv(p)
    np.testing.assert_allclose(ep.scenario.landmarks, [[1, 2], [3, 4]])
    assert ep.scenario.path_length == pytest.approx(5.0)
    np.testing.assert_allclose(ep.scenario.start_pose, [1, 1, 0.5])


BAD = [
    ("", "empty file"),
    (HEADER + "\n", "header only"),
    ("t,yaw,lidar_x\n0,0,1\n", "missing column(s) lidar_y"),
    (HEADER + ",t\n0,0,1,2,0,0,0,0,0\n", "duplicated column 't'"),
    (HEADER + "\n0,0,1,2,0,0,0,0\n0.1,abc,1,2,0,0,0,0\n", "line 3, column 'yaw': not a number"),
    (HEADER + "\n0,0,1,2,0,0,0,0\n0.1,,1,2,0,0,0,0\n", "line 3, column 'yaw': empty"),
    (
        HEADER + "\n0,0,1,2,0,0,0,0\n0.1,inf,1,2,0,0,0,0\n",
        "line 3, column 'yaw': 'inf' is not a finite",
    ),
    (HEADER + "\n0,0,1,2,0,0,0,0\n0,0,1,2,0,0,0,0\n", "line 3, column 't': duplicated time stamp"),
    (HEADER + "\n0.2,0,1,2,0,0,0,0\n0.1,0,1,2,0,0,0,0\n", "line 3, column 't': decreasing"),
    (HEADER + "\n0,0,1,2,0,0,0,0\n0.1,0,1,2,0,0\n", "line 3: 6 fields, header has 8"),
    (HEADER + "\n0,0,1,,0,0,0,0\n", "both set or both empty"),
    (HEADER + "\n0,0,1,2,0,0,1e9,0\n", "absurd magnitude"),
    (HEADER + ",true_x\n0,0,1,2,0,0,0,0,0\n", "ground truth needs all of"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_malformed_files_give_one_clear_error(tmp_path: Path, text: str, message: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(DatasetError) as info:
        load_csv(p)
    msg = str(info.value)
    assert msg.startswith(str(p)) and message in msg
    assert "\n" not in msg


def test_missing_directory_binary_and_compressed(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such file"):
        load_csv(tmp_path / "nope.csv")
    with pytest.raises(DatasetError, match="is a directory"):
        load_csv(tmp_path)
    (tmp_path / "b.csv").write_bytes(b"\x00\x01\x02binary")
    with pytest.raises(DatasetError, match="binary file"):
        load_csv(tmp_path / "b.csv")
    import gzip

    (tmp_path / "c.csv").write_bytes(gzip.compress(b"t,yaw\n"))
    with pytest.raises(DatasetError, match="compressed"):
        load_csv(tmp_path / "c.csv")


@pytest.mark.parametrize(
    ("yaml_text", "message"),
    [
        ("- 1\n- 2\n", "must be a mapping"),
        ("landmarks: [[1, 2, 3]]\n", "'landmarks' must be a list of [x, y]"),
        ("expected_path: [[0, 0]]\n", "at least 2 entries"),
        ("start_pose: [0, 0]\n", "'start_pose'"),
        ("landmark: [[1, 2]]\n", "unknown sidecar key(s) ['landmark']"),
        ("landmarks: [[a, 2]]\n", "'landmarks'"),
        ("landmarks: [[1, 2]\n", "not valid YAML"),
    ],
)
def test_bad_sidecar(tmp_path: Path, yaml_text: str, message: str) -> None:
    p = _write(tmp_path, f"{HEADER}\n0,0,1,2,0,0,0,0\n")
    (tmp_path / "run.yaml").write_text(yaml_text)
    with pytest.raises(DatasetError) as info:
        load_csv(p)
    assert message in str(info.value) and str(tmp_path / "run.yaml") in str(info.value)
