"""A generated class: ``n`` submissions that are variants of ``templates/starter.py``.

Recommended import: ``from eval.grading.synthetic import short_rubric, write_class``.

For trying the grading harness at scale (benchmarks, launcher checks) without real students:
each submission is the starter with its own measurement noise, heading noise, resampler and
extractor (a deterministic function of its index), so the grades spread over the rubric's
range; ``broken_every=k`` makes every k-th submission raise in ``step`` (a fault the harness
must record, not crash on). Every file also names its student, so no two are byte-identical.
:func:`short_rubric` is a one-test rubric (a 300-step simulated run, 100 particles) that grades
such a class in seconds per student.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

STARTER = Path(__file__).resolve().parents[2] / "templates" / "starter.py"

SIGMAS = ("0.05", "0.08", "0.1", "0.15", "0.2", "0.3", "0.5")
SIGMA_YAWS = ("0.012", "0.018", "0.024", "0.03", "0.04")
RESAMPLERS = ("multinomial", "systematic", "stratified", "residual")
EXTRACTORS = ("max_weight", "mean")

_BROKEN = """

_make = make_estimator


def make_estimator(context: SubmissionContext) -> Estimator:  # noqa: F811
    est = _make(context)
    inner = est.step
    calls = [0]

    def step(dt, control, measurement):  # type: ignore[no-untyped-def]
        calls[0] += 1
        if calls[0] == 37:
            raise RuntimeError("generated fault at step 37")
        return inner(dt, control, measurement)

    est.step = step  # type: ignore[method-assign]
    return est
"""


def variant_source(index: int, *, broken: bool = False) -> str:
    """The source of submission ``index``: the starter with that index's settings."""
    src = STARTER.read_text()
    combos = list(itertools.product(SIGMAS, SIGMA_YAWS, RESAMPLERS, EXTRACTORS))
    sigma, sigma_yaw, resampler, extractor = combos[index % len(combos)]
    replacements = {
        "sigma_yaw=0.024": f"sigma_yaw={sigma_yaw}",
        "sigma=0.1)": f"sigma={sigma})",
        "resampler=multinomial": f"resampler={resampler}",
        "from estimators.resampling import multinomial": (
            f"from estimators.resampling import {resampler}"
        ),
        "extractor=max_weight": f"extractor={extractor}",
        "from estimators.extraction import max_weight": (
            f"from estimators.extraction import {extractor}"
        ),
    }
    for old, new in replacements.items():
        if old not in src:
            raise ValueError(f"{STARTER} no longer contains {old!r}: update {__name__}")
        src = src.replace(old, new)
    src += f"\n# generated student {index:05d}\n"
    return src + (_BROKEN if broken else "")


def write_class(folder: str | Path, n: int, *, broken_every: int = 0) -> list[str]:
    """Write ``n`` submissions ``student_00000.py`` ... into ``folder``; their ids."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    ids = []
    for i in range(n):
        sid = f"student_{i:05d}"
        broken = broken_every > 0 and i % broken_every == broken_every - 1
        (out / f"{sid}.py").write_text(variant_source(i, broken=broken))
        ids.append(sid)
    return ids


def short_rubric(name: str, *, time_limit: float = 60) -> dict[str, Any]:
    """A one-test rubric for a generated class: a short simulated run, graded on ATE RMSE
    (full credit at 0.3 m, none at 1.5 m), 100 particles, a known start."""
    return {
        "name": name,
        "import_time_limit": 60,
        "defaults": {
            "particles": 100,
            "start": "known",
            "time_limit": time_limit,
            "memory_mb": 1024,
        },
        "tests": [
            {
                "name": "short run",
                "dataset": {"name": "sim", "seed": 31, "n_steps": 300},
                "metric": "ate_rmse",
                "full_credit": 0.3,
                "zero_credit": 1.5,
                "points": 10,
            }
        ],
    }
