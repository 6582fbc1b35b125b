"""Simulator of the seed scenario: a robot driving a square around one pylon.

Recommended import: ``from datasets import simulate``.

The robot drives the square at ``dt`` = 0.1 s: on each side it speeds up, cruises with a
varying speed, slows down and stops; at each corner it turns on the spot while stopped. The
path wanders sideways by a few centimetres, so the truth is not exactly the expected square.

How it drives is the ``profile``:

* ``"varied"`` (default): the trajectory itself is drawn from the seed (its own stream,
  independent of the sensor noise), within the lab's envelope: a wait before it starts, each
  side's share of the run, how fast it accelerates, the amplitude, rate and phase of its cruise
  speed, where on a side it stops and for how long, the lateral wander's amplitude, rate and
  phase, how long each corner turn takes. Two seeds give two different true paths, so nothing
  but the measurements tells a filter where the robot was.
* ``"fixed"``: the lab's one scripted run: it starts at once, every side takes the same time,
  every corner ``corner_time`` s, the same speed ripple on every side, one extra stop half-way
  along side 2, the same wander. The bundled default dataset is this profile with seed 0.

The ``layout`` is the map: ``"fixed"`` is the clockwise ``side`` m square from the origin
facing east, ``(0,0) -> (10,0) -> (10,-10) -> (0,-10) -> (0,0)``, the pylon at its centre;
``"varied"`` also draws the start corner, the direction (clockwise or not), the square's size
(within 20% of ``side``) and the pylon's position (within 15% of the side from the centre). The
scenario (landmark, expected path, start pose) follows the layout. Sensors:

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

#: Values of ``SimConfig.profile`` and ``SimConfig.layout``.
PROFILES = ("fixed", "varied")
#: Shortest time (s) a varied run drives along one side (its stops and ramps must fit).
MIN_SIDE_TIME = 4.2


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
    #: Optional kidnapping: at this step the robot is teleported by ``kidnap_offset`` (m); the
    #: truth, lidar and GPS follow the teleported robot, the compass is unaffected.
    kidnap_step: int | None = None
    kidnap_offset: tuple[float, float] = (0.0, 0.0)
    #: Probability per step that the lidar reports a wrong detection (an outlier) instead of
    #: the pylon: the true reading displaced by a distance uniform in ``lidar_outlier_range``
    #: (m) in a uniform direction. 0 (default) draws nothing, so other files stay bit for bit.
    lidar_outlier: float = 0.0
    lidar_outlier_range: tuple[float, float] = (1.0, 5.0)
    #: How the robot drives: ``"varied"`` (drawn from the seed) or ``"fixed"`` (the lab's one
    #: scripted run, as in the bundled default dataset). See the module docstring.
    profile: str = "varied"
    #: The map: ``"fixed"`` (clockwise from the origin, pylon at the centre) or ``"varied"``
    #: (start corner, direction, size and pylon position drawn from the seed).
    layout: str = "fixed"

    def __post_init__(self) -> None:
        for name in ("profile", "layout"):
            if getattr(self, name) not in PROFILES:
                raise DatasetError(
                    f"simulator: {name} must be one of {', '.join(PROFILES)}, "
                    f"got {getattr(self, name)!r}"
                )
        if self.n_steps < 20:
            raise DatasetError(f"simulator: n_steps must be >= 20, got {self.n_steps}")
        if not self.dt > 0:
            raise DatasetError(f"simulator: dt must be > 0, got {self.dt}")
        for name in ("compass_sigma", "lidar_sigma", "gps_sigma", "wander", "corner_time"):
            if getattr(self, name) < 0:
                raise DatasetError(f"simulator: {name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.lidar_miss < 1:
            raise DatasetError(f"simulator: lidar_miss must be in [0, 1), got {self.lidar_miss}")
        if not self.side > 0:
            raise DatasetError(f"simulator: side must be > 0 m, got {self.side}")
        if self.kidnap_step is not None and not 1 <= self.kidnap_step < self.n_steps:
            raise DatasetError(
                f"simulator: kidnap_step must be in [1, {self.n_steps - 1}] or null, "
                f"got {self.kidnap_step}"
            )
        if len(self.kidnap_offset) != 2 or not all(np.isfinite(self.kidnap_offset)):
            raise DatasetError(
                f"simulator: kidnap_offset must be [dx, dy], got {self.kidnap_offset}"
            )
        if not 0 <= self.lidar_outlier <= 1:
            raise DatasetError(
                f"simulator: lidar_outlier must be in [0, 1], got {self.lidar_outlier}"
            )
        lo, hi = self.lidar_outlier_range
        if not 0 <= lo <= hi:
            raise DatasetError(
                f"simulator: lidar_outlier_range must be [min, max] with 0 <= min <= max, "
                f"got {self.lidar_outlier_range}"
            )


def _side_speed(tau: FloatArray, duration: float, extra_stop: bool) -> FloatArray:
    """Unnormalised speed profile along one side: ramps, a varying cruise, optional mid stop."""
    ramp = np.clip(np.minimum(tau, duration - tau) / 1.5, 0.0, 1.0)
    v = ramp * (1.0 + 0.15 * np.sin(2.0 * np.pi * 3.0 * tau / duration))
    if extra_stop:
        mid = np.abs(tau - duration / 2.0)
        v = v * np.clip((mid - 0.75) / 1.5, 0.0, 1.0)
    return np.asarray(v)


def _fixed_truth(cfg: SimConfig) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The lab's scripted run on the fixed layout (the bundled default dataset, bit for bit)."""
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


@dataclass(frozen=True, kw_only=True)
class Layout:
    """The map of one run: the square's corners in the order driven and the pylon."""

    side: float
    route: FloatArray  #: (5, 2) corners in driving order, closed (last = first)
    landmark: FloatArray  #: (2,) pylon position, m

    @property
    def headings(self) -> FloatArray:
        """(4,) heading of each side (rad)."""
        d = np.diff(self.route, axis=0)
        return np.asarray(np.arctan2(d[:, 1], d[:, 0]))

    @property
    def turn(self) -> float:
        """-1 when every corner is a right turn (clockwise), +1 when a left turn."""
        d = np.diff(self.route, axis=0)
        cross = d[0, 0] * d[1, 1] - d[0, 1] * d[1, 0]
        return -1.0 if cross < 0 else 1.0

    @property
    def start_pose(self) -> FloatArray:
        return np.array([self.route[0, 0], self.route[0, 1], float(wrap_angle(self.headings[0]))])

    def scenario(self) -> Scenario:
        return Scenario(
            landmarks=self.landmark.reshape(1, 2),
            expected_path=self.route.copy(),
            start_pose=self.start_pose,
        )


@dataclass(frozen=True, kw_only=True)
class DrivePlan:
    """How the robot drives one run (times in s; one row per side of the square)."""

    start_wait: float  #: standing still at the start corner before it drives off
    side_times: FloatArray  #: (4,) time driving each side
    corner_times: FloatArray  #: (4,) time turning on the spot at the end of each side
    ramps: FloatArray  #: (4,) time to reach cruise speed (and to stop) on each side
    ripple: FloatArray  #: (4, 3) cruise speed ripple: relative amplitude, cycles, phase (rad)
    stops: FloatArray  #: (4, 3) a stop: centre (fraction of the side's time), half-length, ramp
    wander: FloatArray  #: (4, 3) lateral wander: amplitude (m), half-waves per side, phase


def _layout(cfg: SimConfig, seed: int) -> Layout:
    unit = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]])
    if cfg.layout == "fixed":
        side = cfg.side
        order = [0, 1, 2, 3, 0]
        landmark = np.array([side / 2, -side / 2])
    else:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7A11, 0]))
        side = cfg.side * float(rng.uniform(0.8, 1.2))
        start = int(rng.integers(4))
        step = 1 if rng.random() < 0.5 else -1
        order = [(start + step * i) % 4 for i in range(5)]
        landmark = np.array([side / 2, -side / 2]) + side * rng.uniform(-0.15, 0.15, 2)
    return Layout(side=side, route=unit[order] * side, landmark=landmark)


def fixed_plan(cfg: SimConfig) -> DrivePlan:
    """The lab's scripted run as a :class:`DrivePlan` (what ``profile="fixed"`` drives)."""
    side_time = cfg.n_steps * cfg.dt / 4.0 - cfg.corner_time
    no_stop, mid_stop = [0.5, 0.0, 1.5], [0.5, 0.75, 1.5]
    return DrivePlan(
        start_wait=0.0,
        side_times=np.full(4, side_time),
        corner_times=np.full(4, cfg.corner_time),
        ramps=np.full(4, 1.5),
        ripple=np.tile([0.15, 3.0, 0.0], (4, 1)),
        stops=np.array([no_stop, mid_stop, no_stop, no_stop]),
        wander=np.tile([cfg.wander, 3.0, 0.0], (4, 1)),
    )


def drive_plan(cfg: SimConfig, seed: int) -> DrivePlan:
    """The run's :class:`DrivePlan`: :func:`fixed_plan`, or drawn from ``seed`` (own stream)."""
    if cfg.profile == "fixed":
        return fixed_plan(cfg)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7A11, 1]))
    total = cfg.n_steps * cfg.dt
    start_wait = float(rng.uniform(1.5, 4.0))
    corner_times = cfg.corner_time * rng.uniform(0.8, 1.2, 4)
    share = rng.uniform(0.9, 1.1, 4)
    # A short run stands still for less: every side gets at least MIN_SIDE_TIME s of driving.
    still = start_wait + float(np.sum(corner_times))
    needed = MIN_SIDE_TIME * float(np.sum(share) / np.min(share))
    if total - still < needed:
        squeeze = (total - needed) / still
        if squeeze <= 0:
            raise DatasetError(
                "simulator: too few steps for the corners; raise n_steps or lower corner_time"
            )
        start_wait, corner_times = start_wait * squeeze, corner_times * squeeze
    moving = total - start_wait - float(np.sum(corner_times))
    side_times = moving * share / np.sum(share)
    # A short run scales its ramps and stops down with its sides (a 20 s side: full size).
    shrink = np.minimum(1.0, side_times / 20.0)
    ramps = rng.uniform(1.0, 2.5, 4) * shrink
    ripple = np.column_stack(
        [rng.uniform(0.05, 0.2, 4), rng.uniform(1.5, 4.5, 4), rng.uniform(0, 2 * np.pi, 4)]
    )
    has_stop = rng.random(4) < 0.25
    stops = np.column_stack(
        [
            rng.uniform(0.3, 0.7, 4),
            np.where(has_stop, rng.uniform(0.25, 0.75, 4) * shrink, 0.0),
            rng.uniform(1.0, 2.0, 4) * shrink,
        ]
    )
    wander = np.column_stack(
        [
            cfg.wander * rng.uniform(0.4, 2.0, 4),
            rng.uniform(1.0, 4.0, 4),
            rng.uniform(0, 2 * np.pi, 4),
        ]
    )
    return DrivePlan(
        start_wait=start_wait,
        side_times=side_times,
        corner_times=corner_times,
        ramps=ramps,
        ripple=ripple,
        stops=stops,
        wander=wander,
    )


def _plan_speed(tau: FloatArray, duration: float, plan: DrivePlan, i: int) -> FloatArray:
    """Unnormalised speed along side ``i``: ramps, the cruise ripple, the optional stop."""
    amp, cycles, phase = plan.ripple[i]
    ramp = np.clip(np.minimum(tau, duration - tau) / plan.ramps[i], 0.0, 1.0)
    v = ramp * (1.0 + amp * np.sin(2.0 * np.pi * cycles * tau / duration + phase))
    centre, half, stop_ramp = plan.stops[i]
    if half > 0:
        mid = np.abs(tau - centre * duration)
        v = v * np.clip((mid - half) / stop_ramp, 0.0, 1.0)
    return np.asarray(v)


def planned_truth(
    cfg: SimConfig, plan: DrivePlan, layout: Layout
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Truth ``t (T,)``, pose ``(T, 3)`` and body-frame speed ``(T,)`` of a plan on a layout."""
    n, dt = cfg.n_steps, cfg.dt
    if np.min(plan.side_times) <= 4.0:
        raise DatasetError(
            "simulator: too few steps for the corners; raise n_steps or lower corner_time"
        )
    t = np.arange(n) * dt
    pose = np.zeros((n, 3))
    speed = np.zeros(n)
    headings, turn, side = layout.headings, layout.turn, layout.side
    pose[:, :2] = layout.route[0]
    pose[:, 2] = headings[0]
    begin = plan.start_wait
    for i in range(4):
        dur, corner = float(plan.side_times[i]), float(plan.corner_times[i])
        a, b = layout.route[i], layout.route[i + 1]
        direction = (b - a) / side
        normal = np.array([-direction[1], direction[0]])
        fine = np.linspace(0.0, dur, 2001)
        profile = _plan_speed(fine, dur, plan, i)
        cum = np.concatenate([[0.0], np.cumsum((profile[1:] + profile[:-1]) / 2 * np.diff(fine))])
        scale = side / cum[-1]
        moving = (t >= begin) & (t < begin + dur)
        tau = t[moving] - begin
        dist = np.interp(tau, fine, cum) * scale
        amp, rate, phase = plan.wander[i]
        lateral = amp * np.sin(np.pi * dist / side) * np.sin(rate * np.pi * dist / side + phase)
        pose[moving, :2] = a + direction * dist[:, None] + normal * lateral[:, None]
        pose[moving, 2] = headings[i]
        speed[moving] = np.interp(tau, fine, profile) * scale
        turning = t >= begin + dur
        frac = np.clip((t[turning] - begin - dur) / corner, 0.0, 1.0)
        pose[turning, :2] = b
        pose[turning, 2] = headings[i] + turn * frac * np.pi / 2
        speed[turning] = 0.0
        begin += dur + corner
    pose[:, 2] = wrap_angle(pose[:, 2])
    return np.asarray(t, dtype=np.float64), pose, speed


def simulate_truth(cfg: SimConfig, seed: int = 0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Truth ``t (T,)``, pose ``(T, 3)`` and body-frame speed ``(T,)`` of run ``seed``."""
    if cfg.profile == "fixed" and cfg.layout == "fixed":
        return _fixed_truth(cfg)
    return planned_truth(cfg, drive_plan(cfg, seed), _layout(cfg, seed))


def simulate_table(cfg: SimConfig, seed: int) -> tuple[dict[str, FloatArray], Scenario]:
    """Simulated sensor columns in the CSV format (with truth) and the seed scenario."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    layout = _layout(cfg, seed)
    scenario = Scenario.seed() if cfg.layout == "fixed" and cfg.side == 10.0 else layout.scenario()
    t, pose, speed = simulate_truth(cfg, seed)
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
    if cfg.lidar_outlier > 0:
        # Drawn last, from the same stream: every other column is as without outliers.
        wrong = (rng.random(n) < cfg.lidar_outlier) & ~miss
        dist = rng.uniform(*cfg.lidar_outlier_range, size=n)
        angle_o = rng.uniform(-np.pi, np.pi, size=n)
        shift = dist[:, None] * np.column_stack([np.cos(angle_o), np.sin(angle_o)])
        lidar[wrong] += shift[wrong]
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
