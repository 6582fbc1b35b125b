"""Simulator of the seed scenario: a robot driving the clockwise 10 m square around one pylon.

Recommended import: ``from datasets import simulate``.

The robot starts at the origin facing east and drives ``(0,0) -> (10,0) -> (10,-10) -> (0,-10)
-> (0,0)`` at ``dt`` = 0.1 s: on each side it speeds up, cruises with a varying speed, slows
down and stops; at each corner it turns right on the spot while stopped; side 2 has an extra
stop half-way. The path wanders sideways by a few centimetres, so the truth is not exactly the
expected square. Sensors:

* compass: true yaw + constant bias + N(0, compass_sigma^2);
* lidar: the pylon in the lidar frame + N(0, lidar_sigma^2) per axis, missed with probability
  ``lidar_miss``;
* GPS: truth + a constant offset of about ``gps_offset`` m + N(0, gps_sigma^2);
* IMU: body-frame acceleration (forward, left) + N(0, accel_sigma^2).

The same ``seed`` gives the same file, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.csv_format import episode_from_table
from datasets.types import DatasetError, Episode, FloatArray, Scenario
from models.frames import global_to_lidar, wrap_angle


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Settings of the seed-scenario simulator (defaults: the lab's sensors)."""

    n_steps: int = 1010
    dt: float = 0.1
    side: float = 10.0
    compass_sigma: float = 0.024
    compass_bias: float = 0.01
    lidar_sigma: float = 0.0075
    lidar_miss: float = 0.03
    gps_sigma: float = 0.3
    gps_offset: float = 1.0
    accel_sigma: tuple[float, float] = (1.3555, 1.0950)
    wander: float = 0.05
    corner_time: float = 2.0
    #: Optional kidnapping: at this step the robot is teleported by ``kidnap_offset``.
    kidnap_step: int | None = None
    kidnap_offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.n_steps < 20:
            raise DatasetError(f"simulator: n_steps must be >= 20, got {self.n_steps}")
        if not self.dt > 0:
            raise DatasetError(f"simulator: dt must be > 0, got {self.dt}")
        for name in ("compass_sigma", "lidar_sigma", "gps_sigma", "wander", "corner_time"):
            if getattr(self, name) < 0:
                raise DatasetError(f"simulator: {name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.lidar_miss < 1:
            raise DatasetError(f"simulator: lidar_miss must be in [0, 1), got {self.lidar_miss}")


def _side_speed(tau: FloatArray, duration: float, extra_stop: bool) -> FloatArray:
    """Unnormalised speed profile along one side: ramps, a varying cruise, optional mid stop."""
    ramp = np.clip(np.minimum(tau, duration - tau) / 1.5, 0.0, 1.0)
    v = ramp * (1.0 + 0.15 * np.sin(2.0 * np.pi * 3.0 * tau / duration))
    if extra_stop:
        mid = np.abs(tau - duration / 2.0)
        v = v * np.clip((mid - 0.75) / 1.5, 0.0, 1.0)
    return np.asarray(v)


def simulate_truth(cfg: SimConfig) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Truth ``t (T,)``, pose ``(T, 3)`` and body-frame speed ``(T,)`` along the square."""
    n, dt = cfg.n_steps, cfg.dt
    t = np.arange(n) * dt
    total = n * dt
    side_time = total / 4.0 - cfg.corner_time
    if side_time <= 4.0:
        raise DatasetError(
            "simulator: too few steps for the corners; raise n_steps or lower corner_time"
        )
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0], [0.0, 0.0]]) * cfg.side
    headings = np.array([0.0, -np.pi / 2, -np.pi, np.pi / 2])
    pose = np.zeros((n, 3))
    speed = np.zeros(n)
    fine = np.linspace(0.0, side_time, 2001)
    tables = []
    for extra_stop in (False, True):
        profile = _side_speed(fine, side_time, extra_stop=extra_stop)
        cum = np.concatenate([[0.0], np.cumsum((profile[1:] + profile[:-1]) / 2 * np.diff(fine))])
        tables.append((profile, cum))
    for k in range(n):
        cycle = t[k] % (side_time + cfg.corner_time)
        s = min(int(t[k] // (side_time + cfg.corner_time)), 3)
        a, b = corners[s], corners[s + 1]
        direction = (b - a) / cfg.side
        normal = np.array([-direction[1], direction[0]])
        profile, cum = tables[int(s == 1)]
        scale = cfg.side / cum[-1]
        if cycle < side_time:
            dist = float(np.interp(cycle, fine, cum)) * scale
            v = float(np.interp(cycle, fine, profile)) * scale
            lateral = (
                cfg.wander * np.sin(np.pi * dist / cfg.side) * np.sin(3.0 * np.pi * dist / cfg.side)
            )
            pose[k, :2] = a + direction * dist + normal * lateral
            pose[k, 2] = headings[s]
            speed[k] = v
        else:
            # Turning right on the spot at corner b.
            frac = (cycle - side_time) / cfg.corner_time
            pose[k, :2] = b
            pose[k, 2] = headings[s] - frac * np.pi / 2
            speed[k] = 0.0
    pose[:, 2] = wrap_angle(pose[:, 2])
    return np.asarray(t, dtype=np.float64), pose, speed


def simulate_table(cfg: SimConfig, seed: int) -> tuple[dict[str, FloatArray], Scenario]:
    """Simulated sensor columns in the CSV format (with truth) and the seed scenario."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    scenario = Scenario.seed()
    if cfg.side != 10.0:
        assert scenario.expected_path is not None
        path = scenario.expected_path / 10.0 * cfg.side
        scenario = Scenario(
            landmarks=np.array([[cfg.side / 2, -cfg.side / 2]]),
            expected_path=path,
            start_pose=scenario.start_pose,
        )
    t, pose, speed = simulate_truth(cfg)
    n = cfg.n_steps
    if cfg.kidnap_step is not None:
        pose[cfg.kidnap_step :, :2] += np.asarray(cfg.kidnap_offset)
    compass = wrap_angle(pose[:, 2] + cfg.compass_bias + cfg.compass_sigma * rng.standard_normal(n))
    offset_global = scenario.landmarks[0] - pose[:, :2]
    lidar = global_to_lidar(offset_global, pose[:, 2]) + cfg.lidar_sigma * rng.standard_normal(
        (n, 2)
    )
    miss = rng.random(n) < cfg.lidar_miss
    miss[0] = False
    lidar[miss] = np.nan
    angle = rng.uniform(-np.pi, np.pi)
    gps_bias = cfg.gps_offset * np.array([np.cos(angle), np.sin(angle)])
    gps = pose[:, :2] + gps_bias + cfg.gps_sigma * rng.standard_normal((n, 2))
    accel_fwd = np.gradient(speed, cfg.dt)
    accel = np.column_stack([accel_fwd, np.zeros(n)])
    accel += np.asarray(cfg.accel_sigma) * rng.standard_normal((n, 2))
    data = {
        "t": t,
        "yaw": compass,
        "lidar_x": lidar[:, 0],
        "lidar_y": lidar[:, 1],
        "gps_x": gps[:, 0],
        "gps_y": gps[:, 1],
        "accel_x": accel[:, 0],
        "accel_y": accel[:, 1],
        "true_x": pose[:, 0],
        "true_y": pose[:, 1],
        "true_yaw": pose[:, 2],
    }
    return data, scenario


def simulate_episode(cfg: SimConfig | None = None, seed: int = 0) -> Episode:
    """A simulated :class:`Episode` of the seed scenario, deterministic per ``seed``."""
    cfg = cfg or SimConfig()
    data, scenario = simulate_table(cfg, seed)
    return episode_from_table(
        data, scenario, name=f"sim-seed{seed}", source=f"simulator(seed={seed})"
    )
