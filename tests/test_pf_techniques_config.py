"""The ``pf`` config block: every robustness technique off by default (the report's filter),
the better-model presets turn on what they need, and bad values fail with one clear line."""

from __future__ import annotations

import pytest
from conftest import shared_data

from estimators.compiled.filter import CompiledParticleFilter
from estimators.kld import KLDSampling
from estimators.particle_filter import ParticleFilter
from estimators.proposal import LinearisedProposal
from estimators.regularisation import Regularisation
from estimators.resetting import Resetting
from estimators.tempering import Tempering
from eval import wiring
from eval.robustness import compose


def _pf(*overrides: str) -> ParticleFilter:
    cfg = compose(["dataset=sim", "dataset.n_steps=300", *overrides])
    est = wiring.build_estimator(cfg, wiring.build_dataset(dict(cfg["dataset"])))
    assert isinstance(est, ParticleFilter)
    return est


def _any_pf(*overrides: str) -> ParticleFilter | CompiledParticleFilter:
    cfg = compose(["dataset=sim", "dataset.n_steps=300", *overrides])
    est = wiring.build_estimator(cfg, wiring.build_dataset(dict(cfg["dataset"])))
    assert isinstance(est, ParticleFilter | CompiledParticleFilter)
    return est


def test_defaults_and_lab4_report_keep_every_technique_off() -> None:
    for overrides in ((), ("experiment=lab4_report",)):
        # Every technique off: the factory takes the compiled path (which has none of them).
        cfg = compose(["dataset=sim", "dataset.n_steps=300", *overrides])
        est = wiring.build_estimator(cfg, wiring.build_dataset(dict(cfg["dataset"])))
        assert isinstance(est, CompiledParticleFilter)
        pf = _pf(*overrides, "estimator.compiled=false")
        assert pf.regularisation is None and pf.tempering is None
        assert pf.kld is None and pf.resetting is None and pf.proposal is None


def test_speed_lidar_preset_turns_on_resetting_and_regularisation() -> None:
    """The preset's techniques, on both paths (every one has a kernel with these models)."""
    for pf in (
        _any_pf("experiment=speed_lidar", "estimator=pf"),
        _pf("experiment=speed_lidar", "estimator=pf", "estimator.compiled=false"),
    ):
        assert pf.regularisation == Regularisation(scale=0.8)
        assert pf.proposal == LinearisedProposal()
        assert isinstance(pf.resetting, Resetting)
        assert pf.resetting.init_fraction == 1.0 and pf.resetting.reset
        assert pf.resetting.average_drop == 3.0
        assert pf.tempering is None and pf.kld is None
    assert _any_pf("experiment=speed_lidar", "estimator=pf").uses_compiled


def test_each_technique_is_an_option() -> None:
    pf = _pf(
        "estimator.compiled=false",
        "pf.tempering.enabled=true",
        "pf.tempering.ess_fraction=0.3",
        "pf.kld.enabled=true",
        "pf.kld.min_particles=50",
    )
    assert pf.tempering == Tempering(ess_fraction=0.3)
    assert isinstance(pf.kld, KLDSampling)
    assert pf.kld.min_particles == 50 and pf.kld.max_particles == 1000  # null: particles


def test_a_disabled_technique_is_not_validated_against_the_particle_count() -> None:
    """KLD's default min_particles (100) above particles=20 is fine while KLD is off."""
    cfg = compose(["dataset=sim", "particles=20"])
    wiring.validate_config(cfg)
    cfg = compose(["dataset=sim", "particles=20", "pf.kld.enabled=true"])
    with pytest.raises(wiring.ConfigError, match="min_particles"):
        wiring.validate_config(cfg)


def test_kalman_filters_ignore_the_block() -> None:
    cfg = compose(["experiment=speed_lidar", "dataset=sim", "dataset.n_steps=300"])
    est = wiring.build_estimator(cfg, wiring.build_dataset(dict(cfg["dataset"])))
    assert type(est).__name__ == "EKF"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "pf.regularisation.enabled=true pf.regularisation.scale=-1",
            "pf.regularisation: regularisation.scale must be > 0",
        ),
        (
            "pf.tempering.enabled=true pf.tempering.ess_fraction=2",
            "pf.tempering: tempering.ess_fraction must be in",
        ),
        (
            "pf.kld.enabled=true pf.kld.min_particles=5000",
            "pf.kld: kld: need 1 <= min_particles <= max_particles",
        ),
        ("pf.resetting.threshold=0", "pf.resetting: resetting.threshold must be > 0"),
        ("+pf.tempering.speed=3", "pf.tempering: unknown key(s) ['speed']"),
        ("pf.regularisation.enabled=3", "pf.regularisation.enabled must be true or false"),
    ],
)
def test_bad_values_are_one_clear_config_error(override: str, message: str) -> None:
    cfg = compose(["dataset=sim", *override.split()])
    with pytest.raises(wiring.ConfigError) as exc:
        wiring.validate_config(cfg)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def test_mrclam_preset_adapts_the_count_from_the_configured_particles() -> None:
    """KLD-sampling between ``particles`` (the floor, whatever it is set to) and 10000, on the
    compiled path; the initialisation from the first landmark rows after an unknown start."""
    root = shared_data("MRCLAM_Dataset6")
    for n in (1000, 2500):
        base = ["experiment=mrclam", f"dataset.root={root}", "dataset.duration=5"]
        for start in ("known", "unknown"):
            cfg = compose([*base, "estimator=pf", f"particles={n}", f"start={start}"])
            pf = wiring.build_estimator(cfg, wiring.build_dataset(dict(cfg["dataset"])))
            assert isinstance(pf, CompiledParticleFilter) and pf.kld is not None
            assert (pf.kld.min_particles, pf.kld.max_particles) == (n, 10000)
            if start == "unknown":
                assert pf.resetting is not None and pf.resetting.init_fraction == 1.0
