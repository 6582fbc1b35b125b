"""KLD-sampling: the bound's formula, counts that follow the belief's spread between the set
bounds, and the per-step count in steps.csv and metrics.json."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2

from estimators.base import Prior
from estimators.kld import KLDSampling, kld_bound
from estimators.particle_filter import ParticleFilter
from estimators.regularisation import Regularisation
from models.base import POSE_SPACE
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement
from models.motion import SpeedStateMotion


def test_bound_matches_fox_formula_and_the_chi_square_quantile() -> None:
    # k = 10, epsilon 0.05, delta 0.01: z = 2.3263; a = 2/81.
    z = 2.3263478740408408
    a = 2 / 81
    expected = math.ceil(9 / 0.1 * (1 - a + math.sqrt(a) * z) ** 3)
    assert kld_bound(10, 0.05, 0.01) == expected
    # Wilson-Hilferty: the bound is chi2_{k-1}(1 - delta) / (2 epsilon) within 1 % for k >= 10.
    for k in (10, 100, 1000):
        exact = chi2.ppf(0.99, k - 1) / 0.1
        assert kld_bound(k, 0.05, 0.01) == pytest.approx(exact, rel=0.01)
    assert kld_bound(1, 0.05, 0.01) == 1
    assert kld_bound(200, 0.05, 0.01) > kld_bound(20, 0.05, 0.01)


def test_spread_belief_keeps_more_particles_than_a_converged_one() -> None:
    rng = np.random.default_rng(0)
    kld = KLDSampling(min_particles=50, max_particles=5000)
    w = np.full(5000, 1 / 5000)
    spread = np.column_stack([rng.uniform(-5, 5, 5000), rng.uniform(-5, 5, 5000), np.zeros(5000)])
    tight = 0.02 * rng.standard_normal((5000, 3))
    n_spread = len(kld.resample(rng, spread, w, POSE_SPACE))
    n_tight = len(kld.resample(rng, tight, w, POSE_SPACE))
    assert n_spread == 5000  # 10 m x 10 m in 10 cm bins: the bound exceeds the maximum
    assert 50 <= n_tight < 500
    # The tight cloud occupies about 64 bins (4 x 4 x 4): the count is the bound for those.
    k = len({tuple(b) for b in kld.bins(tight, POSE_SPACE).tolist()})
    assert n_tight <= kld_bound(k, 0.05, 0.01) + kld.batch


def test_invalid_settings_are_rejected() -> None:
    with pytest.raises(EstimationError, match="min_particles"):
        KLDSampling(min_particles=10, max_particles=5)
    with pytest.raises(EstimationError, match="bin_size"):
        KLDSampling(bin_size=(0.1, 0.0, 0.1))
    with pytest.raises(EstimationError, match="delta"):
        KLDSampling(delta=1.0)


def test_pf_count_shrinks_as_it_converges() -> None:
    """An unknown start over a 4 m box and a 30 cm lidar: the first resampling keeps over 1000
    particles; after 40 readings the count is under half of that; every count within bounds."""
    motion = SpeedStateMotion(sigma_speed=0.05, sigma_pos=0.01)
    meas = LidarFrameMeasurement(landmark=(0.0, 5.0), sigma=0.3, state_space=motion.state_space)
    kld = KLDSampling(min_particles=100, max_particles=2000, bin_size=(0.25, 0.25, 0.25))
    pf = ParticleFilter(
        motion=motion,
        measurement=meas,
        num_particles=2000,
        compiled=False,
        kld=kld,
        regularisation=Regularisation(),
    )
    rng = np.random.default_rng(3)
    pf.reset(Prior(kind="unknown", pose=np.zeros(3), box=(-2.0, 2.0, -2.0, 2.0)), rng)
    truth = np.array([[0.5, 0.5, 0.0, 0.0]])
    counts = []
    for _ in range(40):
        z = meas.predict(truth, None) + 0.3 * rng.standard_normal((1, 2))
        counts.append(pf.step(0.1, np.zeros(3), z).particle_count)
    assert all(100 <= c <= 2000 for c in counts)
    assert counts[0] > 1000 and counts[-1] < counts[0] / 2
    assert len(pf.particles) == counts[-1]


def test_an_unknown_start_begins_with_the_most_particles() -> None:
    """With KLD-sampling between 100 and 3000 and 500 configured particles, an unknown start
    (a prior over the whole box) begins with 3000 particles, a known one with 500; without
    KLD-sampling an unknown start keeps the configured 500."""
    motion = SpeedStateMotion()
    meas = LidarFrameMeasurement(landmark=(0.0, 5.0), state_space=motion.state_space)
    box = (-2.0, 2.0, -2.0, 2.0)
    for kld, kind, expected in [
        (KLDSampling(min_particles=100, max_particles=3000), "unknown", 3000),
        (KLDSampling(min_particles=100, max_particles=3000), "known", 500),
        (None, "unknown", 500),
    ]:
        pf = ParticleFilter(
            motion=motion, measurement=meas, num_particles=500, compiled=False, kld=kld
        )
        pf.reset(Prior(kind=kind, pose=np.zeros(3), box=box), np.random.default_rng(0))
        assert pf.particles.shape == (expected, 4)
        assert pf.snapshot().weights.sum() == pytest.approx(1.0)


def test_steps_csv_and_metrics_report_the_count(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from eval.robustness import compose
    from eval.runner import run

    cfg = compose(
        [
            "experiment=speed_lidar",
            "estimator=pf",
            "dataset=sim",
            "dataset.n_steps=300",
            "particles=800",
            "pf.kld.enabled=true",
            "pf.kld.min_particles=60",
            "output.plots=false",
        ]
    )
    result = run(cfg, tmp_path)
    steps = pd.read_csv(tmp_path / "steps.csv")
    counts = steps["particle_count"].to_numpy()
    assert counts.min() >= 60 and counts.max() <= 800
    assert counts.min() < counts.max()
    assert result.metrics["mean_particle_count"] == pytest.approx(counts.mean())
