"""``python -m eval.tune``: tune the noise on training datasets, judge it on held-out ones.

Recommended use (docs/how-to/tuning.md)::

    python -m eval.tune estimator=pf,ekf,ukf experiment=mrclam train=1,2,3 test=4,5 jobs=2

For each estimator it

0. **holds back** the last training dataset from the search when there are three or more
   (``holdback=``), for the adoption check;
1. **searches** the noise parameters declared for its models in ``configs/search/<group>/
   <option>.yaml`` with Hydra's Optuna sweeper (TPE, ``trials`` trials, a fixed sampler seed;
   trial 0 is the shipped defaults), each trial scored by :mod:`eval.tune_objective` on every
   searched training dataset and filter seed (``seeds``; one seed for a deterministic filter,
   found by running the defaults at two): ``ate_rmse`` where the data have ground truth, else
   ``path_rmse`` with an expected path, else the negative mean predictive log-likelihood
   (``objective=auto``);
2. **chooses**: a deterministic filter's best trial is exact; a stochastic filter's best score
   is partly luck (the best of many means over a few seeds), so its ``top`` best trials re-run
   on ``recheck`` fresh training seeds and the best there is chosen;
3. **adopts** the choice only if it beats the defaults on the searched training data (a
   stochastic filter: on ``recheck`` further fresh seeds, neither searched nor used to choose,
   by more than ``margin`` standard errors) and on the held-back training data (at the same
   seeds), else keeps the defaults, and writes
   the result as a preset, ``OUT/presets/experiment/tuned_<estimator>.yaml``, that reruns with
   ``python -m eval --config-dir OUT/presets experiment=tuned_<estimator> ...``;
4. runs the defaults and the tuned configuration on every **held-out** dataset (``test``) and
   seed (``test_seeds``; a deterministic filter at the first two, and where they agree that run
   stands for every seed), saved as ordinary runs under ``OUT/heldout/``;

then writes ``OUT/tune_report.md`` (default against tuned per estimator on the held-out data,
paired over datasets and seeds; the ranking of the tuned estimators and whether it is
significant; wall and CPU time) and the ordinary comparison report of the held-out runs
(``OUT/heldout/report.md``, with diagnostics of each median seed).

Own arguments (everything else is a ``python -m eval`` override, e.g. ``experiment=mrclam``):

* ``estimator=pf,ekf,ukf``: the estimators to tune, one after the other;
* ``train=1,2,3`` / ``test=4,5``: datasets, as values of ``dataset_key`` (default by dataset:
  ``robot`` for ``mrclam``, ``seed`` for ``sim``, ``path`` for ``csv`` and ``e205``);
  ``range(0,5)`` is accepted too;
* ``seeds=0,1,2,3`` (filter seeds per training run), ``test_seeds=range(0,10)``;
* ``trials=20``, ``objective=auto|ate_rmse|path_rmse|nll``, ``sampler_seed=0``;
* ``top=3`` (trials re-run on fresh seeds), ``recheck=4`` (fresh seeds per re-run and check);
* ``held_seeds=8`` (a stochastic filter's seeds on the held-back training data);
* ``margin=2`` (a stochastic filter's check: the mean gain over the paired runs must exceed this
  many standard errors of it);
* ``holdback=N`` (the last N training datasets are held back; default 1 with three or more);
* ``jobs=1`` (processes: trials at a time, and the runs outside the search in worker processes);
* ``markdown=FILE``: also write a results page (command, machine, tables) for docs/results/;
* ``out=outputs/tune/<time>`` (an existing directory resumes: an estimator finished with the same
  config and arguments is reused from ``OUT/<est>/result.json``, finished held-out runs are kept).

Exit codes: 0 done; 2 bad input (unknown argument, no search space for the models, a dataset
or config that does not load); 130 interrupted.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from models.errors import EstimationError

if TYPE_CHECKING:
    from eval.tune_objective import Workers

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
SEARCH_GROUPS = ("motion", "measurement")
OWN_KEYS = (
    "estimator",
    "train",
    "test",
    "seeds",
    "test_seeds",
    "trials",
    "objective",
    "out",
    "dataset_key",
    "sampler_seed",
    "top",
    "recheck",
    "jobs",
    "markdown",
    "holdback",
    "margin",
    "held_seeds",
)
#: Which dataset key a bare ``train=``/``test=`` value sets, per dataset.
DATASET_KEYS = {"mrclam": "robot", "sim": "seed", "csv": "path", "e205": "path"}
TUNE_REPORT = "tune_report.md"


class TuneError(EstimationError):
    """Bad tuning arguments (exit code 2)."""


@dataclass
class TuneArgs:
    estimators: list[str]
    train: list[str]
    test: list[str]
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    test_seeds: list[int] = field(default_factory=lambda: list(range(10)))
    trials: int = 20
    objective: str = "auto"
    out: Path | None = None
    dataset_key: str | None = None
    sampler_seed: int = 0
    top: int = 3
    recheck: int = 4
    jobs: int = 1
    markdown: Path | None = None
    holdback: int | None = None
    margin: float = 2.0
    held_seeds: int = 8
    overrides: list[str] = field(default_factory=list)
    argv: list[str] = field(default_factory=list)


def progress(message: str) -> None:
    """One line of progress on the terminal (long steps say what they are doing)."""
    print(message, flush=True)


def held_back_count(args: TuneArgs) -> int:
    """How many training datasets are held back from the search for the adoption check:
    ``holdback=`` if given, else one when there are three or more."""
    if args.holdback is not None:
        return args.holdback
    return 1 if len(args.train) >= 3 else 0


def split_train(args: TuneArgs) -> tuple[list[str], list[str]]:
    """The training datasets the search runs on, and those held back (the last ones given)."""
    n = held_back_count(args)
    cut = len(args.train) - n
    return args.train[:cut], args.train[cut:]


def parse_list(text: str) -> list[str]:
    """``"1,2,3"`` -> ``["1", "2", "3"]``; ``"range(0,5)"`` / ``"range(5)"`` -> ``0..4``."""
    t = text.strip().strip("[]")
    if t.startswith("range(") and t.endswith(")"):
        try:
            bounds = [int(x) for x in t[6:-1].split(",")]
            return [str(i) for i in range(*bounds)]
        except (TypeError, ValueError) as exc:
            raise TuneError(f"bad range: {text!r}") from exc
    return [x.strip() for x in t.split(",") if x.strip()]


def _ints(text: str, what: str) -> list[int]:
    try:
        vals = [int(x) for x in parse_list(text)]
    except ValueError as exc:
        raise TuneError(f"{what} must be integers, got {text!r}") from exc
    if not vals or any(v < 0 for v in vals):
        raise TuneError(f"{what} must list integers >= 0, got {text!r}")
    return vals


def parse_args(argv: Sequence[str]) -> TuneArgs:
    """Split ``argv`` into the tuner's own ``key=value`` arguments and eval overrides."""
    own: dict[str, str] = {}
    rest: list[str] = []
    for arg in argv:
        key, sep, val = arg.partition("=")
        if sep and key in OWN_KEYS:
            own[key] = val
        elif arg in ("-h", "--help"):
            print(__doc__)
            raise SystemExit(0)
        else:
            rest.append(arg)
    for need in ("train", "test"):
        if not own.get(need):
            raise TuneError(f"{need}= is required (e.g. train=1,2,3 test=4,5)")
    a = TuneArgs(
        estimators=parse_list(own.get("estimator", "pf,ekf,ukf")),
        train=parse_list(own["train"]),
        test=parse_list(own["test"]),
        overrides=rest,
    )
    if "seeds" in own:
        a.seeds = _ints(own["seeds"], "seeds")
    if "test_seeds" in own:
        a.test_seeds = _ints(own["test_seeds"], "test_seeds")
    if "trials" in own:
        a.trials = _ints(own["trials"], "trials")[0]
        if a.trials < 1:
            raise TuneError("trials must be >= 1")
    if "sampler_seed" in own:
        a.sampler_seed = _ints(own["sampler_seed"], "sampler_seed")[0]
    for name in ("top", "recheck", "jobs", "held_seeds"):
        if name in own:
            value = _ints(own[name], name)[0]
            if value < 1:
                raise TuneError(f"{name} must be >= 1")
            setattr(a, name, value)
    if own.get("markdown"):
        a.markdown = Path(own["markdown"])
    if "margin" in own:
        try:
            a.margin = float(own["margin"])
        except ValueError as exc:
            raise TuneError(f"margin must be a number >= 0, got {own['margin']!r}") from exc
        if not (a.margin >= 0 and math.isfinite(a.margin)):
            raise TuneError(f"margin must be a number >= 0, got {own['margin']!r}")
    if "holdback" in own:
        a.holdback = _ints(own["holdback"], "holdback")[0]
        if a.holdback >= len(a.train):
            raise TuneError(
                f"holdback={a.holdback} leaves no training dataset to search "
                f"({len(a.train)} in train=)"
            )
    a.argv = list(argv)
    a.objective = own.get("objective", "auto")
    if a.objective not in ("auto", "ate_rmse", "path_rmse", "nll"):
        raise TuneError(f"objective must be auto, ate_rmse, path_rmse or nll, got {a.objective!r}")
    a.dataset_key = own.get("dataset_key")
    if own.get("out"):
        a.out = Path(own["out"])
    if set(a.train) & set(a.test):
        raise TuneError(f"train and test share datasets: {sorted(set(a.train) & set(a.test))}")
    return a


# -- configs --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Composed:
    cfg: dict[str, Any]
    choices: dict[str, str]
    overrides: list[str]


def compose(overrides: Sequence[str]) -> Composed:
    """The resolved config of ``python -m eval OVERRIDES`` and its group choices."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from eval.overrides import check_overrides

    check_overrides(list(overrides))
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        try:
            cfg = hydra_compose("config", overrides=list(overrides), return_hydra_config=True)
        except Exception as exc:  # hydra's composition errors: one line, exit 2
            raise TuneError(f"config: {str(exc).splitlines()[0]}") from exc
        choices = {
            str(k): str(v)
            for k, v in cfg.hydra.runtime.choices.items()
            if v is not None and not str(k).startswith("hydra")
        }
        task = [str(o) for o in cfg.hydra.overrides.task]
        OmegaConf.set_struct(cfg, False)
        cfg.pop("hydra")
        try:
            plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
        except Exception as exc:  # a missing value (dataset.path=???) or interpolation
            raise TuneError(f"config: {str(exc).splitlines()[0]}") from exc
    assert isinstance(plain, dict) and task == list(overrides)
    return Composed(plain, choices, list(overrides))  # type: ignore[arg-type]


def search_space(choices: dict[str, str]) -> dict[str, str]:
    """``{config key: Optuna sweeper expression}`` declared for the chosen models."""
    space: dict[str, str] = {}
    for group in SEARCH_GROUPS:
        path = CONFIG_DIR / "search" / group / f"{choices.get(group)}.yaml"
        if path.is_file():
            doc = yaml.safe_load(path.read_text()) or {}
            space.update({str(k): str(v) for k, v in doc.items()})
    return space


def search_files(choices: dict[str, str]) -> list[str]:
    """The ``+search/<group>=<option>`` overrides that load the chosen models' search spaces."""
    return [
        f"+search/{g}={choices[g]}"
        for g in SEARCH_GROUPS
        if (CONFIG_DIR / "search" / g / f"{choices.get(g)}.yaml").is_file()
    ]


def dataset_entries(values: list[str], key: str) -> list[dict[str, Any]]:
    """``["1", "2"]`` -> ``[{key: 1}, {key: 2}]`` (numbers as numbers)."""
    out = []
    for v in values:
        val: Any = int(v) if v.lstrip("-").isdigit() else v
        out.append({key: val})
    return out


def set_key(cfg: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of ``cfg`` with ``a.b.c`` set to ``value`` (nested dicts copied on the way)."""
    parts = dotted.split(".")
    out = dict(cfg)
    node = out
    for p in parts[:-1]:
        node[p] = dict(node.get(p) or {})
        node = node[p]
    node[parts[-1]] = value
    return out


def get_key(cfg: dict[str, Any], dotted: str) -> Any:
    node: Any = cfg
    for p in dotted.split("."):
        node = node[p]
    return node


def _hydra_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    return "'" + str(v).replace("\\", "\\\\").replace("'", "\\'") + "'"


def _hydra_dict(entry: dict[str, Any]) -> str:
    return "{" + ",".join(f"{k}:{_hydra_value(v)}" for k, v in entry.items()) + "}"


def _hydra_list(entries: list[dict[str, Any]]) -> str:
    return "[" + ",".join(_hydra_dict(e) for e in entries) + "]"


# -- the search -----------------------------------------------------------------------------------


def search_command(
    overrides: list[str],
    choices: dict[str, str],
    train: list[dict[str, Any]],
    seeds: list[int],
    objective: str,
    trials: int,
    sampler_seed: int,
    sweep_dir: Path,
    first: dict[str, Any] | None = None,
    jobs: int = 1,
) -> list[str]:
    """The Optuna-sweeper command of one estimator's search (also shown in the report):
    trial 0 is ``first`` (the defaults), then TPE; ``jobs`` trials at a time in parallel."""
    launch = (
        [
            "hydra/launcher=joblib",
            f"hydra.launcher.n_jobs={jobs}",
            f"hydra.sweeper.n_jobs={jobs}",
        ]
        if jobs > 1
        else ["hydra.sweeper.n_jobs=1"]
    )
    return [
        sys.executable,
        "-m",
        "eval.tune_objective",
        "-m",
        "hydra/sweeper=optuna",
        "hydra/sweeper/sampler=tpe_defaults_first",
        *launch,
        "hydra.sweeper.direction=minimize",
        f"hydra.sweeper.n_trials={trials}",
        f"hydra.sweeper.sampler.seed={sampler_seed}",
        *([f"hydra.sweeper.sampler.first={_hydra_dict(first)}"] if first else []),
        "hydra.sweeper.study_name=tune",
        f"hydra.sweep.dir={sweep_dir}",
        "hydra.sweep.subdir=trial_${hydra.job.num}",
        "hydra.callbacks.sweep.report=false",
        "output.progress=false",
        *search_files(choices),
        f"+tune.train={_hydra_list(train)}",
        f"+tune.seeds=[{','.join(str(s) for s in seeds)}]",
        f"+tune.objective={objective}",
        *overrides,
    ]


def _search_progress(sweep_dir: Path, seen: int, trials: int, t0: float) -> int:
    """Print a line when more trials have finished; returns the number finished."""
    values = trial_values(sweep_dir)
    if len(values) > seen:
        progress(
            f"  {len(values)}/{trials} trials done, best {min(values):.4f} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
    return max(seen, len(values))


def run_search(cmd: list[str], sweep_dir: Path, trials: int = 0) -> dict[str, Any]:
    """Run the sweeper, printing a line per finished trial; its ``optimization_results.yaml``
    (best params and value)."""
    sweep_dir.mkdir(parents=True, exist_ok=True)
    env = {
        **os.environ,
        "PYTHONPATH": str(CONFIG_DIR.parent) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    }
    t0 = time.perf_counter()
    with open(sweep_dir / "search.log", "w") as log:
        # its own process group: an interrupt stops the sweeper and its trial workers together
        proc = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )
        seen = 0
        try:
            while proc.poll() is None:
                time.sleep(2.0)
                seen = _search_progress(sweep_dir, seen, trials, t0)
        except BaseException:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            proc.wait()
            raise
        _search_progress(sweep_dir, seen, trials, t0)
    results = sweep_dir / "optimization_results.yaml"
    if proc.returncode != 0 or not results.is_file():
        tail = (sweep_dir / "search.log").read_text().strip().splitlines()[-1:] or ["?"]
        raise TuneError(f"search failed (exit {proc.returncode}): {tail[0]}; see {sweep_dir}")
    data = yaml.safe_load(results.read_text())
    return {"best_params": dict(data["best_params"]), "best_value": float(data["best_value"])}


@dataclass(frozen=True)
class Trial:
    """One finished search trial: its number, searched values and mean training objective."""

    number: int
    params: dict[str, Any]
    value: float


def read_trials(sweep_dir: Path, space: dict[str, str]) -> list[Trial]:
    """The finished trials of a search, in trial order (values from each trial's
    ``.hydra/overrides.yaml``, scores from its ``objective.json``)."""
    out = []
    for d in sorted(sweep_dir.glob("trial_*"), key=lambda p: int(p.name.split("_")[1])):
        f, ov = d / "objective.json", d / ".hydra" / "overrides.yaml"
        if not (f.is_file() and ov.is_file()):
            continue
        params: dict[str, Any] = {}
        for item in yaml.safe_load(ov.read_text()) or []:
            key, _, val = str(item).partition("=")
            if key in space:
                params[key] = yaml.safe_load(val)
        out.append(
            Trial(int(d.name.split("_")[1]), params, float(json.loads(f.read_text())["mean"]))
        )
    return out


def trial_values(sweep_dir: Path) -> list[float]:
    """The mean objective of every finished trial, in trial order."""
    return [t.value for t in read_trials(sweep_dir, {})]


def fresh_seeds(used: Sequence[int], n: int) -> list[int]:
    """``n`` seeds after every seed in ``used`` (seeds no search run has seen)."""
    start = max(used, default=-1) + 1
    return list(range(start, start + n))


def is_deterministic(rows: list[dict[str, Any]]) -> bool:
    """Whether every dataset gave the same value at its first two seeds (a Kalman filter)."""
    by: dict[int, list[float]] = {}
    for r in rows:
        by.setdefault(int(r["dataset"]), []).append(float(r["value"]))
    return bool(by) and all(len(v) >= 2 and v[0] == v[1] for v in by.values())


@dataclass
class Selection:
    """How the tuned configuration was chosen.

    ``candidates``: the best trials by their search score, each re-run on ``rerank_seeds`` (a
    stochastic filter); ``chosen``: the candidate best there; ``accept_default`` and
    ``accept_chosen``: the defaults and the chosen candidate on the searched training datasets
    at ``accept_seeds``, seeds neither the search nor the re-ranking saw (paired per dataset
    and seed); ``held``: the training datasets held back from the search, on which
    ``held_default`` and ``held_chosen`` are the defaults and the chosen values at
    ``held_seeds`` (``held_rows`` per dataset and seed). The chosen values are adopted only if
    they beat the defaults on both (``adopted``)."""

    deterministic: bool
    search_seeds: list[int]
    rerank_seeds: list[int]
    accept_seeds: list[int]
    candidates: list[dict[str, Any]]
    chosen: dict[str, Any]
    accept_default: float
    accept_chosen: float
    accept_rows: list[dict[str, Any]]
    adopted: bool
    reason: str
    held: list[dict[str, Any]] = field(default_factory=list)
    held_seeds: list[int] = field(default_factory=list)
    held_default: float = math.nan
    held_chosen: float = math.nan
    held_rows: list[dict[str, Any]] = field(default_factory=list)
    margin: float = 0.0
    accept_gain_se: float = math.nan
    held_gain_se: float = math.nan


def paired_gain(rows: list[dict[str, Any]]) -> tuple[float, float]:
    """The mean gain ``default - chosen`` over paired rows and its standard error (NaN with
    fewer than two rows)."""
    diffs = [float(r["default"]) - float(r["chosen"]) for r in rows]
    if not diffs:
        return math.nan, math.nan
    mean = sum(diffs) / len(diffs)
    if len(diffs) < 2:
        return mean, math.nan
    var = sum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1)
    return mean, math.sqrt(var / len(diffs))


def beats(rows: list[dict[str, Any]], margin: float) -> bool:
    """Whether the chosen values beat the defaults over the paired runs of a stochastic
    filter: a positive mean gain, larger than ``margin`` standard errors of it (seed noise
    alone rarely gives a gain of two standard errors; ``margin=0``: any positive gain)."""
    gain, se = paired_gain(rows)
    return gain > 0 and not (math.isfinite(se) and gain <= margin * se)


def _with(cfg: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    out = cfg
    for k, v in params.items():
        out = set_key(out, k, v)
    return out


def _paired(
    d_rows: list[dict[str, Any]], c_rows: list[dict[str, Any]], entries: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The defaults' and the chosen values' runs side by side, per dataset and seed (``dataset``
    the entry itself where ``entries`` are given, else its index)."""
    return [
        {
            "dataset": entries[a["dataset"]] if entries else a["dataset"],
            "seed": a["seed"],
            "default": a["value"],
            "chosen": b["value"],
        }
        for a, b in zip(d_rows, c_rows, strict=True)
    ]


def held_back_check(
    cfg: dict[str, Any],
    chosen: dict[str, Any],
    held: list[dict[str, Any]],
    seeds: list[int],
    objective: str,
    pool: Workers | None = None,
) -> tuple[float, float, list[dict[str, Any]]]:
    """The defaults and the chosen values on the held-back training datasets ``held`` at
    ``seeds``: ``(default mean, chosen mean, paired rows)``."""
    from eval.tune_objective import evaluate

    d_mean, d_rows = evaluate(cfg, held, seeds, objective, pool)
    c_mean, c_rows = evaluate(_with(cfg, chosen), held, seeds, objective, pool)
    return d_mean, c_mean, _paired(d_rows, c_rows, held)


HELD_LOST = "but not on the held-back training data"


def select(
    cfg: dict[str, Any],
    trials: list[Trial],
    defaults: dict[str, Any],
    train: list[dict[str, Any]],
    search_seeds: list[int],
    deterministic: bool,
    train_default: float,
    objective: str,
    top: int,
    recheck: int,
    held: list[dict[str, Any]] | None = None,
    pool: Workers | None = None,
    margin: float = 0.0,
    held_seeds: int | None = None,
) -> Selection:
    """Choose the tuned values among the search's trials, and decide whether to adopt them.

    ``train`` are the datasets the search ran on, ``held`` the training datasets held back from
    it. A stochastic filter's search score is a mean over a few seeds, so the best of many
    trials is partly the luckiest; its ``top`` best trials are re-run on ``recheck`` fresh
    seeds and the best there is chosen. The chosen values are then compared with the defaults
    on another ``recheck`` fresh seeds on ``train`` and on ``held_seeds`` (default ``recheck``)
    seeds on ``held``, and adopted only if they beat them on both (a mean gain above ``margin``
    standard errors, :func:`beats`). A deterministic filter's scores are exact: its best trial
    is adopted if it beats the defaults on ``train`` (its search score) and on ``held``."""
    from eval.tune_objective import FAILED, evaluate

    held = list(held or [])
    ok = sorted((t for t in trials if t.value < FAILED), key=lambda t: (t.value, t.number))
    if not ok:
        return Selection(
            deterministic,
            search_seeds,
            [],
            [],
            [],
            dict(defaults),
            train_default,
            math.nan,
            [],
            False,
            "no trial ran",
            held,
        )
    if deterministic:
        best = ok[0]
        adopted = best.value < train_default and best.params != defaults
        reason = (
            "the best trial beats the defaults on the searched training data"
            if adopted
            else "no trial beat the defaults on the training data"
        )
        seeds = search_seeds[:1]
        hd = hc = math.nan
        hrows: list[dict[str, Any]] = []
        if adopted and held:
            progress("  checking the best trial on the held-back training data")
            hd, hc, hrows = held_back_check(cfg, best.params, held, seeds, objective, pool)
            adopted = hc < hd
            reason += " and on the held-back training data" if adopted else f" {HELD_LOST}"
        return Selection(
            True,
            search_seeds,
            [],
            [],
            [{"trial": best.number, "params": best.params, "search": best.value}],
            dict(best.params),
            train_default,
            best.value,
            [],
            adopted,
            reason,
            held,
            seeds if held else [],
            hd,
            hc,
            hrows,
        )
    rerank = fresh_seeds(search_seeds, recheck)
    accept = fresh_seeds(rerank, recheck)
    candidates = []
    progress(f"  re-running the {min(top, len(ok))} best trials on fresh seeds {rerank}")
    for t in ok[:top]:
        mean, _rows = evaluate(_with(cfg, t.params), train, rerank, objective, pool)
        candidates.append(
            {"trial": t.number, "params": t.params, "search": t.value, "rerank": mean}
        )
    pick = min(candidates, key=lambda c: (c["rerank"], c["search"]))
    chosen = dict(pick["params"])
    if chosen == defaults:
        return Selection(
            False,
            search_seeds,
            rerank,
            accept,
            candidates,
            chosen,
            math.nan,
            math.nan,
            [],
            False,
            "the defaults were the best candidate",
            held,
        )
    progress(f"  checking trial {pick['trial']} against the defaults on seeds {accept}")
    d_mean, d_rows = evaluate(cfg, train, accept, objective, pool)
    c_mean, c_rows = evaluate(_with(cfg, chosen), train, accept, objective, pool)
    rows = _paired(d_rows, c_rows, [])
    adopted = beats(rows, margin)
    by = f" by more than {margin:g} standard errors" if margin > 0 else ""
    reason = (
        f"the chosen values beat the defaults{by} on fresh seeds of the searched training data"
        if adopted
        else f"the chosen values did not beat the defaults{by} on fresh seeds of the training data"
    )
    hd = hc = math.nan
    hrows = []
    hseeds: list[int] = []
    if adopted and held:
        progress("  checking it on the held-back training data")
        hseeds = fresh_seeds(rerank, held_seeds or recheck)
        hd, hc, hrows = held_back_check(cfg, chosen, held, hseeds, objective, pool)
        adopted = beats(hrows, margin)
        reason += " and on the held-back training data" if adopted else f" {HELD_LOST}"
    return Selection(
        False,
        search_seeds,
        rerank,
        accept,
        candidates,
        chosen,
        d_mean,
        c_mean,
        rows,
        adopted,
        reason,
        held,
        hseeds if hrows else [],
        hd,
        hc,
        hrows,
        margin,
        paired_gain(rows)[1],
        paired_gain(hrows)[1],
    )


def choose_objective(requested: str, cfg: dict[str, Any], entry: dict[str, Any]) -> str:
    """``auto``: ``ate_rmse`` with ground truth, else ``path_rmse`` with an expected path,
    else ``nll``; from the first training dataset."""
    if requested != "auto":
        return requested
    from eval import wiring
    from eval.tune_objective import merged_dataset

    ep = wiring.build_dataset(merged_dataset(cfg["dataset"], entry))
    if ep.has_truth:
        return "ate_rmse"
    if ep.scenario.expected_path is not None:
        return "path_rmse"
    return "nll"


# -- presets and held-out runs -------------------------------------------------------------------


def write_preset(
    path: Path, cfg: dict[str, Any], choices: dict[str, str], params: dict[str, Any], header: str
) -> None:
    """An experiment overlay holding the whole tuned configuration (every group's values)."""
    from datasets.atomic import atomic_write_text

    body: dict[str, Any] = {
        "defaults": [
            {f"override /{g}": choices[g]}
            for g in choices
            if g not in ("experiment",) and "/" not in g
        ]
    }
    tuned = cfg
    for k, v in params.items():
        tuned = set_key(tuned, k, v)
    for k, v in tuned.items():
        if k not in ("seed", "output", "tune"):
            body[k] = v
    text = "# @package _global_\n" + "".join(f"# {ln}\n" for ln in header.splitlines())
    atomic_write_text(path, text + yaml.safe_dump(body, sort_keys=False))


def _heldout_run(run_cfg: dict[str, Any], run_dir: Path) -> None:
    """One held-out run into ``run_dir`` (its dataset read once per process)."""
    from eval.runner import run
    from eval.tune_objective import episode_of

    run(run_cfg, run_dir, episode=episode_of(run_cfg["dataset"]))


def heldout_runs(
    label: str,
    cfg: dict[str, Any],
    params: dict[str, Any],
    base_overrides: list[str],
    test: list[dict[str, Any]],
    seeds: list[int],
    out: Path,
    pool: Workers | None = None,
) -> int:
    """Run ``cfg`` with ``params`` on every held-out dataset and seed (in ``pool``'s worker
    processes if given); returns runs made (finished runs of the same config are kept)."""
    from datasets.atomic import atomic_write_text
    from eval.sweep import resume_status
    from eval.tune_objective import merged_dataset

    todo = []
    base = cfg
    for k, v in params.items():
        base = set_key(base, k, v)
    for i, entry in enumerate(test):
        for s in seeds:
            run_dir = out / label / f"test{i}_seed{s}"
            run_cfg = {
                **base,
                "dataset": merged_dataset(base["dataset"], entry),
                "seed": int(s),
                "output": {**base.get("output", {}), "plots": False, "progress": False},
            }
            if resume_status(run_dir, run_cfg).skip:
                continue
            ovs = [
                *base_overrides,
                *(f"{k}={_hydra_value(v)}" for k, v in params.items()),
                *(f"dataset.{k}={_hydra_value(v)}" for k, v in entry.items()),
                f"seed={s}",
            ]
            (run_dir / ".hydra").mkdir(parents=True, exist_ok=True)
            atomic_write_text(run_dir / ".hydra" / "overrides.yaml", yaml.safe_dump(ovs))
            todo.append((run_cfg, run_dir))
    if pool is None:
        for run_cfg, run_dir in todo:
            _heldout_run(run_cfg, run_dir)
    else:
        pool.map(_heldout_run, todo)
    return len(todo)


def heldout_values(
    out: Path, label: str, n_test: int, seeds: list[int], objective: str
) -> list[list[float]]:
    """The objective of the finished held-out runs ``label``, per held-out dataset and seed."""
    from eval.tune_objective import score

    return [
        [score(_metrics(out / label / f"test{i}_seed{s}"), objective) for s in seeds]
        for i in range(n_test)
    ]


def _metrics(run_dir: Path) -> dict[str, Any]:
    return dict(json.loads((run_dir / "metrics.json").read_text()))


# -- the report -----------------------------------------------------------------------------------


@dataclass
class EstimatorResult:
    estimator: str
    objective: str
    space: dict[str, str]
    defaults: dict[str, Any]
    best: dict[str, Any]
    train_default: float
    train_best: float
    kept_default: bool
    trials: list[float]
    command: list[str]
    preset: Path
    search_s: float
    heldout_s: float
    selection: Selection
    search_cpu: float
    heldout_cpu: float


def rerun_hint(args: TuneArgs) -> str:
    """The override that picks the first held-out dataset, e.g. ``dataset.robot=4``."""
    entry = dataset_entries(args.test[:1], args.dataset_key or "path")[0]
    return " ".join(f"dataset.{k}={_hydra_value(v)}" for k, v in entry.items())


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _decision(r: EstimatorResult) -> str:
    sel = r.selection
    if not sel.adopted:
        return f"defaults kept ({sel.reason})"
    return "tuned adopted"


def _gain_text(rows: list[dict[str, Any]], margin: float) -> str:
    """``"; gain 0.0012 ± 0.0008 (standard error; needed: > 2 × SE)"`` over paired rows of a
    stochastic filter's check (empty where there is no standard error)."""
    gain, se = paired_gain(rows)
    if not math.isfinite(se):
        return ""
    return f"; gain {gain:+.4f} ± {se:.4f} (standard error; needed: > {margin:g} × SE)"


def _held_check(r: EstimatorResult) -> str:
    """The held-back training datasets' objective, default → chosen (— where not run)."""
    sel = r.selection
    if math.isfinite(sel.held_chosen):
        return f"{sel.held_default:.4f} → {sel.held_chosen:.4f}"
    return "—"


def _train_check(r: EstimatorResult) -> str:
    """The training objective behind the decision: fresh seeds for a stochastic filter."""
    sel = r.selection
    if sel.deterministic:
        return f"{r.train_default:.4f} → {r.train_best:.4f}"
    if math.isfinite(sel.accept_chosen):
        return f"{sel.accept_default:.4f} → {sel.accept_chosen:.4f}"
    return "—"


def summary_rows(runs: Any, results: list[EstimatorResult], metric: str, name: str) -> list[dict]:
    """One row per estimator: held-out metric at the defaults and tuned, the decision, the
    training check and the time spent."""
    import pandas as pd

    from eval.stats import metric_interval

    summary = []
    for r in results:
        sub = runs[runs["label"].str.startswith(f"{r.estimator}-")]
        cells: dict[str, Any] = {"estimator": r.estimator}
        vals = {}
        for lab in ("default", "tuned"):
            v = pd.to_numeric(sub[sub["label"] == f"{r.estimator}-{lab}"][metric], errors="coerce")
            ci = metric_interval(metric, v.tolist())
            vals[lab] = ci
            cells[f"held-out {name}, {lab}"] = (
                f"{ci.mean:.4f} [{ci.lo:.4f}, {ci.hi:.4f}]"
                if math.isfinite(ci.lo)
                else f"{ci.mean:.4f}"
            )
        ok = vals["tuned"].mean <= vals["default"].mean
        cells["tuned ≤ default"] = "yes" if ok else "NO"
        cells["decision"] = _decision(r)
        cells[f"train {r.objective}, decisive check: default → tuned"] = _train_check(r)
        if any(x.selection.held for x in results):
            cells[f"held-back train {r.objective}: default → tuned"] = _held_check(r)
        cells["wall / CPU [s]"] = (
            f"{r.search_s + r.heldout_s:.0f} / {r.search_cpu + r.heldout_cpu:.0f}"
        )
        summary.append(cells)
    return summary


def spread_deterministic(runs: Any, results: list[EstimatorResult], seeds: list[int]) -> Any:
    """``runs`` with a deterministic estimator's held-out run repeated at every seed of
    ``seeds`` it was not run at, where its runs on that dataset all gave the same value (it
    ran at two seeds; :func:`tune_one`): the same table as running it at every seed, so that it
    pairs with a stochastic filter's runs seed by seed."""
    import pandas as pd

    parts = [runs]
    for r in results:
        if not r.selection.deterministic:
            continue
        metric = {"nll": "mean_log_likelihood_per_row"}.get(r.objective, r.objective)
        for lab in (f"{r.estimator}-default", f"{r.estimator}-tuned"):
            for _ds, g in runs[runs["label"] == lab].groupby("dataset_id", sort=False):
                if g[metric].nunique(dropna=False) != 1:
                    continue
                have = {int(x) for x in g["seed"]}
                parts += [g.iloc[:1].assign(seed=s) for s in seeds if s not in have]
    return pd.concat(parts, ignore_index=True) if len(parts) > 1 else runs


def write_tune_report(
    out: Path, results: list[EstimatorResult], args: TuneArgs, total_s: float, total_cpu: float
) -> tuple[Path, Any]:
    """``tune_report.md``: default against tuned on the held-out runs, and the ranking; also
    returns the report (its blocks feed the results page)."""
    import pandas as pd

    from datasets.atomic import atomic_write_text
    from eval.report import Doc, collect_runs, format_table
    from eval.stats import comparison_rows, metric_interval, ranking, verdict

    col = collect_runs(out / "heldout")
    runs = col.runs
    runs["label"] = [str(d).split("/")[0] for d in runs["run_dir"]]
    made = runs
    runs = spread_deterministic(runs, results, args.test_seeds)
    objective = results[0].objective if results else "ate_rmse"
    metric = {"nll": "mean_log_likelihood_per_row"}.get(objective, objective)
    name = {"ate_rmse": "ATE RMSE", "path_rmse": "path RMSE"}.get(metric, metric)
    doc = Doc(title=f"Tuning report: {out.name}")
    searched, held_back = split_train(args)
    held_text = (
        f" The search ran on `{', '.join(searched)}`; `{', '.join(held_back)}` "
        "were held back from it for the adoption check: the chosen values are adopted only if "
        "they also beat the defaults there (a stochastic filter: at the check's fresh seeds)."
        if held_back
        else " No training dataset was held back from the search (fewer than three)."
    )
    when = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    doc.para(
        f"Written {when}. Training datasets `{', '.join(args.train)}`, held-out datasets "
        f"`{', '.join(args.test)}` (by `{args.dataset_key}`); {args.trials} Optuna trials per "
        f"estimator (TPE; trial 0 is the defaults), each scored as the mean {objective} over the "
        f"training datasets and filter seeds {args.seeds} (one seed for a deterministic filter); "
        f"for a particle filter the {args.top} best trials re-run on {args.recheck} fresh seeds "
        f"and the best of them checked against the defaults on {args.recheck} further fresh "
        f"seeds; held-out seeds {args.test_seeds} (a deterministic filter runs the first two; "
        f"where they agree, that run stands for every seed). Time in all: {total_s:.0f} s wall, "
        f"{total_cpu:.0f} s CPU. Common overrides: `{' '.join(args.overrides) or '(none)'}`."
        + held_text
    )
    doc.heading("Default against tuned, held-out data")
    doc.table(pd.DataFrame(summary_rows(runs, results, metric, name)))
    doc.para(
        "Means over held-out datasets and seeds with their 95% intervals (bootstrap for "
        "errors); the paired tests below match every tuned run with the default run of the "
        "same dataset and seed. The decisive check is the training objective the adoption "
        "rests on: for a stochastic filter the defaults and the chosen values on training "
        "seeds that neither the search nor the choice among its best trials saw; for a "
        "deterministic filter the exact training objective. Where training data were held back "
        "from the search, the chosen values must beat the defaults there too (the held-back "
        "column; — where the first check already failed or the defaults were chosen)."
    )
    for r in results:
        sub = runs[runs["label"].str.startswith(f"{r.estimator}-")].copy()
        sub["group"] = sub["label"].str.removeprefix(f"{r.estimator}-")
        doc.heading(f"{r.estimator}", 3)
        for key, mname, unit in (
            (metric, name, "m"),
            ("heading_rmse", "heading RMSE", "rad"),
            ("rpe_dist_trans_rmse", "RPE per window (translation)", "m"),
            ("nees_in_bounds", "NEES in bounds (not lower-is-better: 0.95 is ideal)", ""),
        ):
            if key not in sub or pd.to_numeric(sub[key], errors="coerce").notna().sum() == 0:
                continue
            if key == "nees_in_bounds":
                parts = []
                for lab in ("default", "tuned"):
                    s = sub[sub["group"] == lab]
                    ci = metric_interval(key, s[key].tolist(), s.get("nees_steps"))
                    parts.append(f"{lab} {ci.mean:.2f} [{ci.lo:.2f}, {ci.hi:.2f}]")
                doc.para(f"NEES in 95% bounds (0.95 when consistent): {'; '.join(parts)}.")
                continue
            _s, cmp = ranking(sub, "group", key, mname)
            for _, row in cmp.iterrows():
                doc.para(verdict(row, mname, unit))
        sel = r.selection
        doc.para(f"Decision: {_decision(r)}.")
        if sel.held and math.isfinite(sel.held_chosen):
            doc.para(
                f"Held-back training data ({args.dataset_key} "
                f"{', '.join(str(v) for e in sel.held for v in e.values())}, not searched), "
                f"seeds {sel.held_seeds}: defaults {sel.held_default:.4f}, chosen "
                f"{sel.held_chosen:.4f}"
                f"{'' if sel.deterministic else _gain_text(sel.held_rows, sel.margin)}."
            )
        if not sel.deterministic and sel.candidates:
            doc.para(
                f"The {len(sel.candidates)} best trials by their search score (seeds "
                f"{sel.search_seeds}), re-run on fresh seeds {sel.rerank_seeds}; the best "
                f"there was checked against the defaults on seeds {sel.accept_seeds}: "
                + (
                    f"defaults {sel.accept_default:.4f}, chosen {sel.accept_chosen:.4f}"
                    f"{_gain_text(sel.accept_rows, sel.margin)}."
                    if math.isfinite(sel.accept_chosen)
                    else "not needed (the defaults were the best candidate)."
                )
            )
            doc.table(
                pd.DataFrame(
                    [
                        {
                            "trial": c["trial"],
                            f"search {r.objective}": f"{c['search']:.4f}",
                            f"fresh seeds {r.objective}": f"{c['rerank']:.4f}",
                        }
                        for c in sel.candidates
                    ]
                )
            )
        changed = {k: (r.defaults.get(k), sel.chosen.get(k)) for k in r.space}
        doc.code(
            "\n".join(
                f"{k}: {_fmt(a)} -> {_fmt(b)}   # searched {r.space[k]}"
                for k, (a, b) in changed.items()
            ),
            "yaml",
        )
        doc.para(
            f"Preset: `{r.preset}`; rerun it with `python -m eval --config-dir "
            f"{r.preset.parent.parent} experiment={r.preset.stem}` (plus a dataset choice such "
            f"as `{rerun_hint(args)}`). The search: "
            f"`{' '.join(shlex.quote(c) for c in r.command[1:])}`."
        )
        best_so_far = [min(r.trials[: i + 1]) for i in range(len(r.trials))]
        if best_so_far:
            doc.para(
                "Best search score after 1, 5, 10, ... trials: "
                + ", ".join(
                    f"{best_so_far[i]:.4f}"
                    for i in range(len(best_so_far))
                    if i in (0, 4) or (i + 1) % 10 == 0 or i == len(best_so_far) - 1
                )
                + f" (trial 0, the defaults: {r.trials[0]:.4f})."
            )
    tuned = runs[runs["label"].str.endswith("-tuned")].copy()
    default = runs[runs["label"].str.endswith("-default")].copy()
    doc.heading("Ranking of the estimators on the held-out data")
    for what, sub in (("tuned", tuned), ("default", default)):
        if sub["estimator"].nunique() < 2:
            continue
        sentence, cmp = ranking(sub, "estimator", metric, name)
        doc.para(f"With {what} parameters: {sentence}")
        doc.table(pd.DataFrame(comparison_rows(cmp, name, "m")))
    doc.heading("Held-out comparison table")
    from eval.report import comparison_table

    for _ds, g in made.groupby("dataset_id", sort=False):
        doc.para(f"Dataset `{g['dataset'].iloc[0]}`:")
        doc.table(format_table(comparison_table(g)))
    path = out / TUNE_REPORT
    atomic_write_text(path, doc.to_markdown())
    return path, doc


def write_results_markdown(
    path: Path, doc: Any, args: TuneArgs, total_s: float, total_cpu: float
) -> None:
    """A results page (docs/results/) from the tuning report: the command, the machine, the
    time taken, and the report's tables and verdicts (held-out comparison table left out)."""
    from eval.report import Doc
    from eval.resultsdoc import command_line, write_results_page

    body = Doc(title="")
    keep = True
    for kind, val in doc.blocks:
        if kind == "h" and val[1] == "Held-out comparison table":
            keep = False
        elif kind == "h":
            keep = True
        if keep:
            body.blocks.append((kind, (val[0] + 1, val[1]) if kind == "h" else val))
    text = body.to_markdown().split("\n", 2)[2]  # without the empty title
    write_results_page(
        path,
        f"Tuning on training data, judged on held-out data ({', '.join(args.estimators)})",
        command_line("eval.tune", args.argv),
        [
            f"The whole recipe took {total_s:.0f} s wall and {total_cpu:.0f} s CPU "
            f"(this process and its children) with `jobs={args.jobs}`. What the columns mean: "
            "[tuning how-to](../how-to/tuning.md#reading-the-report)."
        ],
        text.splitlines(),
    )


# -- main -----------------------------------------------------------------------------------------


RESULT = "result.json"


def fingerprint(estimator: str, args: TuneArgs, cfg: dict[str, Any], objective: str) -> str:
    """What an estimator's result depends on: its resolved config and the tuner's arguments."""
    import hashlib

    what = {
        "estimator": estimator,
        "cfg": cfg,
        "objective": objective,
        **{
            k: getattr(args, k)
            for k in (
                "train",
                "test",
                "seeds",
                "test_seeds",
                "trials",
                "sampler_seed",
                "top",
                "recheck",
                "dataset_key",
                "holdback",
                "margin",
                "held_seeds",
            )
        },
    }
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()


def save_result(path: Path, r: EstimatorResult, stamp: str) -> None:
    """``OUT/<est>/result.json``: the finished estimator, reused by a rerun with the same
    config and arguments (e.g. after tuning the estimators one per command)."""
    from datasets.atomic import atomic_write_text

    data = {k: getattr(r, k) for k in r.__dataclass_fields__ if k != "selection"}
    data["preset"] = str(r.preset)
    data["selection"] = r.selection.__dict__
    atomic_write_text(
        path, json.dumps({"fingerprint": stamp, "result": data}, indent=1, default=str) + "\n"
    )


def load_result(path: Path, stamp: str) -> EstimatorResult | None:
    """The saved result at ``path`` if it was made with the same fingerprint, else ``None``."""
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
        if doc.get("fingerprint") != stamp:
            return None
        data = dict(doc["result"])
        data["preset"] = Path(data["preset"])
        data["selection"] = Selection(**data["selection"])
        return EstimatorResult(**data)
    except (OSError, ValueError, TypeError, KeyError):
        return None


def cpu_seconds(pool: Workers | None = None) -> float:
    """CPU time of this process and its finished children (user + system), and of the tasks
    ``pool``'s workers ran, in seconds."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system + (pool.cpu_s if pool else 0.0)


def tune_one(
    estimator: str, args: TuneArgs, out: Path, pool: Workers | None = None
) -> EstimatorResult:
    """Search, selection, preset and held-out runs of one estimator."""
    from eval.tune_objective import evaluate

    base = compose([*args.overrides, f"estimator={estimator}"])
    space = search_space(base.choices)
    if not space:
        raise TuneError(
            f"no search space for motion={base.choices.get('motion')} and "
            f"measurement={base.choices.get('measurement')} (configs/search/<group>/<option>.yaml)"
        )
    ds_name = str(base.cfg["dataset"].get("name"))
    key = args.dataset_key or DATASET_KEYS.get(ds_name)
    if key is None:
        raise TuneError(f"say which dataset key train=/test= set: dataset_key=... ({ds_name})")
    args.dataset_key = key
    searched, held_back = split_train(args)
    train = dataset_entries(searched, key)
    held = dataset_entries(held_back, key)
    test = dataset_entries(args.test, key)
    objective = choose_objective(args.objective, base.cfg, train[0])
    stamp = fingerprint(estimator, args, base.cfg, objective)
    done = load_result(out / estimator / RESULT, stamp)
    if done is not None:
        return done
    t0, c0 = time.perf_counter(), cpu_seconds(pool)
    quiet = set_key(base.cfg, "output", {**base.cfg.get("output", {}), "progress": False})
    defaults = {k: get_key(base.cfg, k) for k in space}
    # two runs of the defaults tell a deterministic filter from a stochastic one
    two = args.seeds[:2] if len(args.seeds) >= 2 else [args.seeds[0], args.seeds[0] + 1]
    progress(
        f"  {estimator}: searching on {key} {', '.join(searched)}"
        + (f"; {key} {', '.join(held_back)} held back for the adoption check" if held_back else "")
    )
    deterministic = is_deterministic(evaluate(quiet, train[:1], two, objective, pool)[1])
    search_seeds = args.seeds[:1] if deterministic else list(args.seeds)
    cmd = search_command(
        [*args.overrides, f"estimator={estimator}"],
        base.choices,
        train,
        search_seeds,
        objective,
        args.trials,
        args.sampler_seed,
        out / estimator / "search",
        first=defaults,
        jobs=args.jobs,
    )
    run_search(cmd, out / estimator / "search", args.trials)
    trials = read_trials(out / estimator / "search", space)
    # trial 0 ran the defaults on the search's datasets and seeds: the score to beat
    if trials and trials[0].number == 0 and trials[0].params == defaults:
        train_default = trials[0].value
    else:
        train_default = evaluate(quiet, train, search_seeds, objective, pool)[0]
    sel = select(
        quiet,
        trials,
        defaults,
        train,
        search_seeds,
        deterministic,
        train_default,
        objective,
        args.top,
        args.recheck,
        held,
        pool,
        args.margin,
        args.held_seeds,
    )
    best = sel.chosen if sel.adopted else {}
    from datasets.atomic import atomic_write_text

    atomic_write_text(
        out / estimator / "selection.json",
        json.dumps({"train_default": train_default, **sel.__dict__}, indent=1, default=str) + "\n",
    )
    search_s, search_cpu = time.perf_counter() - t0, cpu_seconds(pool) - c0
    preset = out / "presets" / "experiment" / f"tuned_{estimator}.yaml"
    header = (
        f"{estimator} tuned by python -m eval.tune on {key} {', '.join(args.train)} "
        f"({objective}; {'tuned values adopted' if sel.adopted else 'defaults kept'}: "
        f"{sel.reason}).\n"
        f"Rerun: python -m eval --config-dir {preset.parent.parent} experiment={preset.stem}"
    )
    write_preset(preset, base.cfg, base.choices, best, header)
    t1, c1 = time.perf_counter(), cpu_seconds(pool)
    progress(f"  {estimator}: held-out runs on {key} {', '.join(args.test)}")
    for label, params in ((f"{estimator}-default", {}), (f"{estimator}-tuned", best)):
        seeds = list(args.test_seeds)
        if deterministic and len(seeds) > 2:
            # two seeds show that the held-out runs repeat too; then one run stands for all
            two_runs = seeds[:2]
            heldout_runs(
                label, base.cfg, params, base.overrides, test, two_runs, out / "heldout", pool
            )
            values = heldout_values(out / "heldout", label, len(test), two_runs, objective)
            if all(v[0] == v[1] for v in values):
                seeds = two_runs
        heldout_runs(label, base.cfg, params, base.overrides, test, seeds, out / "heldout", pool)
    result = EstimatorResult(
        estimator=estimator,
        objective=objective,
        space=space,
        defaults=defaults,
        best={**defaults, **best},
        train_default=train_default,
        train_best=min([t.value for t in trials] + [train_default]),
        kept_default=not sel.adopted,
        trials=[t.value for t in trials],
        command=cmd,
        preset=preset,
        search_s=search_s,
        heldout_s=time.perf_counter() - t1,
        selection=sel,
        search_cpu=search_cpu,
        heldout_cpu=cpu_seconds(pool) - c1,
    )
    save_result(out / estimator / RESULT, result, stamp)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    t0, c0 = time.perf_counter(), cpu_seconds()
    pool: Workers | None = None
    try:
        args = parse_args(argv)
        if args.jobs > 1:
            from eval.tune_objective import Workers

            # the runs outside the search (the choice, the checks, the held-out runs)
            pool = Workers(args.jobs)
        stamp = _dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
        out = args.out or Path("outputs") / "tune" / stamp
        out.mkdir(parents=True, exist_ok=True)
        results = []
        inside_s = inside_cpu = 0.0
        for est in args.estimators:
            print(f"tuning {est} ({args.trials} trials)...", flush=True)
            w, c = time.perf_counter(), cpu_seconds(pool)
            r = tune_one(est, args, out, pool)
            inside_s += time.perf_counter() - w
            inside_cpu += cpu_seconds(pool) - c
            print(
                f"  {est}: train {r.objective} {r.train_default:.4f} -> best trial "
                f"{r.train_best:.4f}; {_decision(r)}; search {r.search_s:.0f} s "
                f"(CPU {r.search_cpu:.0f} s), held-out {r.heldout_s:.0f} s "
                f"(CPU {r.heldout_cpu:.0f} s); preset {r.preset}",
                flush=True,
            )
            results.append(r)
        if pool is not None:
            # its workers exit: from here on their whole CPU time (start-up too) is in the
            # children's times
            pool.close()
            pool = None
        from eval.report import write_report

        write_report(out / "heldout")
        # the recipe's time: every estimator's own (also one finished by an earlier command with
        # the same arguments) plus this command's reading, reports and pages
        total_s = sum(x.search_s + x.heldout_s for x in results) + (
            time.perf_counter() - t0 - inside_s
        )
        total_cpu = sum(x.search_cpu + x.heldout_cpu for x in results) + (
            cpu_seconds() - c0 - inside_cpu
        )
        path, doc = write_tune_report(out, results, args, total_s, total_cpu)
        if args.markdown is not None:
            write_results_markdown(args.markdown, doc, args, total_s, total_cpu)
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        if pool is not None:
            pool.close()
    print(f"tuning report: {path}\n  held-out runs: {out / 'heldout' / 'report.md'}")
    print(f"  wall time {time.perf_counter() - t0:.0f} s, CPU {cpu_seconds() - c0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
