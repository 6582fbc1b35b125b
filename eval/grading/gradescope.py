"""Gradescope's ``results.json`` (autograder output format) and the human-readable summary.

Recommended import: ``from eval.grading.gradescope import results_json, validate_results``.

The format follows the Gradescope autograder specification
(https://gradescope-autograders.readthedocs.io/en/latest/specs/, "Output format"): top-level
``score``, ``execution_time`` (s), ``output``, ``output_format``, ``visibility``,
``stdout_visibility``, ``extra_data`` and ``tests``; each test has ``score``, ``max_score``,
``status`` (``passed``/``failed``), ``name``, ``number``, ``output``, ``output_format``,
``tags``, ``visibility`` and ``extra_data``. :data:`RESULTS_SCHEMA` is a JSON Schema of that
format (written from the documented fields and value sets); :func:`validate_results` checks a
document against it with the ``jsonschema`` package.

``extra_data`` of each test carries the machine-readable facts the class report reads: the
metric and its value, the credit, the harness status code and reason, steps completed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from eval.grading.grader import StudentResult, TestOutcome

VISIBILITY = ["hidden", "after_due_date", "after_published", "visible"]
FORMATS = ["text", "html", "simple_format", "md", "ansi"]

RESULTS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "Gradescope autograder results.json",
    "type": "object",
    "properties": {
        "score": {"type": "number"},
        "execution_time": {"type": "number", "minimum": 0},
        "output": {"type": "string"},
        "output_format": {"enum": FORMATS},
        "test_output_format": {"enum": FORMATS},
        "test_name_format": {"enum": FORMATS},
        "visibility": {"enum": VISIBILITY},
        "stdout_visibility": {"enum": VISIBILITY},
        "extra_data": {"type": "object"},
        "tests": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "score": {"type": "number"},
                    "max_score": {"type": "number"},
                    "status": {"enum": ["passed", "failed"]},
                    "name": {"type": "string"},
                    "name_format": {"enum": FORMATS},
                    "number": {"type": "string"},
                    "output": {"type": "string"},
                    "output_format": {"enum": FORMATS},
                    "tags": {"type": "array", "items": {"type": "string"}},
                    "visibility": {"enum": VISIBILITY},
                    "extra_data": {"type": "object"},
                },
                "additionalProperties": False,
            },
        },
        "leaderboard": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "value": {"type": ["number", "string"]},
                    "order": {"enum": ["asc", "desc"]},
                },
                "required": ["name", "value"],
                "additionalProperties": False,
            },
        },
    },
    # The spec: a top-level score is optional only if every test carries one.
    "anyOf": [
        {"required": ["score"]},
        {
            "required": ["tests"],
            "properties": {"tests": {"items": {"required": ["score"]}}},
        },
    ],
    "additionalProperties": False,
}

#: How much of a submission's printed output goes into a test's ``output`` field.
OUTPUT_EXCERPT_CHARS = 4000

UNITS = {"path_rmse": "m", "ate_rmse": "m", "heading_rmse": "rad", "ate_max": "m", "final_ate": "m"}


def validate_results(doc: dict[str, Any]) -> None:
    """Raise ``jsonschema.ValidationError`` if ``doc`` is not a valid ``results.json``."""
    import jsonschema

    jsonschema.validate(doc, RESULTS_SCHEMA)


def _fmt(x: float) -> str:
    return f"{x:g}" if float(x).is_integer() else f"{x:.2f}"


def test_output(o: TestOutcome) -> str:
    t = o.test
    unit = UNITS.get(t.metric, "")
    lines = []
    if o.status == "ok":
        val = "n/a" if o.value is None else f"{o.value:.4f} {unit}"
        lines.append(
            f"{t.metric} = {val} (full credit at <= {t.full_credit:g} {unit}, zero at >= "
            f"{t.zero_credit:g} {unit}): {_fmt(o.score)} / {_fmt(t.points)} points"
        )
    else:
        lines.append(f"FAILED ({o.status}): {o.reason}")
        lines.append(f"0 / {_fmt(t.points)} points")
    run = o.run
    lines.append(
        f"Ran {run.steps_done} of {len(run.poses)} steps in {run.wall_s:.1f} s "
        f"(dataset {o.dataset}, {t.particles} particles, {t.start} start, seed {t.seed})"
    )
    if run.cpu_s is not None:
        budget = "" if o.cpu_budget_s is None else f" of a {o.cpu_budget_s:.2f} s budget"
        lines.append(f"CPU time {run.cpu_s:.2f} s{budget}")
    if o.nondeterministic:
        lines.append(
            "NONDETERMINISTIC: a second run of this test gave different estimates (use the "
            "rng passed to reset, not time, threads or an unseeded generator)"
        )
    if run.traceback:
        lines += ["", "Traceback (last lines):", run.traceback]
    if run.output.strip():
        text = run.output
        if len(text) > OUTPUT_EXCERPT_CHARS:
            text = text[:OUTPUT_EXCERPT_CHARS] + f"\n[... {len(run.output):,} characters kept]"
        lines += ["", "Output of the submission:", text.rstrip()]
    if run.output_total_bytes > len(run.output.encode("utf-8", errors="replace")):
        lines.append(f"(the submission printed {run.output_total_bytes:,} bytes in all)")
    return "\n".join(lines)


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def leaderboard(result: StudentResult) -> list[dict[str, Any]]:
    """Gradescope's ``leaderboard`` entries of the rubric's leaderboard (empty without one).

    A test that did not run (or gave no finite metric) shows the string ``"n/a"``."""
    rows: list[dict[str, Any]] = []
    by_name = {o.test.name: o for o in result.outcomes}
    for e in result.rubric.leaderboard:
        value: float | str
        if e.value == "score":
            value = result.score
        elif e.value == "percent":
            top = result.max_score
            value = round(100.0 * result.score / top, 2) if top > 0 else 0.0
        else:
            o = by_name.get(e.test or "")
            v = _num(o.value) if o is not None and o.status == "ok" else None
            value = "n/a" if v is None else round(v, 6)
        rows.append({"name": e.name, "value": value, "order": e.order})
    return rows


def results_json(result: StudentResult) -> dict[str, Any]:
    """The Gradescope ``results.json`` document of one student."""
    tests = []
    for o in result.outcomes:
        t = o.test
        tests.append(
            {
                "name": t.name,
                "number": str(t.number),
                "score": o.score,
                "max_score": float(t.points),
                "status": "passed" if o.passed else "failed",
                "output": test_output(o),
                "output_format": "text",
                "tags": list(t.tags),
                "visibility": t.visibility,
                "extra_data": {
                    "metric": t.metric,
                    "value": _num(o.value),
                    "credit": round(o.credit, 6),
                    "harness_status": o.status,
                    "reason": o.reason,
                    "steps_done": o.run.steps_done,
                    "n_steps": len(o.run.poses),
                    "wall_s": round(o.run.wall_s, 3),
                    "dataset": o.dataset,
                    "particles": t.particles,
                    "output_bytes": o.run.output_total_bytes,
                    "cpu_s": None if o.run.cpu_s is None else round(o.run.cpu_s, 3),
                    "cpu_budget_s": None if o.cpu_budget_s is None else round(o.cpu_budget_s, 3),
                    "nondeterministic": o.nondeterministic,
                },
            }
        )
    outs = result.outcomes
    faults = [o for o in outs if o.status != "ok"]
    head = f"{_fmt(result.score)} / {_fmt(result.max_score)} points on rubric {result.rubric.name}."
    if result.problem:
        head += f" {result.problem}."
    elif faults:
        head += f" {len(faults)} test(s) failed to run: see each test's output."
    if result.notes:
        head += "\nNotes:\n" + "\n".join(f"- {n}" for n in result.notes)
    doc: dict[str, Any] = {
        "score": result.score,
        "execution_time": round(result.wall_s, 2),
        "output": head,
        "output_format": "text",
        "visibility": result.rubric.visibility,
        "stdout_visibility": "hidden",
        "extra_data": {
            "student": result.student,
            "submission": str(result.submission),
            "rubric": result.rubric.name,
            "rubric_path": str(result.rubric.path) if result.rubric.path else None,
            "max_score": result.max_score,
            "sandbox": result.sandbox,
            "limits": next(
                (str(o.run.details["limits"]) for o in outs if "limits" in o.run.details),
                None,
            ),
            "nondeterministic_tests": [
                o.test.number for o in result.outcomes if o.nondeterministic
            ],
            "notes": list(result.notes),
        },
        "tests": tests,
    }
    board = leaderboard(result)
    if board:
        doc["leaderboard"] = board
    return doc


def summary_text(result: StudentResult) -> str:
    """A short human-readable summary (what ``python -m eval.grade`` prints)."""
    lines = [
        f"{result.student}: {_fmt(result.score)} / {_fmt(result.max_score)} points "
        f"(rubric {result.rubric.name}, {len(result.outcomes)} tests, {result.wall_s:.1f} s, "
        f"sandbox {result.sandbox})"
    ]
    if result.problem:
        lines.append(f"  {result.problem}")
    lines += [f"  note: {n}" for n in result.notes]
    width = max([len(o.test.name) for o in result.outcomes] + [4])
    for o in result.outcomes:
        t = o.test
        pts = f"{_fmt(o.score):>6} / {_fmt(t.points):<5}"
        if o.status == "ok":
            unit = UNITS.get(t.metric, "")
            val = "n/a" if o.value is None else f"{o.value:.4f} {unit}"
            what = f"{t.metric} {val}"
            if o.nondeterministic:
                what += " NONDETERMINISTIC"
        else:
            what = f"{o.status}: {o.reason}"
        lines.append(f"  {t.number:>2}. {t.name:<{width}}  {pts} {what}  [{t.visibility}]")
    return "\n".join(lines) + "\n"
