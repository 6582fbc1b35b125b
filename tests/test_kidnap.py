"""The kidnapped robot: the simulator teleports the robot mid-run; with ``recovery=augmented``
the PF re-localizes within a bounded number of steps.

The bound: measured over 20 seeds (500 particles, known start, kidnap at step 800 by (3, 0) m,
a robot on the square's last side, inside the recovery region), the error stayed below 0.5 m
from at most 8 steps (0.8 s) after the kidnap on (median 4). The test asserts 20 steps (2 s),
2.5x the worst measured case, for 5 seeds. 0.5 m is about 2.5x the PF's ATE RMSE without a
kidnap (0.2 m): the error is back to normal tracking, not merely smaller.
"""

from __future__ import annotations

import numpy as np
import pytest

from datasets.simulate import SimConfig, simulate_episode
from estimators import run_filter
from eval import metrics, wiring
from eval.runner import make_rng

KIDNAP_STEP = 800
OFFSET = (3.0, 0.0)
BOUND_STEPS = 20
TRACKING_ERROR_M = 0.5


def _cfg(recovery: str) -> dict[str, object]:
    return {
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": 500,
        "resample_threshold": None,
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
        "recovery": {"name": recovery},
    }


def _kidnapped_run(recovery: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    # The lab's scripted run (the bounds below were measured on it), kidnapped.
    cfg = SimConfig(kidnap_step=KIDNAP_STEP, kidnap_offset=OFFSET, profile="fixed")
    ep = simulate_episode(cfg, seed=seed)
    assert ep.truth is not None
    est = wiring.build_estimator(_cfg(recovery), ep)
    fr = run_filter(
        est,
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=wiring.build_prior({"kind": "known"}, ep),
        rng=make_rng(seed),
        snapshot_every=0,
    )
    return metrics.ate(fr.means, ep.truth), fr.recovered


def test_simulator_teleports_the_robot() -> None:
    plain = simulate_episode(SimConfig(), seed=0)
    kid = simulate_episode(SimConfig(kidnap_step=KIDNAP_STEP, kidnap_offset=OFFSET), seed=0)
    assert plain.truth is not None and kid.truth is not None
    np.testing.assert_array_equal(plain.truth[:KIDNAP_STEP], kid.truth[:KIDNAP_STEP])
    shift = kid.truth[KIDNAP_STEP:, :2] - plain.truth[KIDNAP_STEP:, :2]
    np.testing.assert_allclose(shift, np.broadcast_to(OFFSET, shift.shape), atol=1e-12)
    np.testing.assert_array_equal(plain.controls, kid.controls)  # the compass is unaffected


@pytest.mark.parametrize("seed", range(5))
def test_augmented_mcl_relocalizes_within_the_bound(seed: int) -> None:
    err, recovered = _kidnapped_run("augmented", seed)
    assert err[:KIDNAP_STEP].max() < TRACKING_ERROR_M + 0.1  # tracking before the kidnap
    assert not recovered[:KIDNAP_STEP].any()  # no injection while tracking well
    assert err[KIDNAP_STEP] > 2.5  # the kidnap happened
    after = err[KIDNAP_STEP + BOUND_STEPS :]
    assert after.max() < TRACKING_ERROR_M, (seed, np.flatnonzero(err[KIDNAP_STEP:] > 0.5))
    assert recovered[KIDNAP_STEP : KIDNAP_STEP + BOUND_STEPS].any()  # and it said so


@pytest.mark.parametrize("recovery", ["none", "respread"])
def test_without_injection_the_filter_stays_lost(recovery: str) -> None:
    # The Gaussian likelihood never reaches -inf, so a degenerate-only strategy never fires.
    err, recovered = _kidnapped_run(recovery, seed=0)
    assert not recovered.any()
    assert np.median(err[KIDNAP_STEP + BOUND_STEPS :]) > 2.0
