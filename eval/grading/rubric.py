"""The instructor's rubric: a YAML list of tests, validated before any student code runs.

Recommended import: ``from eval.grading.rubric import load_rubric, Rubric, TestSpec``.

Format (every key of a test may also be set once under ``defaults``)::

    name: lab4-pf                 # shown in results and reports
    visibility: visible           # top-level Gradescope visibility (default visible)
    import_time_limit: 30         # s to start Python and import a submission
    defaults: {particles: 500, start: unknown, seed: 0, time_limit: 60, memory_mb: 2048}
    tests:
      - name: default dataset, known start
        dataset: {name: csv, path: null}       # null: the bundled default dataset
        # or: {name: sim, seed: 11, n_steps: 600, compass_sigma: 0.03, lidar_miss: 0.1}
        particles: 1000                        # the budget passed to make_estimator
        start: known                           # known | unknown (the prior given to reset)
        seed: 3                                # the generator given to reset
        metric: path_rmse                      # see METRICS
        full_credit: 0.15                      # metric <= this: all the points
        zero_credit: 0.60                      # metric >= this: none; linear in between
        points: 10
        time_limit: 30                         # wall s for make_estimator + reset + steps
        cpu_limit: 30                          # CPU s for the same (default: time_limit)
        memory_mb: 2048                        # memory of the child (all its processes)
        cpu_budget: 3                          # CPU s allowed: 3 x the reference's at the
                                               # same particles (null: no compute budget)
        repeat_steps: 30                       # steps of a second run checking determinism
        visibility: visible                    # visible | hidden | after_due_date | after_published
        options: {}                            # passed to the submission as context.options
        tags: [public]

A rubric may also name a **leaderboard** (Gradescope's ``leaderboard`` field of
``results.json``, and the leaderboard table of the class report)::

    leaderboard:
      - {name: Score, value: score}                       # total points (higher is better)
      - {name: "ATE, new run (m)", test: "hidden: a new run"}   # that test's metric
      - {name: "Small budget (m)", test: 7, order: asc}   # a test by number; asc: lower wins

``value`` is ``score`` or ``percent`` (order ``desc`` by default); ``test`` is a test's name or
number, whose metric value is shown (order ``asc`` by default: every metric is lower-is-better);
a test that did not run shows ``n/a``.

``dataset`` is exactly a ``python -m eval`` dataset config (:data:`eval.wiring.DATASETS`), so
hidden data need not sit on disk: a simulator seed and noise settings regenerate it, bit for
bit, at grading time. A relative ``path`` (or MRCLAM's ``root``) is resolved against the
rubric's folder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from eval import paths
from eval.grading import GradingError
from eval.metrics import TRAJECTORY_METRICS

REPO_ROOT = Path(__file__).resolve().parents[2]
#: Where named rubrics live: ``rubric=default`` is ``configs/grading/default.yaml``.
RUBRIC_DIR = paths.config_dir() / "grading"

#: Metrics a test can score on (all: lower is better; metres or radians).
METRICS = {name: m.description for name, m in TRAJECTORY_METRICS.items()}
TRUTH_METRICS = {name for name, m in TRAJECTORY_METRICS.items() if m.needs == "truth"}
VISIBILITIES = ("visible", "hidden", "after_due_date", "after_published")

TEST_KEYS = {
    "name",
    "dataset",
    "particles",
    "start",
    "seed",
    "metric",
    "full_credit",
    "zero_credit",
    "points",
    "time_limit",
    "cpu_limit",
    "memory_mb",
    "visibility",
    "options",
    "tags",
    "start_margin",
    "cpu_budget",
    "repeat_steps",
}
TOP_KEYS = {
    "name",
    "description",
    "visibility",
    "import_time_limit",
    "defaults",
    "tests",
    "leaderboard",
}
#: What a leaderboard entry can show besides a test's metric value.
LEADERBOARD_VALUES = ("score", "percent")
REQUIRED = ("name", "dataset", "metric", "full_credit", "zero_credit", "points")


@dataclass(frozen=True, kw_only=True)
class TestSpec:
    """One rubric test (see the module docstring for the keys)."""

    __test__ = False  # not a pytest test class

    number: int
    name: str
    dataset: dict[str, Any]
    metric: str
    full_credit: float
    zero_credit: float
    points: float
    particles: int = 500
    start: str = "unknown"
    seed: int = 0
    time_limit: float = 60.0
    cpu_limit: float | None = None
    memory_mb: int = 2048
    visibility: str = "visible"
    options: dict[str, Any] = field(default_factory=dict)
    tags: tuple[str, ...] = ()
    start_margin: float = 1.0
    #: CPU-time budget as a multiple of the reference solution's CPU time on this test
    #: (calibrated on the grading machine; :mod:`eval.grading.budget`); None: no budget.
    cpu_budget: float | None = None
    #: Steps of a second run of the same test whose estimates must equal the first run's
    #: bit for bit (else the test is flagged ``nondeterministic``); 0: no second run.
    repeat_steps: int = 30

    def credit(self, value: float | None) -> float:
        """Fraction of the points for a metric value: 1 at or below ``full_credit``, 0 at or
        above ``zero_credit``, linear in between; 0 for a missing or non-finite value."""
        if value is None or not math.isfinite(value):
            return 0.0
        if value <= self.full_credit:
            return 1.0
        if value >= self.zero_credit:
            return 0.0
        return (self.zero_credit - value) / (self.zero_credit - self.full_credit)


@dataclass(frozen=True, kw_only=True)
class LeaderboardEntry:
    """One column of the leaderboard: ``value`` (``score``/``percent``) or a test's metric."""

    name: str
    order: str  #: "asc" (lower ranks first) or "desc"
    value: str | None = None
    test: str | None = None  #: the test's name


@dataclass(frozen=True, kw_only=True)
class Rubric:
    name: str
    tests: tuple[TestSpec, ...]
    path: Path | None = None
    description: str = ""
    visibility: str = "visible"
    import_time_limit: float = 30.0
    leaderboard: tuple[LeaderboardEntry, ...] = ()

    @property
    def max_score(self) -> float:
        return float(sum(t.points for t in self.tests))

    def visible_only(self) -> Rubric:
        """The rubric restricted to the tests students may see (for local testing)."""
        tests = tuple(t for t in self.tests if t.visibility == "visible")
        names = {t.name for t in tests}
        return Rubric(
            name=self.name,
            tests=tests,
            path=self.path,
            description=self.description,
            visibility=self.visibility,
            import_time_limit=self.import_time_limit,
            leaderboard=tuple(e for e in self.leaderboard if e.test is None or e.test in names),
        )


def resolve_rubric_path(name_or_path: str) -> Path:
    """``default`` -> ``configs/grading/default.yaml``; anything else is a path."""
    p = Path(name_or_path).expanduser()
    if p.suffix in (".yaml", ".yml") or p.exists() or "/" in name_or_path:
        return p
    return RUBRIC_DIR / f"{name_or_path}.yaml"


def _num(
    where: str, key: str, value: Any, *, positive: bool = False, allow_zero: bool = True
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise GradingError(f"{where}: '{key}' must be a number, got {value!r}")
    v = float(value)
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        raise GradingError(
            f"{where}: '{key}' must be {'>=' if allow_zero else '>'} 0, got {value!r}"
        )
    return v


def _int(where: str, key: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise GradingError(f"{where}: '{key}' must be an integer >= {lo}, got {value!r}")
    return int(value)


def _test(raw: Any, defaults: dict[str, Any], number: int, base: Path) -> TestSpec:
    where = f"test {number}"
    if not isinstance(raw, dict):
        raise GradingError(f"{where}: must be a mapping of keys")
    merged = {**defaults, **raw}
    if "name" in raw:
        where = f"test {number} ({raw['name']!r})"
    unknown = sorted(set(merged) - TEST_KEYS)
    if unknown:
        raise GradingError(f"{where}: unknown key(s) {unknown}; valid: {sorted(TEST_KEYS)}")
    missing = [k for k in REQUIRED if k not in merged]
    if missing:
        raise GradingError(f"{where}: missing key(s) {missing}")
    metric = merged["metric"]
    if metric not in METRICS:
        raise GradingError(f"{where}: unknown metric {metric!r}; valid: {', '.join(METRICS)}")
    full = _num(where, "full_credit", merged["full_credit"], positive=True)
    zero = _num(where, "zero_credit", merged["zero_credit"], positive=True)
    if not zero > full:
        raise GradingError(
            f"{where}: zero_credit ({zero:g}) must be greater than full_credit ({full:g}): "
            "every metric is lower-is-better"
        )
    points = _num(where, "points", merged["points"], positive=True)
    dataset = merged["dataset"]
    if not isinstance(dataset, dict) or not isinstance(dataset.get("name"), str):
        raise GradingError(
            f"{where}: 'dataset' must be a dataset config like {{name: sim, seed: 3}} or "
            "{name: csv, path: FILE}"
        )
    dataset = dict(dataset)
    for key in ("path", "root"):  # a data file (csv, e205) or folder (mrclam)
        if isinstance(dataset.get(key), str) and dataset[key]:
            p = Path(dataset[key]).expanduser()
            dataset[key] = str(p if p.is_absolute() else (base / p))
    start = merged.get("start", "unknown")
    if start not in ("known", "unknown"):
        raise GradingError(f"{where}: 'start' must be known or unknown, got {start!r}")
    visibility = merged.get("visibility", "visible")
    if visibility not in VISIBILITIES:
        raise GradingError(
            f"{where}: 'visibility' must be one of {', '.join(VISIBILITIES)}, got {visibility!r}"
        )
    options = merged.get("options", {}) or {}
    if not isinstance(options, dict):
        raise GradingError(f"{where}: 'options' must be a mapping")
    tags = merged.get("tags", []) or []
    if not isinstance(tags, list) or not all(isinstance(t, str) for t in tags):
        raise GradingError(f"{where}: 'tags' must be a list of strings")
    cpu = merged.get("cpu_limit")
    budget = merged.get("cpu_budget")
    if budget is not None:
        budget = _num(where, "cpu_budget", budget, positive=True, allow_zero=False)
    name = merged["name"]
    if not isinstance(name, str) or not name.strip():
        raise GradingError(f"{where}: 'name' must be a non-empty string")
    return TestSpec(
        number=number,
        name=name,
        dataset=dataset,
        metric=metric,
        full_credit=full,
        zero_credit=zero,
        points=points,
        particles=_int(where, "particles", merged.get("particles", 500), 1),
        start=start,
        seed=_int(where, "seed", merged.get("seed", 0), 0),
        time_limit=_num(
            where, "time_limit", merged.get("time_limit", 60.0), positive=True, allow_zero=False
        ),
        cpu_limit=None
        if cpu is None
        else _num(where, "cpu_limit", cpu, positive=True, allow_zero=False),
        memory_mb=_int(where, "memory_mb", merged.get("memory_mb", 2048), 256),
        visibility=visibility,
        options=dict(options),
        tags=tuple(tags),
        start_margin=_num(where, "start_margin", merged.get("start_margin", 1.0), positive=True),
        cpu_budget=budget,
        repeat_steps=_int(where, "repeat_steps", merged.get("repeat_steps", 30), 0),
    )


def _leaderboard(src: str, raw: Any, tests: tuple[TestSpec, ...]) -> tuple[LeaderboardEntry, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise GradingError(f"{src}: 'leaderboard' must be a list of {{name, value|test, order}}")
    by_number = {t.number: t.name for t in tests}
    names = {t.name for t in tests}
    out = []
    for i, e in enumerate(raw, start=1):
        where = f"{src}: leaderboard entry {i}"
        if not isinstance(e, dict) or not isinstance(e.get("name"), str) or not e["name"]:
            raise GradingError(f"{where}: must be a mapping with a 'name'")
        bad = sorted(set(map(str, e)) - {"name", "value", "test", "order"})
        if bad:
            raise GradingError(f"{where}: unknown key(s) {bad}; valid: name, value, test, order")
        if ("value" in e) == ("test" in e):
            raise GradingError(f"{where}: give exactly one of value (score, percent) or test")
        test = None
        if "value" in e and e["value"] not in LEADERBOARD_VALUES:
            raise GradingError(
                f"{where}: value must be one of {', '.join(LEADERBOARD_VALUES)}, got {e['value']!r}"
            )
        if "test" in e:
            t = e["test"]
            test = by_number.get(t) if isinstance(t, int) and not isinstance(t, bool) else t
            if test not in names:
                raise GradingError(f"{where}: no test {t!r} in the rubric (a name or a number)")
        order = e.get("order", "asc" if test is not None else "desc")
        if order not in ("asc", "desc"):
            raise GradingError(f"{where}: order must be asc or desc, got {order!r}")
        out.append(LeaderboardEntry(name=e["name"], order=order, value=e.get("value"), test=test))
    return tuple(out)


def parse_rubric(doc: Any, *, base: Path, path: Path | None = None) -> Rubric:
    """Validate a parsed rubric document; every problem is one :class:`GradingError` line."""
    src = str(path) if path else "rubric"
    if not isinstance(doc, dict):
        raise GradingError(f"{src}: a rubric is a mapping with keys {sorted(TOP_KEYS)}")
    unknown = sorted(set(map(str, doc)) - TOP_KEYS)
    if unknown:
        raise GradingError(f"{src}: unknown key(s) {unknown}; valid: {sorted(TOP_KEYS)}")
    tests = doc.get("tests")
    if not isinstance(tests, list) or not tests:
        raise GradingError(f"{src}: 'tests' must be a non-empty list")
    defaults = doc.get("defaults", {}) or {}
    if not isinstance(defaults, dict):
        raise GradingError(f"{src}: 'defaults' must be a mapping")
    bad = sorted(set(defaults) - TEST_KEYS)
    if bad:
        raise GradingError(f"{src}: unknown key(s) in defaults {bad}; valid: {sorted(TEST_KEYS)}")
    try:
        specs = tuple(_test(t, defaults, i + 1, base) for i, t in enumerate(tests))
    except GradingError as exc:
        raise GradingError(f"{src}: {exc}") from None
    names = [t.name for t in specs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise GradingError(f"{src}: duplicated test name(s) {dup}")
    visibility = doc.get("visibility", "visible")
    if visibility not in VISIBILITIES:
        raise GradingError(f"{src}: 'visibility' must be one of {', '.join(VISIBILITIES)}")
    itl = _num(
        src,
        "import_time_limit",
        doc.get("import_time_limit", 30.0),
        positive=True,
        allow_zero=False,
    )
    name = doc.get("name", path.stem if path else "rubric")
    return Rubric(
        name=str(name),
        tests=specs,
        path=path,
        description=str(doc.get("description", "") or ""),
        visibility=visibility,
        import_time_limit=itl,
        leaderboard=_leaderboard(src, doc.get("leaderboard"), specs),
    )


def load_rubric(name_or_path: str | Path) -> Rubric:
    """Load and validate a rubric file (or a named rubric of ``configs/grading/``)."""
    p = resolve_rubric_path(str(name_or_path))
    if not p.is_file():
        raise GradingError(f"{p}: no such rubric file")
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise GradingError(f"{p}: cannot read ({exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise GradingError(f"{p}: {where}not valid YAML") from None
    return parse_rubric(doc, base=p.resolve().parent, path=p)
