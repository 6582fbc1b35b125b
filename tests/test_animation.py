"""belief.gif (output.animation=true): frames, size, and where measurements put landmarks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from composed import SIM, config
from PIL import Image

from eval.animation import measurement_points
from eval.runner import run


def test_range_bearing_rays_end_where_the_row_puts_the_landmark() -> None:
    rows = np.array([[0.0, 2.0, math.pi / 2], [1.0, 1.0, 0.0]])
    pts = measurement_points("range_bearing", rows, np.array([1.0, 1.0, math.pi / 2]))
    # yaw pi/2 + bearing pi/2 = pi: 2 m west; bearing 0: 1 m north
    assert pts == pytest.approx(np.array([[-1.0, 1.0], [1.0, 2.0]]))


def test_lidar_rows_are_turned_into_the_global_frame() -> None:
    # the lidar frame: x right, y forward; facing north (yaw pi/2), 1 m forward is 1 m north
    pts = measurement_points("seed", np.array([[0.0, 1.0]]), np.array([2.0, 3.0, math.pi / 2]))
    assert pts == pytest.approx(np.array([[2.0, 4.0]]))
    assert measurement_points("someone_elses_model", np.ones((1, 2)), np.zeros(3)) is None


def test_animation_writes_one_frame_per_window_and_stays_small(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run(
        config(
            *SIM,
            "particles=300",
            "output.animation=true",
            "output.animation_every=25",
            "output.plots=false",
        ),
        out,
    )
    gif = out / "belief.gif"
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 13  # steps 0, 25, ..., 275 and the last
        assert im.size == (400, 400)
    assert gif.stat().st_size < 3_000_000
    # the saved belief keeps the snapshots of output.snapshot_every (50), not the frames
    with np.load(out / "belief.npz") as npz:
        snaps = sorted(k for k in npz.files if k.startswith("snap_particles_"))
    assert snaps == [f"snap_particles_{k:06d}" for k in (0, 50, 100, 150, 200, 250, 299)]


def test_animation_is_off_by_default(tmp_path: Path) -> None:
    run(config("estimator=ekf", *SIM, "output.plots=false"), tmp_path)
    assert not (tmp_path / "belief.gif").exists()
