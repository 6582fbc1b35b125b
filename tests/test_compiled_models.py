"""Every built-in model's kernel against its numpy maths: the compiled and the numpy filter,
fed the same draws, give the same particles, weights, estimates and covariances, step by
step, for each combination of models the presets use and for the likelihood wrappers.

Each combination is one compiled specialisation (cached on disk after the first run), so the
cases are chosen to cover every kernel with as few combinations as possible."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from datasets.types import Episode
from estimators import ParticleFilter, Prior, resampling
from estimators import extraction as ex
from estimators.compiled import compiled_support, make_particle_filter
from estimators.compiled.filter import CompiledParticleFilter
from models import (
    IMU_STATE_SPACE,
    SPEED_STATE_SPACE,
    ImuAccelMotion,
    LidarFrameMeasurement,
    SeedMotion,
    SeedPylonMeasurement,
    SpeedStateMotion,
)
from models.errors import ModelError
from models.odometry import UnicycleOdometry
from models.range_bearing import RangeBearingMeasurement
from models.robust import RobustMeasurement
from tests.test_compiled import compare_pair, steps_of

LANDMARKS = ((4.0, 0.0), (0.0, 5.0), (-3.0, -2.0), (6.0, 6.0))
KNOWN = Prior(kind="known", pose=np.array([0.0, 0.0, 0.3]))


def pylon_prior(ep: Episode) -> Prior:
    assert ep.truth is not None
    return Prior(kind="known", pose=np.asarray(ep.truth[0], dtype=np.float64))


def odometry_steps(n_steps: int, seed: int) -> list[tuple[float, Any, np.ndarray]]:
    """A unicycle driving arcs: per step 1-4 odometry segments [dt, v, w] and 0-3 landmark rows
    [index, range, bearing] from the true pose (noisy), one step with none."""
    rng = np.random.default_rng(seed)
    model = UnicycleOdometry()
    pose = KNOWN.pose[None, :].copy()
    lm = np.asarray(LANDMARKS)
    steps = []
    for k in range(n_steps):
        k_seg = int(rng.integers(1, 5))
        seg = np.column_stack(
            [
                np.full(k_seg, 0.05),
                np.full(k_seg, rng.uniform(0.2, 0.6)),
                np.full(k_seg, rng.uniform(-0.5, 0.5)),
            ]
        )
        pose = model.mean(pose, seg, float(seg[:, 0].sum()))
        ids = rng.choice(len(lm), size=0 if k == 2 else rng.integers(1, 4), replace=False)
        d = lm[ids] - pose[0, :2]
        rows = np.column_stack(
            [
                ids.astype(float),
                np.hypot(d[:, 0], d[:, 1]) + 0.05 * rng.standard_normal(len(ids)),
                np.arctan2(d[:, 1], d[:, 0]) - pose[0, 2] + 0.02 * rng.standard_normal(len(ids)),
            ]
        )
        steps.append((float(seg[:, 0].sum()), seg, rows.reshape(-1, 3)))
    return steps


def pair(motion: Any, measurement: Any, n: int, **kw: Any) -> tuple[Any, Any]:
    pc = make_particle_filter(
        motion=motion, measurement=measurement, num_particles=n, compiled=True, **kw
    )
    pn = make_particle_filter(
        motion=motion, measurement=measurement, num_particles=n, compiled=False, **kw
    )
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    return pc, pn


def test_speed_state_with_lidar_frame(short_episode: Episode) -> None:
    """experiment=speed_lidar's models (4-D state, yaw observed by the lidar), weighted mean."""
    meas = LidarFrameMeasurement(sigma=0.05, state_space=SPEED_STATE_SPACE)
    pc, pn = pair(SpeedStateMotion(), meas, 3000, extractor=ex.mean)
    compare_pair(pc, pn, steps_of(short_episode, 8), "multinomial", pylon_prior(short_episode))


def test_imu_accel_with_the_seed_measurement(short_episode: Episode) -> None:
    """experiment=lab3_ekf's models (7-D state, two angles, fixed dt), systematic."""
    motion = ImuAccelMotion(fixed_dt=0.1)
    meas = SeedPylonMeasurement(sigma=0.1, state_space=IMU_STATE_SPACE)
    pc, pn = pair(motion, meas, 2500, resampler=resampling.systematic, extractor=ex.mean)
    compare_pair(pc, pn, steps_of(short_episode, 8), "systematic", pylon_prior(short_episode))


@pytest.mark.parametrize(
    "motion", [UnicycleOdometry(), UnicycleOdometry(scale_v=0.94, scale_w=1.1)], ids=["1", "scaled"]
)
def test_unicycle_with_range_bearing(motion: UnicycleOdometry) -> None:
    """experiment=mrclam's models: odometry segments, several identified landmarks a step, the
    model's own outlier mixture, resampling when ESS < N/2; the odometry's scale factors."""
    meas = RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.05)
    pc, pn = pair(
        motion,
        meas,
        2100,
        resampler=resampling.systematic,
        extractor=ex.mean,
        resample_threshold=0.5,
    )
    compare_pair(pc, pn, odometry_steps(10, 1), "systematic", KNOWN)


def test_mixture_likelihood() -> None:
    """likelihood=mixture on range-bearing (its own mixture off), residual resampling."""
    meas = RobustMeasurement(
        base=RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.0), kind="mixture"
    )
    pc, pn = pair(UnicycleOdometry(), meas, 600, resampler=resampling.residual, extractor=ex.mean)
    compare_pair(pc, pn, odometry_steps(8, 2), "residual", KNOWN)


def test_student_t_likelihood(short_episode: Episode) -> None:
    """likelihood=student_t on the seed's models, stratified resampling, max weight."""
    meas = RobustMeasurement(base=SeedPylonMeasurement(sigma=0.1), kind="student_t", dof=3.0)
    pc, pn = pair(SeedMotion(mean_speed=0.4), meas, 2100, resampler=resampling.stratified)
    compare_pair(pc, pn, steps_of(short_episode, 6), "stratified", pylon_prior(short_episode))


def test_a_users_own_kernel(short_episode: Episode, monkeypatch: pytest.MonkeyPatch) -> None:
    """examples/my_kernels.py: a user-written model with its own registered kernel runs on the
    compiled path and equals its numpy maths fed the same draws."""
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "examples"))
    from my_kernels import CompiledGaussianSpeedMotion

    motion = CompiledGaussianSpeedMotion(mean_speed=0.4, sigma_speed=0.1)
    pc, pn = pair(motion, SeedPylonMeasurement(sigma=0.1), 700, extractor=ex.mean)
    compare_pair(pc, pn, steps_of(short_episode, 5), "multinomial", pylon_prior(short_episode))


def test_parts_without_kernels_take_the_numpy_path() -> None:
    class Drift(UnicycleOdometry):
        def sample(self, states: Any, control: Any, dt: float, rng: Any) -> Any:
            return super().sample(states, control, dt, rng) + 0.0

    meas = RangeBearingMeasurement(landmarks=LANDMARKS)
    assert compiled_support(Drift(), meas, resampling.systematic, ex.mean) == "motion model Drift"
    # A state space the kernel does not lay out, and two models on different state spaces.
    speed_pylon = SeedPylonMeasurement(state_space=SPEED_STATE_SPACE)
    assert "state space" in str(
        compiled_support(SeedMotion(mean_speed=0.4), speed_pylon, resampling.systematic, ex.mean)
    )
    auto = make_particle_filter(motion=Drift(), measurement=meas, num_particles=10)
    assert isinstance(auto, ParticleFilter)


def test_a_bad_landmark_index_is_one_clear_error() -> None:
    pf = make_particle_filter(
        motion=UnicycleOdometry(),
        measurement=RangeBearingMeasurement(landmarks=LANDMARKS),
        num_particles=50,
        compiled=True,
    )
    pf.reset(KNOWN, np.random.default_rng(0))
    with pytest.raises(ModelError, match=r"landmark index 7\.0 is not in 0\.\.3"):
        pf.step(0.1, np.array([[0.1, 0.3, 0.0]]), np.array([[7.0, 2.0, 0.1]]))


def test_records_carry_the_model_parameters() -> None:
    """Hand-checked record values (what the kernels read)."""
    rec = SeedMotion(mean_speed=0.4, sigma_yaw=0.03).motion_kernel()
    assert rec is not None and rec.vmax == pytest.approx(0.8) and rec.sigma_yaw == 0.03
    imu = ImuAccelMotion(accel_var=(4.0, 9.0), yaw_var=0.25).motion_kernel()
    assert imu is not None and (imu.sd_ax, imu.sd_ay, imu.sd_yaw, imu.fixed_dt) == (2, 3, 0.5, 0)
    pylon = SeedPylonMeasurement(sigma=0.5, state_space=IMU_STATE_SPACE).measurement_kernel()
    assert pylon is not None
    assert (pylon.model.ix, pylon.model.iy, pylon.model.icos, pylon.model.isin) == (1, 3, 7, 8)
    assert pylon.model.log_norm == pytest.approx(-math.log(2 * math.pi * 0.25))
    rb = RangeBearingMeasurement(landmarks=LANDMARKS, outlier_prob=0.0).measurement_kernel()
    assert rb is not None and rb.model.log_out == -math.inf
    mix = RobustMeasurement(
        base=SeedPylonMeasurement(sigma=0.1), kind="mixture", outlier_prob=0.2, outlier_radius=2.0
    ).measurement_kernel()
    assert mix is not None
    assert mix.likelihood.log_keep == pytest.approx(math.log(0.8))
    assert mix.likelihood.log_out == pytest.approx(math.log(0.2 / (math.pi * 4.0)))


@pytest.mark.parametrize(
    ("motion", "control", "reads"),
    [
        (SeedMotion(mean_speed=0.4), [[0.3]], [0, 1, 3, 4]),
        (SpeedStateMotion(), [[0.3]], [0, 1, 3]),
        (ImuAccelMotion(fixed_dt=0.1), [[0.3, 0.5, -0.2]], [0, 1, 2, 3, 4, 5, 6]),
        (UnicycleOdometry(), [[0.05, 0.3, 0.1], [0.05, 0.2, -0.1]], [0, 1, 2, 3, 4]),
    ],
    ids=["seed", "speed_state", "imu_accel", "unicycle"],
)
def test_motion_kernels_read_only_the_rows_the_engine_gathers(
    motion: Any, control: list[list[float]], reads: list[int]
) -> None:
    """After a resampling the engine gathers only the rows of the survivors that the motion
    kernel declares it reads (models.kernels.table): with every other row NaN the kernel
    writes the same particles, bit for bit."""
    from estimators.compiled import dispatch
    from models.kernels import table

    rec = motion.motion_kernel()
    entry = table.MOTION[type(rec)]
    rows = motion.state_space.dim + 2
    gathered = dispatch.gather_rows(rec, rows)
    assert gathered.tolist() == reads
    rng = np.random.default_rng(3)
    m = 37
    src = rng.normal(size=(rows, m))
    masked = np.full_like(src, np.nan)
    masked[gathered] = src[gathered]
    u = rng.random((entry.uniforms, m))
    z = rng.normal(size=(entry.normals, m))
    sv = np.zeros(table.STEP_VALUES)
    entry.prepare(rec, np.array(control), 0.1, sv)
    full, part = np.empty_like(src), np.empty_like(src)
    entry.sample(rec, sv, src, 0, full, 0, m, u, z)
    entry.sample(rec, sv, masked, 0, part, 0, m, u, z)
    assert np.isfinite(full).all()
    np.testing.assert_array_equal(part, full)
