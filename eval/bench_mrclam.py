"""Benchmark: filter time on MRCLAM, one motion step per measurement vs one per odometry segment.

Run ``python -m eval.bench_mrclam [--root DIR] [--robot 1] [--repeats 5]``. It prints the
median filter time (``run_filter``'s estimator time, no loading or I/O) of

* the PF (N = 1000) on the compiled path (:func:`estimators.compiled.make_particle_filter`,
  the path ``experiment=mrclam`` takes) and on the numpy path, and the EKF, on the event
  stream of :mod:`datasets.mrclam` (one step per camera frame or ``max_gap``; the odometry
  between steps integrated once by :class:`models.odometry.UnicycleOdometry`), and
* the numpy PF on a *baseline* stream with one step per odometry segment (the reference
  implementation's design: a full particle update on every odometry event), in the same process,

and the ratios. The compiled kernel is compiled (or loaded from numba's cache) before the
timed runs. Wall and process CPU times are both printed: on a shared machine the wall time
is noisy (other processes take the cores), the CPU time and the ratio much less so.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import cast

import numpy as np

from datasets.mrclam import load_mrclam
from datasets.types import Episode
from estimators.base import Estimator, PathReporting, Prior
from estimators.compiled import make_particle_filter
from estimators.ekf import EKF
from estimators.extraction import mean as mean_extractor
from estimators.resampling import systematic
from estimators.run import run_filter
from models.base import MeasurementModel, MotionModel
from models.odometry import UnicycleOdometry
from models.range_bearing import RangeBearingMeasurement

DEFAULT_ROOT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "MRCLAM_Dataset6"


def per_segment(ep: Episode) -> Episode:
    """The same data with one step per odometry segment (measurements on a step's last one)."""
    t: list[float] = [float(ep.t[0])]
    controls: list[np.ndarray] = [np.empty((0, 3))]
    meas: list[np.ndarray] = [ep.measurements[0]]
    empty = np.empty((0, 3))
    for k in range(1, ep.n_steps):
        seg = np.asarray(ep.controls[k])
        start = float(ep.t[k - 1])
        for j in range(len(seg)):
            start += float(seg[j, 0])
            t.append(start if j < len(seg) - 1 else float(ep.t[k]))
            controls.append(seg[j : j + 1])
            meas.append(ep.measurements[k] if j == len(seg) - 1 else empty)
    tt = np.asarray(t)
    return Episode(
        name=ep.name + "-per-segment",
        source=ep.source,
        t=tt,
        dt=np.concatenate([[0.0], np.diff(tt)]),
        controls=controls,
        measurements=meas,
        scenario=ep.scenario,
        truth=None,
        kind=ep.kind,
        first_yaw=ep.first_yaw,
    )


def time_once(est: Estimator, ep: Episode, seed: int) -> tuple[float, float]:
    """``(filter wall time, process CPU time)`` of one run, s."""
    prior = Prior(kind="known", pose=ep.scenario.start_pose, pose_std=(0.01, 0.01, 0.01))
    cpu0 = time.process_time()
    fr = run_filter(
        est,
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=prior,
        rng=np.random.default_rng(seed),
        snapshot_every=0,
    )
    return fr.runtime_s, time.process_time() - cpu0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=DEFAULT_ROOT)
    ap.add_argument("--robot", type=int, default=1)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    ep = load_mrclam(args.root, robot=args.robot)
    base = per_segment(ep)
    lms = tuple((float(x), float(y)) for x, y in ep.scenario.landmarks)
    # The models are frozen dataclasses; mypy reads the protocols' attributes as settable.
    meas = cast(MeasurementModel, RangeBearingMeasurement(landmarks=lms))

    def motion() -> MotionModel:
        return cast(MotionModel, UnicycleOdometry())

    def pf(compiled: bool) -> Estimator:
        est = make_particle_filter(
            motion=motion(),
            measurement=meas,
            num_particles=args.particles,
            resampler=systematic,
            extractor=mean_extractor,
            resample_threshold=0.5,
            compiled=compiled,
        )
        if isinstance(est, PathReporting):
            est.prepare()
        return est

    rows = {
        "pf compiled, per measurement": lambda s: time_once(pf(True), ep, s),
        "pf numpy, per measurement": lambda s: time_once(pf(False), ep, s),
        "ekf, per measurement": lambda s: time_once(EKF(motion=motion(), measurement=meas), ep, s),
        "pf numpy, per odometry segment (baseline)": lambda s: time_once(pf(False), base, s),
    }
    print(
        f"MRCLAM robot {args.robot}: {ep.n_steps} steps per measurement/max_gap, "
        f"{base.n_steps} per odometry segment; N = {args.particles}; "
        f"median of {args.repeats} (timings vary with what else runs)"
    )
    medians = {}
    cpus = {}
    for name, fn in rows.items():
        runs = [fn(s) for s in range(args.repeats)]
        wall = [r[0] for r in runs]
        cpu = [r[1] for r in runs]
        medians[name] = statistics.median(wall)
        cpus[name] = statistics.median(cpu)
        print(
            f"  {name:38s} wall {medians[name]:7.3f} s (min {min(wall):.3f}), "
            f"CPU {statistics.median(cpu):.3f} s"
        )
    numpy_pf = medians["pf numpy, per measurement"]
    ratio = medians["pf numpy, per odometry segment (baseline)"] / numpy_pf
    print(f"  speed-up of the per-measurement numpy PF over the baseline: {ratio:.1f}x")
    compiled = medians["pf compiled, per measurement"]
    print(
        f"  compiled PF: {compiled:.3f} s, {numpy_pf / compiled:.1f}x the numpy PF "
        f"(CPU: {cpus['pf numpy, per measurement'] / cpus['pf compiled, per measurement']:.1f}x)"
    )


if __name__ == "__main__":
    main()
