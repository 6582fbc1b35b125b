"""The UTIAS MRCLAM dataset (``../shared/data/MRCLAM_Dataset6/``): one robot as an event stream.

Recommended import: ``from datasets import mrclam``; ``mrclam.load_mrclam(root, robot=1)``.

The files (see that folder's README): ``Barcodes.dat`` (subject -> barcode),
``Landmark_Groundtruth.dat`` (subjects 6-20), and per robot ``RobotN_Odometry.dat`` (time, v,
w), ``RobotN_Measurement.dat`` (time, **barcode**, range, bearing) and
``RobotN_Groundtruth.dat`` (time, x, y, heading; Vicon). Whitespace separated, ``#`` comments.

The :class:`~datasets.types.Episode` it makes (``kind="odometry_range_bearing"``):

* **steps** at the times of the landmark measurements (all rows of one camera frame in one
  step), plus a step whenever ``max_gap`` seconds pass without one (so the estimate is scored
  regularly through long blind stretches). Step 0 is the first odometry time (the robot is
  still before it). Times are seconds since the dataset's first ground-truth time
  (``extras["t0_unix"]``).
* **measurement rows** ``[landmark_index, range, bearing]``: the barcode mapped through
  ``Barcodes.dat`` to a subject; other robots (subjects 1-5) and barcodes not in the table are
  dropped; ``landmark_index`` is the row of the subject in ``Scenario.landmarks``.
* **controls**: a ``(K, 3)`` array ``[dt, v, w]`` of the odometry *segments* since the previous
  step: the commands held piecewise constant (zero-order hold, so a gap in the odometry holds the
  last command), cut at the step times, consecutive equal commands merged. Duplicate odometry
  time stamps keep the last row. ``sum(dt) == t[k] - t[k-1]``.
* **truth**: the Vicon pose interpolated linearly to the step times (heading unwrapped,
  interpolated and wrapped to ``[-pi, pi)``), NaN outside the ground-truth span. Robot1's ground
  truth ends at about 772 s: with ``truncate_to_truth`` (default) the run stops there.
* **scenario**: the 15 landmarks with ``landmark_ids`` (subjects 6-20), no expected path,
  the start pose = truth at step 0, ``area`` = the landmarks' bounding box plus 1 m.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datasets.types import DatasetError, Episode, FloatArray, Scenario
from models.frames import wrap_angle

ROBOTS = (1, 2, 3, 4, 5)
FIRST_LANDMARK_SUBJECT = 6
AREA_MARGIN = 1.0
#: The sensor suite (``Episode.kind``): odometry segments as controls, range-bearing rows.
ODOMETRY_RANGE_BEARING = "odometry_range_bearing"


@dataclass(frozen=True, kw_only=True)
class MrclamOptions:
    """How a robot's files become an episode.

    Parameters
    ----------
    max_gap : float
        Longest time (s) between two steps; blind stretches get empty-measurement steps.
    truncate_to_truth : bool
        Stop the run where the robot's ground truth ends (Robot1: ~772 s).
    duration : float or None
        Keep only the first ``duration`` seconds after step 0 (quick runs and tests).
    odometry_delay : float
        Seconds by which the robot's motion follows its logged odometry (the commands): each
        odometry time is shifted by it before the segments are cut. MRCLAM's robots follow
        their commands by about 0.2 s (:mod:`datasets.calibration`).
    """

    max_gap: float = 0.5
    truncate_to_truth: bool = True
    duration: float | None = None
    odometry_delay: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.max_gap, bool) or not (
            isinstance(self.max_gap, int | float) and self.max_gap > 0
        ):
            raise DatasetError(f"dataset.max_gap must be > 0 s, got {self.max_gap!r}")
        if self.duration is not None and not (
            isinstance(self.duration, int | float) and self.duration > 0
        ):
            raise DatasetError(f"dataset.duration must be > 0 s or null, got {self.duration!r}")
        if isinstance(self.odometry_delay, bool) or not (
            isinstance(self.odometry_delay, int | float) and abs(self.odometry_delay) <= 5.0
        ):
            raise DatasetError(
                f"dataset.odometry_delay must be a number of seconds in [-5, 5], "
                f"got {self.odometry_delay!r}"
            )
        if not isinstance(self.truncate_to_truth, bool):
            raise DatasetError("dataset.truncate_to_truth must be true or false")


def read_table(path: Path, ncols: int) -> FloatArray:
    """A whitespace-separated numeric table with ``#`` comments, as ``(n, ncols)``.

    The fast path is :func:`numpy.loadtxt`; if it fails or the shape is wrong, the file is
    parsed again line by line to name the first bad line in a one-line error.
    """
    if not path.exists():
        raise DatasetError(f"{path}: no such file (is dataset.root an MRCLAM dataset folder?)")
    try:
        fast = np.loadtxt(path, comments="#", dtype=np.float64, ndmin=2)
        if fast.shape[0] > 0 and fast.shape[1] == ncols and np.all(np.isfinite(fast)):
            return np.asarray(fast)
    except (ValueError, OSError, UnicodeDecodeError):
        pass
    rows: list[list[float]] = []
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: cannot read as ASCII text ({exc})") from None
    for k, line in enumerate(text.splitlines()):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.split()
        if len(fields) != ncols:
            raise DatasetError(
                f"{path}: line {k + 1}: {len(fields)} fields, expected {ncols} "
                "(not an MRCLAM file?)"
            )
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise DatasetError(f"{path}: line {k + 1}: not a number: {body[:40]!r}") from None
        if not all(np.isfinite(values)):
            raise DatasetError(f"{path}: line {k + 1}: not finite")
        rows.append(values)
    if not rows:
        raise DatasetError(f"{path}: no data rows")
    return np.array(rows, dtype=np.float64)


def _increasing(path: Path, t: FloatArray, *, strict: bool) -> None:
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0 if strict else d < 0)
    if bad.size:
        raise DatasetError(f"{path}: data row {int(bad[0]) + 2}: time goes back ({t[bad[0] + 1]})")


def interpolate_truth(gt: FloatArray, t: FloatArray) -> FloatArray:
    """Vicon poses ``(M, 4)`` [t, x, y, heading] at times ``t``: ``(T, 3)``, NaN outside."""
    out = np.full((len(t), 3), np.nan)
    inside = (t >= gt[0, 0]) & (t <= gt[-1, 0])
    ti = t[inside]
    out[inside, 0] = np.interp(ti, gt[:, 0], gt[:, 1])
    out[inside, 1] = np.interp(ti, gt[:, 0], gt[:, 2])
    out[inside, 2] = wrap_angle(np.interp(ti, gt[:, 0], np.unwrap(gt[:, 3])))
    return out


def odometry_segments(
    odom_t: FloatArray, odom_vw: FloatArray, steps: FloatArray
) -> list[FloatArray]:
    """Zero-order-hold odometry cut at the step times: ``(K_k, 3)`` ``[dt, v, w]`` per step.

    ``steps`` must start at or after ``odom_t[0]``. Step 0 gets an empty array; step ``k`` gets
    the commands active over ``(steps[k-1], steps[k]]``, consecutive equal commands merged.
    """
    inner = odom_t[(odom_t > steps[0]) & (odom_t < steps[-1])]
    bp = np.union1d(inner, steps)
    starts, ends = bp[:-1], bp[1:]
    cmd = np.searchsorted(odom_t, starts, side="right") - 1
    vw = odom_vw[np.clip(cmd, 0, None)]
    step_of = np.searchsorted(steps, ends, side="left")
    dts = ends - starts
    # Merge consecutive pieces of the same step with the same command.
    new = np.ones(len(starts), dtype=bool)
    new[1:] = (step_of[1:] != step_of[:-1]) | np.any(vw[1:] != vw[:-1], axis=1)
    group = np.cumsum(new) - 1
    merged_dt = np.bincount(group, weights=dts)
    first = np.flatnonzero(new)
    seg = np.column_stack([merged_dt, vw[first]])
    seg_step = step_of[first]
    counts = np.bincount(seg_step, minlength=len(steps))
    out = np.split(seg, np.cumsum(counts)[:-1])
    return [np.ascontiguousarray(s) for s in out]


def read_motion_streams(root: str | os.PathLike[str], robot: int) -> tuple[FloatArray, FloatArray]:
    """Robot ``robot``'s odometry ``(M, 3)`` [t, v, w] (of duplicate time stamps the last row
    kept) and Vicon truth ``(G, 4)`` [t, x, y, heading], as in the files (Unix times)."""
    base = Path(root)
    odom_path = base / f"Robot{robot}_Odometry.dat"
    gt_path = base / f"Robot{robot}_Groundtruth.dat"
    odom = read_table(odom_path, 3)
    gt = read_table(gt_path, 4)
    _increasing(odom_path, odom[:, 0], strict=False)
    _increasing(gt_path, gt[:, 0], strict=True)
    # Duplicate odometry stamps: keep the last row of each run of equal times.
    keep = np.ones(len(odom), dtype=bool)
    keep[:-1] = odom[1:, 0] != odom[:-1, 0]
    return odom[keep], gt


def load_mrclam(
    root: str | os.PathLike[str], *, robot: int = 1, options: MrclamOptions | None = None
) -> Episode:
    """Load robot ``robot`` of an MRCLAM dataset folder (see the module docstring)."""
    opts = options or MrclamOptions()
    base = Path(root)
    if not base.is_dir():
        raise DatasetError(f"{base}: not a directory (dataset.root must be the MRCLAM folder)")
    if isinstance(robot, bool) or robot not in ROBOTS:
        raise DatasetError(f"dataset.robot must be one of {ROBOTS}, got {robot!r}")
    barcodes = read_table(base / "Barcodes.dat", 2).astype(np.int64)
    lm_table = read_table(base / "Landmark_Groundtruth.dat", 5)
    odom_path = base / f"Robot{robot}_Odometry.dat"
    meas_path = base / f"Robot{robot}_Measurement.dat"
    gt_path = base / f"Robot{robot}_Groundtruth.dat"
    odom, gt = read_motion_streams(base, robot)
    meas = read_table(meas_path, 4)
    _increasing(meas_path, meas[:, 0], strict=False)
    # The robot executes a command odometry_delay seconds after it is logged.
    odom[:, 0] += opts.odometry_delay

    subject_of = {int(b): int(s) for s, b in barcodes}
    lm_ids = tuple(int(s) for s in lm_table[:, 0])
    index_of = {s: i for i, s in enumerate(lm_ids)}
    subj = np.array([subject_of.get(int(b), -1) for b in meas[:, 1]])
    lm_index = np.array(
        [index_of.get(int(s), -1) if s >= FIRST_LANDMARK_SUBJECT else -1 for s in subj]
    )
    kept = lm_index >= 0
    meas_t = meas[kept, 0]
    rows_all = np.column_stack([lm_index[kept].astype(np.float64), meas[kept, 2], meas[kept, 3]])

    t_origin = float(gt[0, 0])
    t_begin = float(odom[0, 0])
    t_end = float(odom[-1, 0])
    if opts.truncate_to_truth:
        t_end = min(t_end, float(gt[-1, 0]))
    if opts.duration is not None:
        t_end = min(t_end, t_begin + float(opts.duration))
    if t_end <= t_begin:
        raise DatasetError(f"{odom_path}: no odometry inside the ground-truth span")
    in_span = (meas_t > t_begin) & (meas_t <= t_end)
    meas_t, rows_all = meas_t[in_span], rows_all[in_span]
    event_t = np.unique(meas_t)
    # Fill blind stretches so no two steps are more than max_gap apart.
    anchors = np.concatenate([[t_begin], event_t, [t_end]])
    fill: list[FloatArray] = []
    for a, b in itertools.pairwise(anchors):
        n_extra = int(np.ceil((b - a) / opts.max_gap)) - 1
        if n_extra > 0:
            fill.append(a + (b - a) * np.arange(1, n_extra + 1) / (n_extra + 1))
    steps = np.union1d(np.concatenate([anchors, *fill]), [])
    # Measurement rows per step.
    where = np.searchsorted(steps, meas_t)
    order = np.argsort(where, kind="stable")
    counts = np.bincount(where, minlength=len(steps))
    rows = np.split(rows_all[order], np.cumsum(counts)[:-1])
    controls = odometry_segments(odom[:, 0], odom[:, 1:3], steps)
    truth = interpolate_truth(gt, steps)
    if not np.all(np.isfinite(truth[0])):
        raise DatasetError(f"{gt_path}: no ground truth at the first odometry time")
    landmarks = lm_table[:, 1:3]
    lo = landmarks.min(axis=0) - AREA_MARGIN
    hi = landmarks.max(axis=0) + AREA_MARGIN
    scenario = Scenario(
        landmarks=landmarks,
        expected_path=None,
        start_pose=truth[0].copy(),
        landmark_ids=lm_ids,
        area=(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])),
    )
    t = steps - t_origin
    dt = np.concatenate([[0.0], np.diff(t)])
    return Episode(
        name=f"{base.name}-robot{robot}",
        source=str(base / f"Robot{robot}_*.dat"),
        t=t,
        dt=dt,
        controls=controls,
        measurements=[np.ascontiguousarray(r) for r in rows],
        scenario=scenario,
        truth=truth,
        gps=None,
        nominal_dt=float(np.median(np.diff(odom[:, 0]))),
        first_yaw=float("nan"),
        kind=ODOMETRY_RANGE_BEARING,
        extras={
            "t0_unix": np.array([t_origin]),
            "n_dropped_rows": np.array([int((~kept).sum())]),
        },
    )
