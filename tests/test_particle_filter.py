"""The seed PF: determinism, the report's qualitative results, degenerate weights."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from datasets.types import Episode
from estimators import ParticleFilter, Prior, run_filter
from estimators.run import FilterResult
from eval import metrics, wiring
from eval.runner import make_rng
from models import SeedMotion, SeedPylonMeasurement


def seed_cfg(particles: int, **over: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": particles,
        "resample_threshold": None,
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
    }
    cfg.update(over)
    return cfg


def run_pf(ep: Episode, particles: int, start: str, seed: int) -> FilterResult:
    est = wiring.build_estimator(seed_cfg(particles), ep)
    prior = wiring.build_prior({"kind": start}, ep)
    return run_filter(
        est,
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=prior,
        rng=make_rng(seed),
    )


def path_rmse(ep: Episode, fr: FilterResult) -> float:
    return metrics.rmse(metrics.path_error(fr.means, ep.scenario.expected_path))


def test_same_seed_same_numbers(short_episode: Episode) -> None:
    a = run_pf(short_episode, 200, "unknown", 11)
    b = run_pf(short_episode, 200, "unknown", 11)
    c = run_pf(short_episode, 200, "unknown", 12)
    np.testing.assert_array_equal(a.means, b.means)
    assert not np.array_equal(a.means, c.means)


def test_known_start_10_particles_under_half_a_metre(full_episode: Episode) -> None:
    # The report: "with a known starting location, often 10 particles ... less than 0.5 m RMSE".
    values = [path_rmse(full_episode, run_pf(full_episode, 10, "known", s)) for s in range(4)]
    assert max(values) < 0.5, values


def test_unknown_start_1000_particles_under_0_3(full_episode: Episode) -> None:
    values = [path_rmse(full_episode, run_pf(full_episode, 1000, "unknown", s)) for s in range(3)]
    assert max(values) < 0.3, values
    # And it tracks the truth, not only the square.
    fr = run_pf(full_episode, 1000, "unknown", 0)
    assert full_episode.truth is not None
    assert metrics.rmse(metrics.ate(fr.means, full_episode.truth)) < 0.3


def test_known_start_beats_unknown_at_few_particles(full_episode: Episode) -> None:
    known = np.mean(
        [path_rmse(full_episode, run_pf(full_episode, 20, "known", s)) for s in range(4)]
    )
    unknown = np.mean(
        [path_rmse(full_episode, run_pf(full_episode, 20, "unknown", s)) for s in range(4)]
    )
    assert known < unknown, (known, unknown)


def test_resamples_only_after_updates_and_ess_in_bounds(short_episode: Episode) -> None:
    fr = run_pf(short_episode, 100, "known", 0)
    assert np.array_equal(fr.resampled, fr.updated)
    missed = np.array([len(m) == 0 for m in short_episode.measurements])
    assert missed.any() and not fr.updated[missed].any()
    assert np.all((fr.ess >= 1 - 1e-9) & (fr.ess <= 100 + 1e-9))


class _Hopeless(SeedPylonMeasurement):
    """Every particle gets -inf: the update must be dropped and counted, not divide by zero."""

    def log_likelihood(self, rows: np.ndarray, states: np.ndarray) -> np.ndarray:
        return np.full(states.shape[0], -np.inf)


def test_all_minus_inf_weights_do_not_crash(short_episode: Episode) -> None:
    pf = ParticleFilter(
        motion=SeedMotion(mean_speed=0.4), measurement=_Hopeless(), num_particles=50
    )
    prior = Prior(kind="known", pose=np.zeros(3))
    fr = run_filter(
        pf,
        t=short_episode.t,
        dt=short_episode.dt,
        controls=short_episode.controls,
        measurements=short_episode.measurements,
        prior=prior,
        rng=make_rng(0),
    )
    assert np.all(np.isfinite(fr.means))
    n_meas = sum(len(m) > 0 for m in short_episode.measurements)
    assert int(fr.recovered.sum()) == n_meas
    assert not fr.updated.any()


def test_rejects_bad_settings() -> None:
    from models.errors import EstimationError

    with pytest.raises(EstimationError, match="particles"):
        ParticleFilter(
            motion=SeedMotion(mean_speed=0.4), measurement=SeedPylonMeasurement(), num_particles=0
        )
    with pytest.raises(EstimationError, match="resample_threshold"):
        ParticleFilter(
            motion=SeedMotion(mean_speed=0.4),
            measurement=SeedPylonMeasurement(),
            num_particles=5,
            resample_threshold=1.5,
        )
