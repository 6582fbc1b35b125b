"""CPU-time budgets: a multiple of the reference solution's CPU time, measured on this machine.

Recommended import: ``from eval.grading.budget import calibrate``.

A rubric test with ``cpu_budget: M`` allows a submission ``M`` times the CPU seconds the
reference solution (``templates/reference.py``) needs on the same test (same data, particle
count, start and seed) for ``make_estimator``, ``reset`` and every step (the interpreter's
start-up and the import are not counted), measured by the parent the same way for both
(:func:`eval.grading.sandbox.run_in_child`, ``ChildRun.cpu_s``). A student who raises the
particle count far above the test's budget is therefore caught by compute, not trusted.

:func:`calibrate` runs the reference three times per test (keeping the median), in the
sandbox that grades, at the start of a grading run, and caches the figure per machine in
``grading-calibration.json`` under ``$PFCOMPARE_CACHE_DIR`` (default ``~/.cache/pfcompare``);
the cache key covers the machine (host name, CPU model, core count), the Python version, the
reference's and the project's source code, the sandbox and every setting of the test that
changes the work, so a changed machine, reference or test is re-measured, never reused.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import statistics
import sys
from pathlib import Path

from datasets.atomic import atomic_write_text
from eval.grading import GradingError
from eval.grading.rubric import REPO_ROOT, Rubric, TestSpec

REFERENCE = REPO_ROOT / "templates" / "reference.py"
CACHE_NAME = "grading-calibration.json"
#: Smallest budget in CPU seconds (timer and scheduling noise of a very short test).
MIN_BUDGET_S = 0.5
#: Runs of the reference per test at calibration (their median is kept).
CALIBRATION_RUNS = 3


def cache_path() -> Path:
    base = os.environ.get("PFCOMPARE_CACHE_DIR") or str(Path.home() / ".cache" / "pfcompare")
    return Path(base) / CACHE_NAME


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _code_hash() -> str:
    h = hashlib.sha256()
    files = [REFERENCE]
    for pkg in ("estimators", "models"):
        files += sorted((REPO_ROOT / pkg).rglob("*.py"))
    for f in files:
        h.update(str(f.relative_to(REPO_ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_key(test: TestSpec, sandbox: str) -> str:
    doc = {
        "host": platform.node(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
        "code": _code_hash(),
        "sandbox": sandbox,
        "dataset": test.dataset,
        "particles": test.particles,
        "start": test.start,
        "start_margin": test.start_margin,
        "seed": test.seed,
        "options": test.options,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _load() -> dict[str, float]:
    try:
        doc = json.loads(cache_path().read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict):
        return {}
    return {str(k): float(v) for k, v in doc.items() if isinstance(v, int | float)}


def reference_cpu(test: TestSpec, rubric: Rubric, sandbox: str) -> float:
    """The reference solution's CPU seconds on ``test`` (from the cache, or measured now)."""
    key = cache_key(test, sandbox)
    cache = _load()
    if key in cache:
        return cache[key]
    from eval.grading.grader import limits_for, run_test

    times = []
    for _ in range(CALIBRATION_RUNS):
        run = run_test(REFERENCE, test, limits_for(test, rubric, sandbox=sandbox))
        if not run.ok or run.cpu_s is None:
            why = run.reason or "its CPU time could not be measured"
            raise GradingError(
                f"calibrating the CPU budget of test {test.number} ({test.name!r}): the "
                f"reference solution did not run ({why})"
            )
        times.append(float(run.cpu_s))
    cpu = float(statistics.median(times))
    cache = _load()
    cache[key] = cpu
    with contextlib.suppress(OSError):  # a read-only home: measured again next time
        atomic_write_text(cache_path(), json.dumps(cache, indent=1, sort_keys=True) + "\n")
    return cpu


def is_calibrated(rubric: Rubric, sandbox: str) -> bool:
    """True when every budgeted test's reference time is already cached."""
    cache = _load()
    return all(cache_key(t, sandbox) in cache for t in rubric.tests if t.cpu_budget is not None)


def calibrate(rubric: Rubric, sandbox: str) -> dict[int, float]:
    """``{test number: CPU-second budget}`` of every test with a ``cpu_budget``."""
    out: dict[int, float] = {}
    for test in rubric.tests:
        if test.cpu_budget is not None:
            ref = reference_cpu(test, rubric, sandbox)
            out[test.number] = max(MIN_BUDGET_S, test.cpu_budget * ref)
    return out
