"""A tiny run of ``python -m eval.bench``: the CSV it writes and the ATE of every implementation
(a fast wrong filter must show). Not a timing test."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from eval import bench


def test_bench_smoke(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.csv"
    code = bench.main(
        [
            "--sizes",
            "300",
            "--repeats",
            "1",
            "--max-run-seconds",
            "0.3",
            "--no-rss",
            "--presets",
            "speed_lidar",
            "--preset-sizes",
            "1000",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    with out.open() as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == bench.CSV_COLUMNS
        rows = list(reader)
    runs = [
        r for r in rows if r["implementation"] in bench.IMPLEMENTATIONS and r["scenario"] == "seed"
    ]
    preset = [r for r in rows if r["scenario"] == "speed_lidar"]
    assert {r["implementation"] for r in preset} == {"compiled", "numpy"}
    for r in preset:  # the preset's models on the compiled and the numpy path, both tracking
        # (with the techniques off, 200 particles lose the 2 cm lidar on some seeds; 1000 not)
        assert int(r["particles"]) == 1000 and 0.0 < float(r["ate_m"]) < 1.5, r
        assert float(r["cpu_s_median"]) > 0
    ran = {r["implementation"] for r in runs}
    printed = capsys.readouterr().out
    assert "the presets' PF" in printed
    assert {"compiled", "numpy"} <= ran
    for name in set(bench.IMPLEMENTATIONS) - ran:  # a peer may be missing, never silently
        assert f"skipping {name}" in printed
    for r in runs:
        assert int(r["particles"]) == 300 and int(r["steps"]) >= 20
        assert float(r["rate_min"]) <= float(r["rate_median"]) <= float(r["rate_max"])
        # The unknown start converges within the first steps; every filter must track.
        assert 0.0 < float(r["ate_m"]) < 1.5, r
    numpy_row = next(r for r in runs if r["implementation"] == "numpy")
    assert float(numpy_row["ratio_to_numpy"]) == pytest.approx(1.0)
    sub = [r for r in rows if r["implementation"] == "compiled-subtractive"]
    assert len(sub) == 1 and int(sub[0]["steps"]) == 1010 and float(sub[0]["whole_run_s"]) > 0
    assert 0.0 < float(sub[0]["ate_m"]) < 1.5  # clustering tracks like the mean
    assert "fast subtractive clustering" in printed and "subtractive (compiled)" in printed
    assert "with max-weight:" in printed
    warm = [r for r in rows if r["implementation"] == "compiled-jit-warmup"]
    assert len(warm) == 1 and float(warm[0]["filter_s_median"]) > 0


def test_child_process_rss() -> None:
    mem = bench.child_rss("numpy", 100, 5, 0)
    assert math.isfinite(mem["peak_rss_mb"]) and mem["peak_rss_mb"] >= mem["baseline_mb"] > 10


def test_bad_arguments() -> None:
    assert bench.main(["--impls", "nonesuch", "--no-rss"]) == 2
    with pytest.raises(SystemExit):
        bench.main(["--sizes", "zero"])
