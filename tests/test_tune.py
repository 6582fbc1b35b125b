"""python -m eval.tune: arguments, search spaces declared per model, a tiny end-to-end tuning."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from eval import tune
from eval.tune_objective import FAILED, score

REPO = Path(__file__).resolve().parents[1]
pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="the tune extra is absent")


def run_tune(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "eval.tune", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )


def test_own_arguments_are_split_from_eval_overrides() -> None:
    a = tune.parse_args(
        [
            "estimator=pf,ekf",
            "experiment=mrclam",
            "train=1,2,3",
            "test=4,5",
            "seeds=range(0,3)",
            "trials=7",
            "particles=500",
        ]
    )
    assert a.estimators == ["pf", "ekf"] and a.train == ["1", "2", "3"] and a.test == ["4", "5"]
    assert a.seeds == [0, 1, 2] and a.trials == 7 and a.test_seeds == list(range(10))
    assert a.overrides == ["experiment=mrclam", "particles=500"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["test=4"], "train= is required"),
        (["train=1,2", "test=2,3"], "train and test share datasets"),
        (["train=1", "test=2", "trials=0"], "trials must be >= 1"),
        (["train=1", "test=2", "objective=rmse"], "objective must be"),
        (["train=1", "test=2", "seeds=a"], "seeds must be integers"),
    ],
)
def test_bad_arguments_raise_one_clear_error(args: list[str], message: str) -> None:
    with pytest.raises(tune.TuneError, match=message) as info:
        tune.parse_args(args)
    assert info.value.exit_code == 2


SEARCH = sorted((REPO / "configs" / "search").glob("*/*.yaml"))


@pytest.mark.parametrize("path", SEARCH, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_search_space_names_real_parameters_of_its_model(path: Path) -> None:
    group, option = path.parent.name, path.stem
    model = yaml.safe_load((REPO / "configs" / group / f"{option}.yaml").read_text())
    space = yaml.safe_load(path.read_text())
    assert path.read_text().startswith("# @package hydra.sweeper.params")
    assert space, "an empty search space"
    for key, expr in space.items():
        g, _, name = key.partition(".")
        assert g == group and name in model, f"{key} is not a parameter of {group}={option}"
        m = re.fullmatch(r"tag\(log, interval\(([\d.e-]+), ([\d.e-]+)\)\)", str(expr))
        assert m, f"{key}: {expr}"
        lo, hi = float(m.group(1)), float(m.group(2))
        assert 0 < lo < model[name] < hi, f"{key}: the default {model[name]} lies outside"
        # narrow and centred (log scale) on the default: a factor of about 3 either way (9 in a
        # variance), so a search cannot run to extremes that fit the training data only
        factor = 9.0 if name.endswith("_var") else 3.0
        for ratio in (model[name] / lo, hi / model[name]):
            assert factor / 1.02 <= ratio <= factor * 1.02, f"{key}: {lo}..{hi}"


@pytest.mark.parametrize("path", SEARCH, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_the_sampler_keeps_every_trial_inside_the_declared_space(path: Path) -> None:
    import optuna
    from hydra_plugins.hydra_optuna_sweeper._impl import create_params_from_overrides

    from eval.tune_sampler import defaults_first_tpe

    group, option = path.parent.name, path.stem
    model = yaml.safe_load((REPO / "configs" / group / f"{option}.yaml").read_text())
    space = tune.search_space({group: option})
    # the distributions exactly as the sweeper parses the file
    dists, fixed = create_params_from_overrides([f"{k}={v}" for k, v in space.items()])
    assert set(dists) == set(space) and not fixed
    defaults = {k: model[k.partition(".")[2]] for k in space}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=defaults_first_tpe(defaults, seed=0, n_startup_trials=3))
    for _ in range(12):
        trial = study.ask(fixed_distributions=dists)
        # an objective that rewards ever larger values: TPE pushes to the upper bounds
        study.tell(trial, -sum(math.log(v) for v in trial.params.values()))
    assert study.trials[0].params == pytest.approx(defaults)
    for t in study.trials:
        for k, v in t.params.items():
            assert dists[k].low <= v <= dists[k].high, f"{k}={v}"
    assert all(dists[k].high < 3.1 * defaults[k] for k in space if not k.endswith("_var"))


def test_search_space_of_the_mrclam_models() -> None:
    space = tune.search_space({"motion": "unicycle", "measurement": "range_bearing"})
    assert set(space) == {
        "motion.sigma_v",
        "motion.sigma_w",
        "motion.alpha_v",
        "motion.alpha_w",
        "motion.alpha_vw",
        "measurement.sigma_range",
        "measurement.sigma_bearing",
    }
    assert tune.search_files({"motion": "unicycle", "measurement": "range_bearing"}) == [
        "+search/motion=unicycle",
        "+search/measurement=range_bearing",
    ]


def test_objective_scores() -> None:
    m = {"ate_rmse": 0.2, "path_rmse": None, "mean_log_likelihood_per_row": -1.5}
    assert score(m, "ate_rmse") == 0.2
    assert math.isnan(score(m, "path_rmse"))
    assert score(m, "nll") == 1.5  # the negative mean predictive log-likelihood
    assert FAILED > 1e3


def test_selection_arguments() -> None:
    a = tune.parse_args(["train=1", "test=2", "top=5", "recheck=6", "jobs=2", "markdown=x.md"])
    assert (a.top, a.recheck, a.jobs, a.markdown) == (5, 6, 2, Path("x.md"))
    assert a.seeds == [0, 1, 2, 3]  # a stochastic filter's trial averages over four seeds
    with pytest.raises(tune.TuneError, match="top must be >= 1"):
        tune.parse_args(["train=1", "test=2", "top=0"])


def test_fresh_seeds_follow_every_used_seed() -> None:
    assert tune.fresh_seeds([0, 1, 2, 3], 4) == [4, 5, 6, 7]
    assert tune.fresh_seeds([7, 2], 2) == [8, 9]
    assert tune.fresh_seeds([], 1) == [0]


def test_a_filter_is_deterministic_when_every_dataset_repeats_its_value() -> None:
    rows = [
        {"dataset": 0, "seed": 0, "value": 0.2},
        {"dataset": 0, "seed": 1, "value": 0.2},
        {"dataset": 1, "seed": 0, "value": 0.3},
        {"dataset": 1, "seed": 1, "value": 0.3},
    ]
    assert tune.is_deterministic(rows)
    rows[3] = {"dataset": 1, "seed": 1, "value": 0.31}
    assert not tune.is_deterministic(rows)
    assert not tune.is_deterministic(rows[:1])  # one seed says nothing


class FakeObjective:
    """A stochastic filter whose objective is ``true(x) + noise(seed)``: the noise is large at
    the search seeds for one 'lucky' trial only, as a best-of-many pick over a few seeds is."""

    def __init__(self, true: dict[float, float], lucky: float, search_seeds: int) -> None:
        self.true, self.lucky, self.search_seeds = true, lucky, search_seeds
        self.calls: list[tuple[float, list[int]]] = []

    def __call__(self, cfg, train, seeds, objective, pool=None):  # type: ignore[no-untyped-def]
        x = cfg["measurement"]["sigma"]
        self.calls.append((x, list(seeds)))
        rows = []
        for i in range(len(train)):
            for s in seeds:
                noise = (
                    -0.1
                    if (x == self.lucky and s < self.search_seeds)
                    else 0.001 * ((s * 7 + i) % 3)
                )
                rows.append({"dataset": i, "seed": s, "value": self.true[x] + noise})
        return sum(r["value"] for r in rows) / len(rows), rows


def _trials(fake: FakeObjective, seeds: list[int]) -> list[tune.Trial]:
    cfg = {"measurement": {"sigma": 0.0}}
    return [
        tune.Trial(
            n,
            {"measurement.sigma": x},
            fake({**cfg, "measurement": {"sigma": x}}, [{}, {}], seeds, "ate_rmse")[0],
        )
        for n, x in enumerate(fake.true)
    ]


def test_a_lucky_trial_is_not_chosen_and_a_better_one_is_checked_on_unseen_seeds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import eval.tune_objective as obj

    # trial 0 is the defaults (0.1); 0.3 is lucky at the search seeds; 0.2 is truly better
    fake = FakeObjective({0.1: 0.25, 0.2: 0.22, 0.3: 0.30}, lucky=0.3, search_seeds=4)
    trials = _trials(fake, [0, 1, 2, 3])
    assert min(trials, key=lambda t: t.value).params == {"measurement.sigma": 0.3}
    monkeypatch.setattr(obj, "evaluate", fake)
    fake.calls.clear()
    sel = tune.select(
        {"measurement": {"sigma": 0.1}},
        trials,
        {"measurement.sigma": 0.1},
        [{}, {}],
        [0, 1, 2, 3],
        False,
        trials[0].value,
        "ate_rmse",
        top=2,
        recheck=4,
    )
    assert [c["trial"] for c in sel.candidates] == [2, 1]  # the two best search scores
    assert sel.chosen == {"measurement.sigma": 0.2} and sel.adopted
    assert sel.rerank_seeds == [4, 5, 6, 7] and sel.accept_seeds == [8, 9, 10, 11]
    # the re-ranking and the check ran on seeds the search never used
    assert all(min(seeds) >= 4 for _x, seeds in fake.calls)
    assert sel.accept_chosen == pytest.approx(0.22, abs=0.003)
    assert sel.accept_default == pytest.approx(0.25, abs=0.003)


def test_the_defaults_are_kept_when_the_choice_does_not_beat_them_on_unseen_seeds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import eval.tune_objective as obj

    # only the lucky trial beats the defaults at the search seeds; on fresh seeds nothing does
    fake = FakeObjective({0.1: 0.25, 0.2: 0.26, 0.3: 0.27}, lucky=0.3, search_seeds=2)
    trials = _trials(fake, [0, 1])
    monkeypatch.setattr(obj, "evaluate", fake)
    sel = tune.select(
        {"measurement": {"sigma": 0.1}},
        trials,
        {"measurement.sigma": 0.1},
        [{}, {}],
        [0, 1],
        False,
        trials[0].value,
        "ate_rmse",
        top=1,
        recheck=3,
    )
    assert sel.chosen == {"measurement.sigma": 0.3}  # the only candidate ...
    assert not sel.adopted and "did not beat" in sel.reason  # ... fails the unseen seeds
    assert sel.accept_seeds == [5, 6, 7]
    # with the defaults among the candidates, they win the re-ranking: no check needed
    sel = tune.select(
        {"measurement": {"sigma": 0.1}},
        trials,
        {"measurement.sigma": 0.1},
        [{}, {}],
        [0, 1],
        False,
        trials[0].value,
        "ate_rmse",
        top=3,
        recheck=3,
    )
    assert not sel.adopted and sel.reason == "the defaults were the best candidate"


def test_a_deterministic_filter_adopts_its_best_trial_only_below_the_defaults() -> None:
    trials = [tune.Trial(0, {"m.s": 0.1}, 0.25), tune.Trial(1, {"m.s": 0.2}, 0.21)]
    sel = tune.select({}, trials, {"m.s": 0.1}, [{}], [0], True, 0.25, "ate_rmse", 3, 4)
    assert sel.adopted and sel.chosen == {"m.s": 0.2} and sel.rerank_seeds == []
    trials = [tune.Trial(0, {"m.s": 0.1}, 0.25), tune.Trial(1, {"m.s": 0.2}, 0.26)]
    sel = tune.select({}, trials, {"m.s": 0.1}, [{}], [0], True, 0.25, "ate_rmse", 3, 4)
    assert not sel.adopted and sel.chosen == {"m.s": 0.1}


class ByDataset:
    """A filter whose objective depends on the dataset entry and the parameter only (plus a
    small seed term when ``stochastic``): ``table[(sigma, dataset value)]``."""

    def __init__(self, table: dict[tuple[float, int], float], key: str, stochastic: bool):
        self.table, self.key, self.stochastic = table, key, stochastic
        self.calls: list[tuple[float, list, list[int]]] = []

    def __call__(self, cfg, train, seeds, objective, pool=None):  # type: ignore[no-untyped-def]
        x = cfg["measurement"]["sigma"]
        self.calls.append((x, list(train), list(seeds)))
        rows = [
            {
                "dataset": i,
                "seed": s,
                "value": self.table[(x, e[self.key])]
                + (0.0005 * (s % 3) if self.stochastic else 0),
            }
            for i, e in enumerate(train)
            for s in seeds
        ]
        return sum(r["value"] for r in rows) / len(rows), rows


@pytest.mark.parametrize("key", ["robot", "seed", "log"])
def test_values_that_lose_on_the_held_back_dataset_are_not_adopted(
    monkeypatch: pytest.MonkeyPatch, key: str
) -> None:
    import eval.tune_objective as obj

    # 0.2 beats the defaults (0.1) on the searched datasets 1 and 2 but not on held-back 3
    table = {(0.1, 1): 0.30, (0.1, 2): 0.30, (0.1, 3): 0.30}
    table |= {(0.2, 1): 0.25, (0.2, 2): 0.25, (0.2, 3): 0.32}
    fake = ByDataset(table, key, stochastic=True)
    monkeypatch.setattr(obj, "evaluate", fake)
    searched, held = [{key: 1}, {key: 2}], [{key: 3}]
    trials = [tune.Trial(0, {"measurement.sigma": 0.1}, 0.30)]
    trials.append(tune.Trial(1, {"measurement.sigma": 0.2}, 0.25))
    cfg = {"measurement": {"sigma": 0.1}}
    sel = tune.select(
        cfg,
        trials,
        {"measurement.sigma": 0.1},
        searched,
        [0, 1],
        False,
        0.30,
        "ate_rmse",
        top=1,
        recheck=2,
        held=held,
    )
    assert sel.chosen == {"measurement.sigma": 0.2} and not sel.adopted
    assert tune.HELD_LOST in sel.reason
    assert sel.accept_chosen < sel.accept_default  # it did win on the searched datasets
    assert sel.held == held and sel.held_seeds == sel.accept_seeds == [4, 5]  # recheck=2
    assert sel.held_default == pytest.approx(0.30, abs=0.002)
    assert sel.held_chosen == pytest.approx(0.32, abs=0.002)
    assert {r["dataset"][key] for r in sel.held_rows} == {3} and len(sel.held_rows) == 2
    # the held-back dataset was used by the check only: never searched, never re-ranked
    assert all(t == held for _x, t, seeds in fake.calls if seeds == [4, 5] and t != searched)
    assert not any(t == held for _x, t, seeds in fake.calls if seeds == [2, 3])
    # where the held-back dataset agrees, the same values are adopted
    table[(0.2, 3)] = 0.27
    sel = tune.select(
        cfg,
        trials,
        {"measurement.sigma": 0.1},
        searched,
        [0, 1],
        False,
        0.30,
        "ate_rmse",
        top=1,
        recheck=2,
        held=held,
    )
    assert sel.adopted and "held-back" in sel.reason
    assert sel.held_chosen == pytest.approx(0.27, abs=0.002)
    # held_seeds: more seeds on the held-back dataset, fresh after the re-ranking's
    sel = tune.select(
        cfg,
        trials,
        {"measurement.sigma": 0.1},
        searched,
        [0, 1],
        False,
        0.30,
        "ate_rmse",
        top=1,
        recheck=2,
        held=held,
        held_seeds=5,
    )
    assert sel.held_seeds == [4, 5, 6, 7, 8] and len(sel.held_rows) == 5
    assert sel.accept_seeds == [4, 5]


def test_a_deterministic_filter_is_checked_on_the_held_back_dataset_at_one_seed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import eval.tune_objective as obj

    table = {(0.1, 0): 0.20, (0.1, 4): 0.20, (0.2, 0): 0.18, (0.2, 4): 0.21}
    fake = ByDataset(table, "seed", stochastic=False)
    monkeypatch.setattr(obj, "evaluate", fake)
    trials = [tune.Trial(0, {"measurement.sigma": 0.1}, 0.20)]
    trials.append(tune.Trial(1, {"measurement.sigma": 0.2}, 0.18))
    cfg = {"measurement": {"sigma": 0.1}}
    sel = tune.select(
        cfg,
        trials,
        {"measurement.sigma": 0.1},
        [{"seed": 0}],
        [0],
        True,
        0.20,
        "ate_rmse",
        3,
        4,
        held=[{"seed": 4}],
    )
    assert not sel.adopted and tune.HELD_LOST in sel.reason
    assert (sel.held_default, sel.held_chosen, sel.held_seeds) == (0.20, 0.21, [0])
    assert [c[1:] for c in fake.calls] == [([{"seed": 4}], [0])] * 2
    # no held-back data (fewer than three training datasets): the searched score decides
    fake.calls.clear()
    sel = tune.select(
        cfg, trials, {"measurement.sigma": 0.1}, [{"seed": 0}], [0], True, 0.20, "ate_rmse", 3, 4
    )
    assert sel.adopted and fake.calls == [] and math.isnan(sel.held_chosen)


def test_a_gain_within_the_seed_noise_does_not_count_as_beating_the_defaults() -> None:
    rows = [
        {"default": d, "chosen": c}
        for d, c in [(0.1846, 0.1827), (0.1840, 0.1842), (0.1850, 0.1850), (0.1849, 0.1820)]
    ]
    # gains 0.0019, -0.0002, 0, 0.0029: mean 0.00115, squared deviations 6.77e-6 in all,
    # sd sqrt(6.77e-6 / 3) = 0.0015022, se 0.0007511
    gain, se = tune.paired_gain(rows)
    assert gain == pytest.approx(0.00115, abs=1e-9)
    assert se == pytest.approx(0.0007511, rel=1e-4)
    assert not tune.beats(rows, 2.0)  # 0.00115 < 2 x 0.000751
    assert tune.beats(rows, 1.5)  # 0.00115 > 1.5 x 0.000751 = 0.001127
    assert tune.beats(rows, 0.0)  # any positive mean gain
    steady = [{"default": 0.20, "chosen": 0.18 + 0.001 * i} for i in range(4)]
    assert tune.beats(steady, 2.0)  # a gain far above its noise
    worse = [{"default": 0.18, "chosen": 0.20}] * 3
    assert not tune.beats(worse, 0.0)
    assert tune.paired_gain([])[0] != tune.paired_gain([])[0]  # NaN: nothing to compare


def test_a_noisy_gain_on_the_held_back_dataset_keeps_the_defaults(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import eval.tune_objective as obj

    def fake(cfg, train, seeds, objective, pool=None):  # type: ignore[no-untyped-def]
        x = cfg["measurement"]["sigma"]
        rows = []
        for i, e in enumerate(train):
            for s in seeds:
                base = 0.30 if x == 0.1 else (0.25 if e["robot"] < 3 else 0.299)
                # on the held-back robot the chosen values differ from the defaults by noise
                noise = 0.004 * ((s * 5) % 3 - 1) if x != 0.1 and e["robot"] == 3 else 0.0
                rows.append({"dataset": i, "seed": s, "value": base + noise + 0.0001})
        return sum(r["value"] for r in rows) / len(rows), rows

    monkeypatch.setattr(obj, "evaluate", fake)
    trials = [tune.Trial(0, {"measurement.sigma": 0.1}, 0.30)]
    trials.append(tune.Trial(1, {"measurement.sigma": 0.2}, 0.25))
    args = ({"measurement": {"sigma": 0.1}}, trials, {"measurement.sigma": 0.1})
    common = ([{"robot": 1}, {"robot": 2}], [0, 1], False, 0.30, "ate_rmse", 1, 3)
    sel = tune.select(*args, *common, held=[{"robot": 3}], margin=2.0)
    # held-back gains at seeds 4, 5, 6: 0.001 - 0.004, 0.001, 0.001 + 0.004: mean 0.001,
    # sd 0.004, se 0.004 / sqrt(3) = 0.00231: within the noise
    assert sel.held_default - sel.held_chosen == pytest.approx(0.001, abs=1e-9)
    assert sel.held_gain_se == pytest.approx(0.004 / math.sqrt(3), rel=1e-6)
    assert not sel.adopted and tune.HELD_LOST in sel.reason and sel.margin == 2.0
    assert sel.accept_gain_se == pytest.approx(0.0, abs=1e-12)  # a steady gain there
    # margin=0: any positive mean gain counts, and the same values are adopted
    assert tune.select(*args, *common, held=[{"robot": 3}], margin=0.0).adopted


@pytest.mark.parametrize(
    ("train", "holdback", "searched", "held"),
    [
        ("1,2,3", None, ["1", "2"], ["3"]),  # three or more: the last one held back
        ("range(0,5)", None, ["0", "1", "2", "3"], ["4"]),
        ("a.csv,b.csv", None, ["a.csv", "b.csv"], []),  # two: all searched
        ("range(0,5)", "2", ["0", "1", "2"], ["3", "4"]),
        ("1,2,3", "0", ["1", "2", "3"], []),
    ],
)
def test_the_training_datasets_held_back_from_the_search(
    train: str, holdback: str | None, searched: list[str], held: list[str]
) -> None:
    argv = [f"train={train}", "test=9"] + ([f"holdback={holdback}"] if holdback else [])
    assert tune.split_train(tune.parse_args(argv)) == (searched, held)


def test_the_margin_argument() -> None:
    assert tune.parse_args(["train=1", "test=2"]).margin == 2.0
    assert tune.parse_args(["train=1", "test=2", "margin=0"]).margin == 0.0
    assert tune.parse_args(["train=1", "test=2"]).held_seeds == 8
    assert tune.parse_args(["train=1", "test=2", "held_seeds=3"]).held_seeds == 3
    for bad in ("-1", "x", "nan"):
        with pytest.raises(tune.TuneError, match="margin must be"):
            tune.parse_args(["train=1", "test=2", f"margin={bad}"])


def test_holding_back_every_training_dataset_is_an_error() -> None:
    with pytest.raises(tune.TuneError, match="leaves no training dataset") as info:
        tune.parse_args(["train=1,2", "test=3", "holdback=2"])
    assert info.value.exit_code == 2


@pytest.mark.parametrize(
    ("argv", "hint"),
    [
        (["train=1,2,3", "test=4,5", "dataset_key=robot"], "dataset.robot=4"),
        (["train=range(0,5)", "test=range(5,10)", "dataset_key=seed"], "dataset.seed=5"),
        (["train=a.csv", "test=b.csv", "dataset_key=path"], "dataset.path='b.csv'"),
    ],
)
def test_the_rerun_hint_names_the_first_held_out_dataset(argv: list[str], hint: str) -> None:
    assert tune.rerun_hint(tune.parse_args(argv)) == hint


def test_the_sampler_starts_from_the_given_values() -> None:
    import optuna

    from eval.tune_sampler import defaults_first_tpe

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = defaults_first_tpe({"x": 0.37, "y": 3}, seed=0, n_startup_trials=2)
    study = optuna.create_study(sampler=sampler)
    seen = []
    for _ in range(4):
        trial = study.ask()
        x = trial.suggest_float("x", 0.01, 1.0, log=True)
        y = trial.suggest_int("y", 1, 5)
        z = trial.suggest_float("z", 0.0, 1.0)
        seen.append((x, y, z))
        study.tell(trial, (x - 0.5) ** 2)
    assert seen[0][:2] == (0.37, 3) and 0.0 <= seen[0][2] <= 1.0  # z was not given: sampled
    assert all(s[0] != 0.37 for s in seen[1:])


@pytest.mark.slow
def test_tiny_tuning_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    proc = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "dataset.n_steps=300",
        "start=known",
        "train=0",
        "test=5",
        "trials=3",
        "seeds=0",
        "test_seeds=0,1",
        f"out={out}",
        f"markdown={tmp_path / 'page.md'}",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # three trials, each scored on the training dataset and written down
    trials = sorted((out / "ekf" / "search").glob("trial_*/objective.json"))
    assert len(trials) == 3
    values = [json.loads(t.read_text())["mean"] for t in trials]
    # trial 0 is the defaults; a Kalman filter is searched at one seed
    space = tune.search_space({"motion": "seed", "measurement": "seed"})
    first = tune.read_trials(out / "ekf" / "search", space)[0]
    defaults = {"motion.sigma_yaw": 0.024, "measurement.sigma": 0.1}
    assert first.number == 0 and first.params == defaults
    assert json.loads(trials[0].read_text())["runs"][0]["seed"] == 0
    assert len(json.loads(trials[0].read_text())["runs"]) == 1
    selection = json.loads((out / "ekf" / "selection.json").read_text())
    assert selection["deterministic"] is True
    page = (tmp_path / "page.md").read_text()
    assert page.startswith("# Tuning on training data") and "python -m eval.tune" in page
    assert "s CPU" in page
    best = yaml.safe_load((out / "ekf" / "search" / "optimization_results.yaml").read_text())
    assert best["best_value"] == pytest.approx(min(values))
    # the tuned values lie inside the declared space
    for key, value in best["best_params"].items():
        lo, hi = (float(x) for x in re.findall(r"[\d.e-]+", space[key])[-2:])
        assert lo <= value <= hi
    # the preset reruns the tuned configuration: same numbers as its held-out run
    preset = out / "presets" / "experiment" / "tuned_ekf.yaml"
    text = preset.read_text()
    assert text.startswith("# @package _global_")
    rerun = subprocess.run(
        [
            sys.executable,
            "-m",
            "eval",
            "--config-dir",
            str(out / "presets"),
            "experiment=tuned_ekf",
            "dataset.seed=5",
            "output.plots=false",
            f"hydra.run.dir={tmp_path / 'rerun'}",
        ],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert rerun.returncode == 0, rerun.stderr
    again = json.loads((tmp_path / "rerun" / "metrics.json").read_text())
    held = json.loads((out / "heldout" / "ekf-tuned" / "test0_seed0" / "metrics.json").read_text())
    assert again["ate_rmse"] == held["ate_rmse"]
    # the held-out runs of both configurations, and the reports
    for label in ("ekf-default", "ekf-tuned"):
        assert (out / "heldout" / label / "test0_seed1" / "metrics.json").is_file()
    report = (out / "tune_report.md").read_text()
    assert "## Default against tuned, held-out data" in report
    assert (out / "heldout" / "report.md").is_file()
    # the same command again reuses the finished estimator: no new search, same report figures
    log = out / "ekf" / "search" / "search.log"
    searched = log.stat().st_mtime_ns
    same = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "dataset.n_steps=300",
        "start=known",
        "train=0",
        "test=5",
        "trials=3",
        "seeds=0",
        "test_seeds=0,1",
        f"out={out}",
        cwd=tmp_path,
    )
    assert same.returncode == 0, same.stderr[-2000:]
    assert log.stat().st_mtime_ns == searched
    saved = json.loads((out / "ekf" / "result.json").read_text())["result"]
    assert saved["search_cpu"] > 0 and saved["selection"]["deterministic"] is True
    # repeating the command keeps the finished held-out runs of an unchanged configuration
    kept = out / "heldout" / "ekf-default" / "test0_seed0" / "metrics.json"
    before = kept.stat().st_mtime_ns
    again_proc = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "dataset.n_steps=300",
        "start=known",
        "train=0",
        "test=5",
        "trials=1",
        "seeds=0",
        "test_seeds=0,1",
        f"out={out}",
        cwd=tmp_path,
    )
    assert again_proc.returncode == 0, again_proc.stderr[-2000:]
    assert kept.stat().st_mtime_ns == before


def test_models_without_a_declared_search_space_have_none() -> None:
    assert tune.search_space({"motion": "no_such_model", "measurement": "nor_this"}) == {}


def test_an_unknown_override_is_one_line_and_exit_2(tmp_path: Path) -> None:
    proc = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "train=0",
        "test=1",
        "trials=1",
        "partcles=3",
        f"out={tmp_path / 'out'}",
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown config key 'partcles'" in proc.stderr


def test_runs_in_worker_processes_give_the_serial_values_and_cpu_time() -> None:
    from eval.tune_objective import Workers, evaluate

    cfg = tune.compose(["estimator=ekf", "dataset=sim", "dataset.n_steps=100", "start=known"]).cfg
    cfg = tune.set_key(cfg, "output", {**cfg["output"], "progress": False})
    train = [{"seed": 0}, {"seed": 1}]
    serial = evaluate(cfg, train, [0, 1, 2], "ate_rmse")
    pool = Workers(2)
    try:
        parallel = evaluate(cfg, train, [0, 1, 2], "ate_rmse", pool)
    finally:
        pool.close()
    assert parallel == serial
    # a Kalman filter repeats itself at the first two seeds: the third is not run
    assert [(r["dataset"], r["seed"]) for r in serial[1]] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert pool.cpu_s > 0


def test_a_deterministic_run_stands_for_every_held_out_seed_where_its_runs_agree() -> None:
    import pandas as pd

    sel = tune.Selection(True, [0], [], [], [], {}, 0.2, 0.2, [], False, "x")
    result = tune.EstimatorResult(
        "ekf", "ate_rmse", {}, {}, {}, 0.2, 0.2, True, [], [], Path("p"), 0, 0, sel, 0, 0
    )
    runs = pd.DataFrame(
        [
            {"label": "ekf-default", "dataset_id": "a", "seed": 0, "ate_rmse": 0.3},
            {"label": "ekf-default", "dataset_id": "a", "seed": 1, "ate_rmse": 0.3},
            {"label": "ekf-default", "dataset_id": "b", "seed": 0, "ate_rmse": 0.4},
            {"label": "ekf-default", "dataset_id": "b", "seed": 1, "ate_rmse": 0.41},
            {"label": "pf-default", "dataset_id": "a", "seed": 0, "ate_rmse": 0.2},
        ]
    )
    out = tune.spread_deterministic(runs, [result], [0, 1, 2, 3])
    a = out[(out["label"] == "ekf-default") & (out["dataset_id"] == "a")]
    assert sorted(a["seed"]) == [0, 1, 2, 3] and set(a["ate_rmse"]) == {0.3}
    # runs that differ are not repeated; other estimators are left alone
    assert len(out[out["dataset_id"] == "b"]) == 2 and len(out[out["label"] == "pf-default"]) == 1
    assert tune.spread_deterministic(runs, [], [0, 1, 2, 3]).equals(runs)
