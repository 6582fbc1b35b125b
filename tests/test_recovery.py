"""Degenerate filters: all log-weights -inf or NaN never crash or divide by zero; the PF recovers
(re-spread, augmented MCL) and counts every recovery in metrics.json and steps.csv."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from datasets.simulate import SimConfig, simulate_episode
from datasets.types import Episode
from estimators import ParticleFilter, Prior, run_filter
from estimators.recovery import Recovery, Region
from eval import metrics, wiring
from eval.runner import make_rng, run
from models import POSE_SPACE, SeedMotion, SeedPylonMeasurement
from models.errors import EstimationError


class _Hopeless(SeedPylonMeasurement):
    """Every particle gets -inf, whatever it does."""

    def log_likelihood(self, rows: np.ndarray, states: np.ndarray) -> np.ndarray:
        return np.full(states.shape[0], -np.inf)


class _NaNModel(SeedPylonMeasurement):
    """A model that returns NaN (a numerical accident)."""

    def log_likelihood(self, rows: np.ndarray, states: np.ndarray) -> np.ndarray:
        return np.full(states.shape[0], np.nan)


class _Gated(SeedPylonMeasurement):
    """The seed's Gaussian truncated at ``gate`` m: a likelihood with bounded support, so a
    measurement far from every particle gives all log-weights -inf."""

    gate: float = 1.0

    def log_likelihood(self, rows: np.ndarray, states: np.ndarray) -> np.ndarray:
        ll = super().log_likelihood(rows, states)
        total = np.zeros(states.shape[0])
        for row in np.atleast_2d(rows):
            r = self.observed(row, states) - self.predict(states, row)
            total[np.hypot(r[:, 0], r[:, 1]) > self.gate] = -np.inf
        return np.asarray(ll + total)


def _run(ep: Episode, pf: ParticleFilter, prior: Prior, seed: int = 0) -> Any:
    return run_filter(
        pf,
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=prior,
        rng=make_rng(seed),
        snapshot_every=0,
    )


def _region(ep: Episode) -> Region:
    return Region.around(np.concatenate([ep.scenario.expected_path, ep.scenario.landmarks]), 1.0)


def _speed(ep: Episode) -> float:
    return ep.scenario.path_length / (ep.n_steps * ep.nominal_dt)


@pytest.mark.parametrize("model", [_Hopeless(), _NaNModel()], ids=["minus-inf", "nan"])
@pytest.mark.parametrize("strategy", ["none", "respread", "augmented"])
def test_hopeless_weights_never_crash_and_are_counted(
    short_episode: Episode, model: SeedPylonMeasurement, strategy: str
) -> None:
    recovery = wiring.build_recovery({"name": strategy}, short_episode.scenario.expected_path)
    pf = ParticleFilter(
        motion=SeedMotion(mean_speed=_speed(short_episode)),
        measurement=model,
        num_particles=50,
        recovery=recovery,
    )
    fr = _run(short_episode, pf, Prior(kind="known", pose=np.zeros(3)))
    assert np.all(np.isfinite(fr.means)) and np.all(np.isfinite(fr.covs))
    assert np.all((fr.ess >= 1 - 1e-9) & (fr.ess <= 50 + 1e-9))
    n_meas = sum(len(m) > 0 for m in short_episode.measurements)
    # Every measured step is degenerate, counted once; no update can succeed.
    assert int(fr.recovered.sum()) == n_meas
    assert not fr.updated.any() and not fr.resampled.any()
    assert np.isnan(fr.log_likelihood).all()


def test_respread_finds_a_robot_far_from_every_particle(full_episode: Episode) -> None:
    # The prior is 3 m off and the likelihood is gated at 1 m: every update is degenerate until
    # a re-spread particle falls within the gate. Without recovery the filter never updates.
    ep = full_episode
    assert ep.truth is not None
    wrong = Prior(kind="known", pose=np.array([3.0, -2.0, 0.0]))
    results = {}
    for strategy in ("none", "respread"):
        pf = ParticleFilter(
            motion=SeedMotion(mean_speed=_speed(ep)),
            measurement=_Gated(landmark=(5.0, -5.0), sigma=0.1),
            num_particles=500,
            recovery=wiring.build_recovery({"name": strategy}, ep.scenario.expected_path),
        )
        fr = _run(ep, pf, wrong, seed=2)
        err = metrics.ate(fr.means, ep.truth)
        results[strategy] = (fr, err)
    fr, err = results["none"]
    assert not fr.updated.any() and fr.recovered.sum() > 900
    assert metrics.rmse(err[500:]) > 1.5  # lost for good
    fr, err = results["respread"]
    # Measured (seeds 1-3): 1-2 degenerate steps, then tracking; ATE RMSE 0.16-0.20 m over the
    # second half (seed 2: 0.20 m). Without recovery: 2.7-3.3 m.
    assert 1 <= fr.recovered.sum() <= 30
    first_ok = int(np.flatnonzero(fr.updated)[0])
    assert first_ok < 30
    assert metrics.rmse(err[500:]) < 0.3


def test_recoveries_in_metrics_json_and_steps_csv(
    tmp_path: Path,
) -> None:
    gated = {"_target_": f"{_Gated.__module__}.{_Gated.__qualname__}", "name": "gated"}
    cfg: dict[str, Any] = {
        "dataset": {"name": "sim", "seed": 2, "n_steps": 300},
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {**gated, "sigma": 0.1, "landmark": [5.0, -5.0]},
        "resampler": {"name": "systematic"},
        "extractor": {"name": "max_weight"},
        "start": {"kind": "unknown", "margin": 1.0, "yaw_std": 0.0},
        "likelihood": {"name": "gaussian"},
        "recovery": {"name": "respread"},
        "particles": 40,
        "seed": 0,
        "resample_threshold": None,
        "output": {"plots": False, "snapshot_every": 0, "progress": False},
    }
    run(cfg, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    steps = pd.read_csv(tmp_path / "steps.csv")
    assert m["recoveries"] == int(steps["recovered"].sum())
    assert m["recoveries"] > 0  # 40 particles over a 12 x 12 m box, 1 m gate: degenerate at first
    assert np.isfinite(steps[["x", "y", "yaw"]].to_numpy()).all()


# -- the strategy itself -------------------------------------------------------------------


def test_region_and_random_states_are_inside_the_box() -> None:
    region = Region.around(np.array([[0.0, 0.0], [10.0, -10.0]]), 1.0)
    assert (region.xmin, region.xmax, region.ymin, region.ymax) == (-1.0, 11.0, -11.0, 1.0)
    rec = Recovery(region=region, spread=(0.5, 0.5, 0.05))
    rng = np.random.default_rng(0)
    particles = np.zeros((10, 3))
    states = rec.random_states(2000, particles, np.array([0.0, 0.0, 1.0]), POSE_SPACE, rng)
    assert states[:, 0].min() >= -1 and states[:, 0].max() <= 11
    assert states[:, 1].min() >= -11 and states[:, 1].max() <= 1
    # Uniform: mean within 3 standard errors of the centre (std of U(-1, 11) is 12 / sqrt(12)).
    assert abs(states[:, 0].mean() - 5.0) < 3 * (12 / np.sqrt(12)) / np.sqrt(2000)
    assert abs(states[:, 2].mean() - 1.0) < 3 * 0.05 / np.sqrt(2000)
    with pytest.raises(EstimationError, match="non-empty box"):
        Region(xmin=0, xmax=0, ymin=0, ymax=1)


def test_respread_mixes_near_and_uniform_particles_and_reweights() -> None:
    region = Region(xmin=-10, xmax=10, ymin=-10, ymax=10)
    rec = Recovery(region=region, spread=(0.1, 0.1, 0.01), uniform_fraction=0.25)
    rng = np.random.default_rng(1)
    particles = np.tile([2.0, 3.0, 0.0], (400, 1))
    weights = np.full(400, 1 / 400)
    model = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.2)
    # The robot is at (2, 3) facing east: the pylon is at global offset (3, -8).
    from models.frames import global_to_lidar

    row = global_to_lidar(np.array([[3.0, -8.0]]), np.array([0.0]))
    new, lw, updated = rec.degenerate(particles, weights, row, model, POSE_SPACE, rng)
    assert updated and new.shape == (400, 3)
    near = np.hypot(new[:, 0] - 2.0, new[:, 1] - 3.0) < 0.5
    assert near.sum() == 300  # 75 % near the estimate (0.1 m spread), 25 % uniform
    w = np.exp(lw)
    assert w.sum() == pytest.approx(1.0) and w[near].sum() > 0.99
    keep = Recovery(region=region, on_degenerate="keep")
    same, lw_keep, upd = keep.degenerate(particles, weights, row, model, POSE_SPACE, rng)
    assert same is particles and not upd
    np.testing.assert_allclose(np.exp(lw_keep), weights)


def test_augmented_injects_only_on_a_large_drop_after_resampling() -> None:
    region = Region(xmin=0, xmax=1, ymin=0, ymax=1)
    rec = Recovery(region=region, inject=True, min_drop=20.0, inject_fraction=0.5)
    rec.reset()
    rng = np.random.default_rng(3)
    particles = np.full((1000, 3), 50.0)
    est = np.array([50.0, 50.0, 0.0])
    for _ in range(50):  # a steady likelihood: no drop, no injection
        out, injected = rec.after_update(particles, 1.0, True, est, POSE_SPACE, rng)
        assert not injected and out is particles
    assert rec.drop == pytest.approx(0.0)
    # A sudden drop of 300 nats: ll_fast falls by 0.1 * 300 = 30 > 20 on the first step ...
    out, injected = rec.after_update(particles, -299.0, False, est, POSE_SPACE, rng)
    assert rec.drop == pytest.approx(30.0 - 3.0)  # ll_slow fell by 0.01 * 300
    assert not injected  # ... but particles are only replaced right after a resampling
    out, injected = rec.after_update(particles, -299.0, True, est, POSE_SPACE, rng)
    assert injected
    moved = out[:, 0] <= 1.0
    assert 400 < moved.sum() < 600  # each replaced with probability 0.5
    assert (out[~moved] == 50.0).all()
    # A NaN likelihood (a degenerate step) leaves the averages alone.
    drop = rec.drop
    rec.after_update(particles, float("nan"), True, est, POSE_SPACE, rng)
    assert rec.drop == drop
    rec.reset()
    assert np.isnan(rec.drop)


def test_recovery_is_deterministic_per_seed() -> None:
    ep = simulate_episode(SimConfig(n_steps=300, kidnap_step=200, kidnap_offset=(0.0, 3.0)), 4)
    outs = []
    for _ in range(2):
        pf = ParticleFilter(
            motion=SeedMotion(mean_speed=_speed(ep)),
            measurement=SeedPylonMeasurement(),
            num_particles=100,
            recovery=wiring.build_recovery({"name": "augmented"}, ep.scenario.expected_path),
        )
        outs.append(_run(ep, pf, Prior(kind="known", pose=np.zeros(3)), seed=9))
    np.testing.assert_array_equal(outs[0].means, outs[1].means)
    assert outs[0].recovered.sum() > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"on_degenerate": "pray"}, "on_degenerate must be"),
        ({"spread": (1.0, -1.0, 0.0)}, "spread must be three numbers >= 0"),
        ({"uniform_fraction": -0.1}, "uniform_fraction must be in [0, 1]"),
        ({"alpha_slow": 0.2, "alpha_fast": 0.1}, "alpha_slow < alpha_fast"),
        ({"min_drop": 0.0}, "min_drop must be > 0"),
        ({"inject_fraction": 0.0}, "inject_fraction must be in (0, 1]"),
    ],
)
def test_recovery_rejects_bad_parameters(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(EstimationError) as info:
        Recovery(region=Region(xmin=0, xmax=1, ymin=0, ymax=1), **kwargs)
    assert message in str(info.value)
