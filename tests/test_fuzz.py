"""Property-based fuzzing (hypothesis) of the dataset loader, the config validation and the
override check: every generated input gives either a valid result or the documented error
(:class:`DatasetError` / :class:`ConfigError` / :class:`OverrideError`, one line, naming the
file), never another exception.

About 6,000 generated cases per run (``derandomize=True``: the same cases every run, so CI is
reproducible; ``FUZZ_SCALE=10 python -m pytest tests/test_fuzz.py`` explores ten times more,
with fresh random cases).
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from datasets.csv_format import COLUMN_LIMITS, MAX_ABS_VALUE, REQUIRED_COLUMNS, load_csv
from datasets.simulate import SimConfig, simulate_episode
from datasets.types import DatasetError, Episode
from eval import wiring
from eval.overrides import OverrideError, check_overrides
from eval.wiring import ConfigError
from models.errors import EstimationError

SCALE = float(os.environ.get("FUZZ_SCALE", "1"))


def fuzz_settings(n: int) -> settings:
    return settings(
        max_examples=int(n * SCALE),
        deadline=None,
        derandomize=SCALE == 1,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


DIR = Path(tempfile.mkdtemp(prefix="pfcompare-fuzz-"))
COLUMNS = [*REQUIRED_COLUMNS, "true_x", "true_y", "true_yaw"]


def base_rows(n: int = 12) -> list[list[str]]:
    """A valid table: header and ``n`` rows at dt = 0.1 s (one missed lidar detection)."""
    rows = [list(COLUMNS)]
    for k in range(n):
        lidar = ["", ""] if k == 5 else [f"{5 - 0.1 * k:.3f}", "4.99"]
        rows.append(
            [
                f"{0.1 * k:.1f}",
                "0.01",
                *lidar,
                "0.9",
                "-0.2",
                "0.3",
                "-0.1",
                f"{0.1 * k:.2f}",
                "0.0",
                "0.0",
            ]
        )
    return rows


GARBAGE = st.one_of(
    st.sampled_from(
        [
            "",
            " ",
            "nan",
            "NaN",
            "-nan",
            "inf",
            "-Infinity",
            "1e400",
            "-1e309",
            "0x10",
            "1,2",
            '"',
            '""',
            "∞",
            " 5 ",
            "1_000",
            "+3",
            ".5",
            "5.",
            "null",
            "NA",
            "true",
            "1e6",
            "1000001",
            "-7.0",
            "1e-400",
            "6.2832",
            "6.2832",
            "1e10",
            "9" * 400,
            "\t",
            "\\N",
        ]
    ),
    st.text(max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@st.composite
def mutated_table(draw: st.DrawFn) -> bytes:
    rows = base_rows(draw(st.integers(1, 15)))
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(
            st.sampled_from(
                [
                    "drop_col",
                    "dup_col",
                    "rename_col",
                    "garbage",
                    "garbage",
                    "garbage",
                    "shuffle",
                    "swap",
                    "dup_row",
                    "del_row",
                    "blank",
                    "scale",
                    "short_row",
                    "long_row",
                    "drop_header",
                    "drop_truth",
                ]
            )
        )
        width = len(rows[0]) if rows else 0
        if width == 0 and kind in ("dup_col", "rename_col", "scale"):
            continue
        if kind == "drop_col" and width > 1:
            j = draw(st.integers(0, width - 1))
            rows = [r[:j] + r[j + 1 :] if len(r) > j else r for r in rows]
        elif kind == "dup_col":
            j = draw(st.integers(0, width - 1))
            rows = [[*r, r[j]] if len(r) > j else r for r in rows]
        elif kind == "rename_col":
            rows[0][draw(st.integers(0, width - 1))] = draw(st.text(max_size=8))
        elif kind == "garbage" and len(rows) > 1:
            i = draw(st.integers(0, len(rows) - 1))
            if rows[i]:
                rows[i][draw(st.integers(0, len(rows[i]) - 1))] = draw(GARBAGE)
        elif kind == "shuffle" and len(rows) > 2:
            body = rows[1:]
            rows = [rows[0], *draw(st.permutations(body))]
        elif kind == "swap" and len(rows) > 2:
            i, j = draw(st.integers(1, len(rows) - 1)), draw(st.integers(1, len(rows) - 1))
            rows[i], rows[j] = rows[j], rows[i]
        elif kind == "dup_row" and len(rows) > 1:
            i = draw(st.integers(1, len(rows) - 1))
            rows.insert(i, list(rows[i]))
        elif kind == "del_row" and len(rows) > 1:
            del rows[draw(st.integers(0, len(rows) - 1))]
        elif kind == "blank":
            rows.insert(draw(st.integers(0, len(rows))), [])
        elif kind == "scale" and len(rows) > 1:
            j = draw(st.integers(0, width - 1))
            factor = draw(st.sampled_from([1e3, 1e7, -1.0, 0.0, 1e-3, 57.3]))
            for r in rows[1:]:
                with contextlib.suppress(ValueError, IndexError):
                    r[j] = repr(float(r[j]) * factor)
        elif kind == "short_row" and len(rows) > 1:
            i = draw(st.integers(1, len(rows) - 1))
            rows[i] = rows[i][: draw(st.integers(0, max(0, len(rows[i]) - 1)))]
        elif kind == "long_row" and len(rows) > 1:
            rows[draw(st.integers(1, len(rows) - 1))].append("0")
        elif kind == "drop_header":
            rows = rows[1:]
        elif kind == "drop_truth" and rows:
            keep = [j for j, c in enumerate(rows[0]) if c not in ("true_x", "true_y")]
            rows = [[r[j] for j in keep if j < len(r)] for r in rows]
    sep = draw(st.sampled_from([",", ",", ",", ";", "\t"]))
    eol = draw(st.sampled_from(["\n", "\n", "\r\n"]))
    text = eol.join(sep.join(r) for r in rows) + draw(st.sampled_from([eol, "", eol * 3]))
    data = text.encode("utf-8")
    if draw(st.booleans()):
        data = b"\xef\xbb\xbf" + data  # a UTF-8 BOM (accepted)
    tail = draw(st.sampled_from(["none", "none", "truncate", "noise", "noise_start"]))
    if tail == "truncate" and data:
        data = data[: draw(st.integers(0, len(data)))]
    elif tail == "noise":
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=16)) + data[at:]
    elif tail == "noise_start":
        data = draw(st.binary(min_size=1, max_size=64)) + data
    return data


YAML_VALUES = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**6), 10**6),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=6),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
SIDECAR = st.one_of(
    st.none(),
    st.dictionaries(
        st.sampled_from(["landmarks", "expected_path", "start_pose", "landmark", "x"]),
        YAML_VALUES,
        max_size=3,
    ).map(lambda d: yaml.safe_dump(d).encode()),
    YAML_VALUES.map(lambda v: yaml.safe_dump(v).encode()),
    st.binary(max_size=40),
    st.text(max_size=40).map(str.encode),
)


def check_episode(ep: Episode) -> None:
    """What a loaded episode guarantees to every estimator."""
    n = ep.n_steps
    assert n >= 1
    assert np.all(np.isfinite(ep.t)) and np.all(np.diff(ep.t) > 0)
    assert ep.dt[0] == 0.0 and (n == 1 or np.all(ep.dt[1:] > 0))
    controls = np.asarray(ep.controls)
    assert controls.shape == (n, 3) and np.all(np.isfinite(controls))
    assert np.all(np.abs(controls[:, 0]) <= COLUMN_LIMITS["yaw"][0])
    for m in ep.measurements:
        assert m.shape in ((0, 2), (1, 2)) and np.all(np.isfinite(m))
        assert np.all(np.abs(m) <= COLUMN_LIMITS["lidar_x"][0])
    if ep.truth is not None:
        assert ep.truth.shape == (n, 3) and np.all(np.isfinite(ep.truth))
    sc = ep.scenario
    assert sc.expected_path.shape[0] >= 2 and sc.landmarks.shape[0] >= 1
    for arr in (sc.expected_path, sc.landmarks, sc.start_pose):
        assert np.all(np.isfinite(arr)) and np.all(np.abs(arr) <= MAX_ABS_VALUE)


def load_or_error(path: Path, check: Callable[[Episode], None] = check_episode) -> str:
    """Load ``path``: a valid Episode or a one-line DatasetError naming the file."""
    try:
        ep = load_csv(path)
    except DatasetError as exc:
        msg = str(exc)
        assert "\n" not in msg and "\r" not in msg, msg
        sidecar = path.with_suffix(".yaml")
        assert msg.startswith((f"{path}: ", f"{sidecar}: ")), msg
        assert exc.exit_code == 2
        return "error"
    check(ep)
    return "ok"


_counter = iter(range(10**9))


def _fresh_dir() -> Path:
    d = DIR / f"case{next(_counter)}"
    d.mkdir()
    return d


OUTCOMES: dict[str, int] = {"ok": 0, "error": 0}


@fuzz_settings(2500)
@given(data=mutated_table(), sidecar=SIDECAR)
def test_fuzz_mutated_csv_and_sidecar(data: bytes, sidecar: bytes | None) -> None:
    d = _fresh_dir()
    path = d / "run.csv"
    path.write_bytes(data)
    if sidecar is not None:
        (d / "run.yaml").write_bytes(sidecar)
    OUTCOMES[load_or_error(path)] += 1


def test_fuzz_explored_both_outcomes() -> None:
    # Run after the fuzz test above (file order): the mutations must not all be fatal.
    if sum(OUTCOMES.values()) == 0:
        pytest.skip("the fuzz test did not run first")
    assert OUTCOMES["ok"] > 50 and OUTCOMES["error"] > 500, OUTCOMES


@fuzz_settings(600)
@given(st.binary(max_size=300))
def test_fuzz_random_bytes(data: bytes) -> None:
    path = _fresh_dir() / "run.csv"
    path.write_bytes(data)
    load_or_error(path)


@fuzz_settings(400)
@given(st.text(alphabet=st.sampled_from(list("t,yaw\n0.1-e5 ;nai\r\"'")), max_size=200))
def test_fuzz_csv_like_text(text: str) -> None:
    path = _fresh_dir() / "run.csv"
    path.write_text(text)
    load_or_error(path)


# -- configs -----------------------------------------------------------------------------------


def base_cfg() -> dict[str, Any]:
    return {
        "dataset": {"name": "csv", "path": None, "max_gap": None},
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
        "start": {"kind": "unknown", "margin": 1.0, "yaw_std": 0.0},
        "likelihood": {"name": "gaussian"},
        "recovery": {"name": "respread", "spread": [0.5, 0.5, 0.1], "margin": 1.0},
        "particles": 20,
        "seed": 0,
        "resample_threshold": None,
        "output": {"plots": False, "snapshot_every": 50, "progress": False},
    }


KEYS = [
    "estimator.name",
    "motion.name",
    "measurement.name",
    "resampler.name",
    "extractor.name",
    "likelihood.name",
    "recovery.name",
    "particles",
    "seed",
    "resample_threshold",
    "motion.sigma_yaw",
    "motion.mean_speed",
    "measurement.sigma",
    "measurement.landmark",
    "start.kind",
    "start.margin",
    "start.yaw_std",
    "start.pose_std",
    "recovery.spread",
    "recovery.margin",
    "recovery.uniform_fraction",
    "recovery.alpha_slow",
    "recovery.min_drop",
    "likelihood.outlier_prob",
    "likelihood.outlier_radius",
    "likelihood.dof",
    "output.snapshot_every",
    "estimator.alpha",
    "motion.extra",
    "extractor.radius",
]
NAMES = {
    "estimator.name": ["pf", "ekf", "ukf"],
    "motion.name": ["seed", "imu_accel", "speed_state"],
    "measurement.name": ["seed", "lidar_frame"],
    "resampler.name": ["multinomial", "systematic", "stratified", "residual"],
    "extractor.name": ["max_weight", "mean", "subtractive"],
    "likelihood.name": ["gaussian", "mixture", "student_t"],
    "recovery.name": ["none", "respread", "augmented"],
    "start.kind": ["known", "unknown"],
}
VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.one_of(st.floats(-5, 5), st.integers(-3, 3), st.text(max_size=2)), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


@st.composite
def mutated_cfg(draw: st.DrawFn) -> dict[str, Any]:
    cfg = base_cfg()
    for _ in range(draw(st.integers(1, 4))):
        key = draw(st.sampled_from(KEYS))
        if key in NAMES and draw(st.booleans()):
            value: Any = draw(st.sampled_from(NAMES[key]))
        else:
            value = draw(VALUES)
        node = cfg
        *head, last = key.split(".")
        for part in head:
            node = node[part]
        if key.endswith(".name") and value in NAMES.get(key, []):
            node.clear()  # a new group option: its own defaults (as Hydra would compose)
        node[last] = value
    return cfg


@pytest.fixture(scope="module")
def tiny_episode() -> Episode:
    return simulate_episode(SimConfig(n_steps=300), seed=0)


@fuzz_settings(2000)
@given(cfg=mutated_cfg())
def test_fuzz_config_validation(cfg: dict[str, Any], tiny_episode: Episode) -> None:
    original = copy.deepcopy(cfg)
    try:
        wiring.validate_config(cfg)
        estimator = wiring.build_estimator(cfg, tiny_episode)
        prior = wiring.build_prior(cfg["start"], tiny_episode)
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg, msg
        assert exc.exit_code == 2
        return
    except EstimationError as exc:  # a model's own ModelError, also exit code 2
        assert "\n" not in str(exc) and exc.exit_code == 2
        return
    finally:
        assert cfg == original or _nan_equal(cfg, original)  # validation never mutates
    assert estimator.state_space.dim >= 3
    assert prior.pose.shape == (3,) and np.all(np.isfinite(prior.pose))


def _nan_equal(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_nan_equal(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_nan_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


OVERRIDE_TOKENS = st.sampled_from(
    [
        "estimator",
        "resampler",
        "extractor",
        "dataset",
        "particles",
        "seed",
        "partcles",
        "dataset.path",
        "dataset.pathh",
        "output.plots",
        "output.plot",
        "+x",
        "~seed",
        "hydra.run.dir",
        "recovery",
        "likelihood",
        "start.margin",
        "experiment",
    ]
)
OVERRIDE_VALUES = st.one_of(
    st.sampled_from(
        [
            "pf",
            "ekf",
            "foo",
            "pf,foo",
            "choice(pf,ekf)",
            "range(1,3)",
            "glob(*)",
            "[1,",
            "null",
            "'quoted'",
            "systematic",
            "lab3_ekf",
            "{a: 1}",
            "1e3",
            "",
        ]
    ),
    st.text(max_size=10),
)


@fuzz_settings(500)
@given(st.lists(st.tuples(OVERRIDE_TOKENS, OVERRIDE_VALUES), max_size=4), st.booleans())
def test_fuzz_override_check(pairs: list[tuple[str, str]], multirun: bool) -> None:
    args = [f"{k}={v}" if not k.startswith("~") else k for k, v in pairs]
    if multirun:
        args.insert(0, "-m")
    try:
        check_overrides(args)
    except OverrideError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg and exc.exit_code == 2
