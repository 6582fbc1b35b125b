"""Print the odometry delay and distance scale of MRCLAM robots against their Vicon truth.

    python scripts/calibrate_mrclam_odometry.py [--root ../shared/data/MRCLAM_Dataset6]
                                                [--robots 1,2,3,4,5] [--fit 2,3]

One row per robot (:func:`datasets.calibration.calibrate_odometry`), then the values of the
``--fit`` robots combined (the mean delay; the scale as total truth distance over total
commanded distance): the values the ``mrclam`` preset ships (``dataset.odometry_delay``,
``motion.scale_v``) come from robots 2 and 3, so Robot1 and the tuning recipe's held-out
robots 4 and 5 are not used to set them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from datasets.calibration import calibrate_odometry  # noqa: E402
from datasets.mrclam import ROBOTS, read_motion_streams  # noqa: E402
from datasets.types import DatasetError  # noqa: E402


def _robots(text: str) -> list[int]:
    try:
        out = [int(r) for r in text.split(",") if r.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of robots: {text!r}") from None
    if not out or any(r not in ROBOTS for r in out):
        raise argparse.ArgumentTypeError(f"robots must be among {ROBOTS}, got {text!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default="../shared/data/MRCLAM_Dataset6")
    ap.add_argument("--robots", type=_robots, default=list(ROBOTS))
    ap.add_argument("--fit", type=_robots, default=[2, 3], help="robots the shipped values use")
    args = ap.parse_args(argv)
    found = {}
    print("| robot | delay [s] | turn-rate correlation | scale_v | commanded distance [m] |")
    print("| --- | --- | --- | --- | --- |")
    for robot in sorted(set(args.robots) | set(args.fit)):
        try:
            odom, truth = read_motion_streams(args.root, robot)
            cal = calibrate_odometry(odom, truth)
        except DatasetError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        found[robot] = cal
        print(
            f"| {robot} | {cal.delay:.2f} | {cal.turn_correlation:.3f} | {cal.scale_v:.4f} "
            f"| {cal.distance:.1f} |"
        )
    fit = [found[r] for r in args.fit]
    delay = sum(c.delay for c in fit) / len(fit)
    scale = sum(c.scale_v * c.distance for c in fit) / sum(c.distance for c in fit)
    robots = ",".join(str(r) for r in args.fit)
    print(f"\nrobots {robots}: dataset.odometry_delay={delay:.2f} motion.scale_v={scale:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
