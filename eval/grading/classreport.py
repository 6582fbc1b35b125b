"""Class outputs: ``grades.csv``, ``students.csv`` and the class report (markdown + PNGs).

Recommended import: ``from eval.grading.classreport import write_class_outputs``.

Everything here reads the saved ``students/<id>/results.json`` files (never re-runs anyone),
so the report can be rebuilt from a finished grading folder::

    python -c "from eval.grading.classreport import rebuild; rebuild('outputs/grading/RUN')"

The tables are plain pandas frames and each figure is drawn by a small function taking an
``Axes`` and a frame (:func:`plot_score_distribution`, :func:`plot_pass_rates`,
:func:`plot_metric_distribution`): the general report helpers of ``eval/report.py``
can replace or embed them without touching the grading code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from datasets.atomic import atomic_write_text
from eval.grading.grader import RESULTS_FILE
from eval.grading.rubric import Rubric, load_rubric

GRADES_FILE = "grades.csv"
STUDENTS_FILE = "students.csv"
LEADERBOARD_FILE = "leaderboard.csv"
REPORT_FILE = "report.md"
HTML_FILE = "report.html"
FIGURES = ("score_distribution.png", "pass_rates.png", "metric_distribution.png")
GRADE_COLUMNS = [
    "student",
    "test_number",
    "test",
    "visibility",
    "metric",
    "value",
    "credit",
    "score",
    "max_score",
    "status",
    "reason",
    "steps_done",
    "n_steps",
    "wall_s",
    "sandbox",
    "nondeterministic",
]


def grades_frame(out: Path, rubric: Rubric, students: list[str]) -> pd.DataFrame:
    """One row per student and test, from the saved results (a missing file: every test of
    that student gets status ``missing_results``)."""
    rows: list[dict[str, Any]] = []
    for sid in students:
        path = out / "students" / sid / RESULTS_FILE
        try:
            doc = json.loads(path.read_text())
            tests = {t["name"]: t for t in doc["tests"]}
            sandbox = str(doc.get("extra_data", {}).get("sandbox", ""))
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            tests, sandbox = {}, ""
        for spec in rubric.tests:
            t = tests.get(spec.name)
            if t is None:
                rows.append(
                    {
                        "student": sid,
                        "test_number": spec.number,
                        "test": spec.name,
                        "visibility": spec.visibility,
                        "metric": spec.metric,
                        "value": np.nan,
                        "credit": 0.0,
                        "score": 0.0,
                        "max_score": spec.points,
                        "status": "missing_results",
                        "reason": f"no results for this test in {path}",
                        "steps_done": 0,
                        "n_steps": 0,
                        "wall_s": np.nan,
                        "sandbox": sandbox,
                        "nondeterministic": False,
                    }
                )
                continue
            x = t.get("extra_data", {})
            rows.append(
                {
                    "student": sid,
                    "test_number": spec.number,
                    "test": spec.name,
                    "visibility": t.get("visibility", spec.visibility),
                    "metric": x.get("metric", spec.metric),
                    "value": np.nan if x.get("value") is None else float(x["value"]),
                    "credit": float(x.get("credit", 0.0)),
                    "score": float(t.get("score", 0.0)),
                    "max_score": float(t.get("max_score", spec.points)),
                    "status": x.get("harness_status", "unknown"),
                    "reason": x.get("reason", ""),
                    "steps_done": int(x.get("steps_done", 0)),
                    "n_steps": int(x.get("n_steps", 0)),
                    "wall_s": float(x.get("wall_s", np.nan)),
                    "sandbox": sandbox,
                    "nondeterministic": bool(x.get("nondeterministic", False)),
                }
            )
    return pd.DataFrame(rows, columns=GRADE_COLUMNS)


def students_frame(grades: pd.DataFrame) -> pd.DataFrame:
    """One row per student: total score, maximum, percent, number of faulted tests."""
    g = grades.groupby("student", sort=True)
    frame = pd.DataFrame(
        {
            "score": g["score"].sum().round(4),
            "max_score": g["max_score"].sum(),
            "faults": g["status"].apply(lambda s: int((s != "ok").sum())),
        }
    )
    frame["percent"] = (100.0 * frame["score"] / frame["max_score"]).round(2)
    return frame.reset_index()[["student", "score", "max_score", "percent", "faults"]]


def leaderboard_frame(out: Path, rubric: Rubric, students: pd.DataFrame) -> pd.DataFrame:
    """The class leaderboard: one row per student, ranked by the rubric's leaderboard columns
    (the first decides, the next break ties; ``n/a`` ranks last), read from each student's
    ``results.json``. Without a leaderboard in the rubric: ranked by total score."""
    entries = rubric.leaderboard
    rows = []
    for rec in students.to_dict("records"):
        sid = str(rec["student"])
        row: dict[str, Any] = {"student": sid}
        if entries:
            try:
                doc = json.loads((out / "students" / sid / RESULTS_FILE).read_text())
                board = {e["name"]: e["value"] for e in doc.get("leaderboard", [])}
            except (OSError, ValueError, KeyError, TypeError):
                board = {}
            for e in entries:
                v = board.get(e.name, "n/a")
                row[e.name] = float(v) if isinstance(v, int | float) else np.nan
        else:
            row["score"] = float(rec["score"])
        rows.append(row)
    frame = pd.DataFrame(rows)
    cols = [e.name for e in entries] or ["score"]
    ascending = [e.order == "asc" for e in entries] or [False]
    if len(frame):
        frame = frame.sort_values(
            [*cols, "student"], ascending=[*ascending, True], na_position="last", kind="stable"
        )
    frame.insert(0, "rank", np.arange(1, len(frame) + 1))
    return frame.reset_index(drop=True)


def per_test_frame(grades: pd.DataFrame) -> pd.DataFrame:
    """Per test: points, mean score, full-credit / some-credit / fault rates, metric median."""
    rows = []
    for (num, name), g in grades.groupby(["test_number", "test"], sort=True):
        ok = g[g["status"] == "ok"]
        rows.append(
            {
                "test_number": num,
                "test": name,
                "metric": g["metric"].iloc[0],
                "visibility": g["visibility"].iloc[0],
                "points": float(g["max_score"].iloc[0]),
                "mean_score": float(g["score"].mean()),
                "full_credit_rate": float((g["credit"] >= 1.0).mean()),
                "some_credit_rate": float((g["credit"] > 0.0).mean()),
                "fault_rate": float((g["status"] != "ok").mean()),
                "metric_median": float(ok["value"].median()) if len(ok) else np.nan,
            }
        )
    return pd.DataFrame(rows)


def plot_score_distribution(ax: Any, students: pd.DataFrame, max_score: float) -> None:
    """Histogram of total scores (points), with the mean and median marked."""
    scores = students["score"].to_numpy(dtype=float)
    bins = np.linspace(0.0, max_score, 11) if max_score > 0 else 10
    ax.hist(scores, bins=bins, color="#4477aa", edgecolor="white", label="students")
    if scores.size:
        ax.axvline(float(np.mean(scores)), color="#cc3311", ls="-", label="mean")
        ax.axvline(float(np.median(scores)), color="#ee7733", ls="--", label="median")
    ax.set_xlabel(f"total score (points of {max_score:g})")
    ax.set_ylabel("students")
    ax.set_xlim(0.0, max_score if max_score > 0 else 1.0)
    ax.set_title("Score distribution")
    ax.legend()


def plot_pass_rates(ax: Any, per_test: pd.DataFrame) -> None:
    """Per test: fraction of students with full credit, some credit, and a fault."""
    x = np.arange(len(per_test))
    w = 0.27
    ax.bar(x - w, per_test["full_credit_rate"], w, label="full credit", color="#228833")
    ax.bar(x, per_test["some_credit_rate"], w, label="some credit", color="#66ccee")
    ax.bar(x + w, per_test["fault_rate"], w, label="fault (crash, timeout, ...)", color="#ee6677")
    ax.set_xticks(x, [str(n) for n in per_test["test_number"]])
    ax.set_xlabel("test number (see the table)")
    ax.set_ylabel("fraction of students")
    ax.set_ylim(0.0, 1.05)
    ax.set_title("Per-test pass rates")
    ax.legend()


def plot_metric_distribution(ax: Any, grades: pd.DataFrame, rubric: Rubric) -> None:
    """Per test: the metric values of the runs that completed, with the credit thresholds."""
    rng = np.random.default_rng(0)  # jitter only; fixed so the figure is reproducible
    for i, spec in enumerate(rubric.tests):
        vals = grades[(grades["test"] == spec.name) & (grades["status"] == "ok")]["value"]
        v = vals.dropna().to_numpy(dtype=float)
        if v.size:
            ax.boxplot(v, positions=[i], widths=0.5, showfliers=False)
            ax.plot(i + rng.uniform(-0.15, 0.15, v.size), v, "o", ms=3, alpha=0.6, color="#4477aa")
        ax.plot([i - 0.35, i + 0.35], [spec.full_credit] * 2, color="#228833", lw=2)
        ax.plot([i - 0.35, i + 0.35], [spec.zero_credit] * 2, color="#cc3311", lw=2)
    ax.plot([], [], color="#228833", lw=2, label="full-credit threshold")
    ax.plot([], [], color="#cc3311", lw=2, label="zero-credit threshold")
    ax.plot([], [], "o", color="#4477aa", label="completed runs")
    ax.set_xticks(range(len(rubric.tests)), [str(t.number) for t in rubric.tests])
    ax.set_xlim(-0.6, len(rubric.tests) - 0.4)
    ax.set_xlabel("test number")
    metrics = sorted({t.metric for t in rubric.tests})
    ax.set_ylabel(f"metric value ({', '.join(metrics)}; m or rad)")
    ax.set_title("RMSE distribution per test (lower is better)")
    ax.legend(fontsize="small")


def _figure(path: Path, draw: Any, size: tuple[float, float] = (7.0, 4.0)) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size, layout="constrained")
    draw(ax)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _md_table(frame: pd.DataFrame, floatfmt: str = ".3f") -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for row in frame.to_dict("records"):
        cells = []
        for c in cols:
            v = row[c]
            if isinstance(v, bool | np.bool_):
                cells.append(str(bool(v)))
            elif isinstance(v, int | np.integer):
                cells.append(str(int(v)))
            elif isinstance(v, float | np.floating):
                cells.append("" if np.isnan(v) else format(v, floatfmt))
            else:
                cells.append(str(v).replace("|", "\\|").replace("\n", " "))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report_markdown(
    grades: pd.DataFrame,
    students: pd.DataFrame,
    per_test: pd.DataFrame,
    rubric: Rubric,
    board: pd.DataFrame | None = None,
) -> str:
    s = students["score"].to_numpy(dtype=float)
    stats = pd.DataFrame(
        [
            {
                "students": len(s),
                "mean": float(np.mean(s)) if s.size else np.nan,
                "median": float(np.median(s)) if s.size else np.nan,
                "std": float(np.std(s, ddof=1)) if s.size > 1 else np.nan,
                "min": float(np.min(s)) if s.size else np.nan,
                "max": float(np.max(s)) if s.size else np.nan,
                "max possible": rubric.max_score,
            }
        ]
    )
    faults = grades[grades["status"] != "ok"]
    fault_table = (
        faults.groupby("status")
        .agg(tests=("test", "size"), students=("student", "nunique"))
        .reset_index()
        .sort_values("tests", ascending=False)
    )
    kinds = grades.groupby("sandbox")["student"].nunique() if len(grades) else pd.Series()
    sandboxes = ", ".join(f"{k or 'unknown'} ({n} students)" for k, n in kinds.items())
    flagged = sorted(set(grades[grades["nondeterministic"].astype(bool)]["student"]))
    parts = [
        f"# Grading report: rubric {rubric.name}",
        "",
        rubric.description.strip(),
        "",
        f"{len(s)} students, {len(rubric.tests)} tests, {rubric.max_score:g} points. "
        f"Per-student and per-test rows: `{GRADES_FILE}`; totals: `{STUDENTS_FILE}`.",
        "",
        f"Sandbox that graded: {sandboxes or 'none'}. Nondeterministic submissions (a second "
        f"run of a test gave other estimates): {', '.join(flagged) if flagged else 'none'}.",
        "",
        "## Score distribution (points)",
        "",
        _md_table(stats, ".2f"),
        "",
        "![score distribution](score_distribution.png)",
        "",
        "## Per-test results",
        "",
        _md_table(per_test),
        "",
        "![pass rates](pass_rates.png)",
        "",
        "## Metric distribution",
        "",
        "![metric distribution](metric_distribution.png)",
        "",
        "## Faults",
        "",
        _md_table(fault_table) if len(fault_table) else "No submission faulted on any test.",
        "",
    ]
    if board is not None:
        how = (
            ", ".join(f"{e.name} ({e.order})" for e in rubric.leaderboard)
            if rubric.leaderboard
            else "total score (desc)"
        )
        parts += [
            "## Leaderboard",
            "",
            f"Ranked by {how}; `n/a`: the test did not run. Also in `{LEADERBOARD_FILE}`.",
            "",
            _md_table(
                board.astype({c: object for c in board.columns if c != "rank"}).fillna("n/a"),
                ".4f",
            ),
            "",
        ]
    return "\n".join(parts)


def write_class_outputs(out: Path, rubric: Rubric, students: list[str]) -> pd.DataFrame:
    """Write ``grades.csv``, ``students.csv``, ``report.md`` and its figures into ``out``."""
    out = Path(out)
    grades = grades_frame(out, rubric, students)
    totals = students_frame(grades)
    per_test = per_test_frame(grades)
    board = leaderboard_frame(out, rubric, totals)
    atomic_write_text(out / GRADES_FILE, grades.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / STUDENTS_FILE, totals.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(
        out / LEADERBOARD_FILE, board.to_csv(index=False, float_format="%.6g", na_rep="n/a")
    )
    _figure(
        out / "score_distribution.png",
        lambda ax: plot_score_distribution(ax, totals, rubric.max_score),
    )
    _figure(out / "pass_rates.png", lambda ax: plot_pass_rates(ax, per_test))
    _figure(
        out / "metric_distribution.png",
        lambda ax: plot_metric_distribution(ax, grades, rubric),
        size=(8.0, 4.5),
    )
    atomic_write_text(out / REPORT_FILE, report_markdown(grades, totals, per_test, rubric, board))
    atomic_write_text(out / HTML_FILE, report_html(out, totals, per_test, rubric, board))
    return grades


def report_html(
    out: Path,
    students: pd.DataFrame,
    per_test: pd.DataFrame,
    rubric: Rubric,
    board: pd.DataFrame | None = None,
) -> str:
    """A self-contained HTML report: the tables and the figures embedded (no network)."""
    import base64
    import html

    imgs = []
    for name in FIGURES:
        data = base64.b64encode((out / name).read_bytes()).decode()
        imgs.append(f'<p><img alt="{name}" src="data:image/png;base64,{data}"></p>')
    style = (
        "body{font-family:sans-serif;max-width:60em;margin:2em auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
    )
    return "\n".join(
        [
            "<!doctype html><html><head><meta charset='utf-8'>",
            f"<title>Grading report: {html.escape(rubric.name)}</title>",
            f"<style>{style}</style></head><body>",
            f"<h1>Grading report: rubric {html.escape(rubric.name)}</h1>",
            f"<p>{html.escape(rubric.description.strip())}</p>",
            f"<p>{len(students)} students, {len(rubric.tests)} tests, "
            f"{rubric.max_score:g} points.</p>",
            "<h2>Score distribution</h2>",
            imgs[0],
            "<h2>Per-test results</h2>",
            per_test.to_html(index=False, float_format=lambda v: f"{v:.3f}"),
            imgs[1],
            "<h2>Metric distribution</h2>",
            imgs[2],
            "<h2>Students</h2>",
            students.to_html(index=False, float_format=lambda v: f"{v:.2f}"),
            *(
                []
                if board is None
                else [
                    "<h2>Leaderboard</h2>",
                    board.to_html(index=False, na_rep="n/a", float_format=lambda v: f"{v:.4f}"),
                ]
            ),
            "</body></html>",
        ]
    )


def class_summary(grades: pd.DataFrame, rubric: Rubric, out: Path) -> str:
    totals = students_frame(grades)
    s = totals["score"].to_numpy(dtype=float)
    faulted = int((totals["faults"] > 0).sum())
    return (
        f"graded {len(s)} students on rubric {rubric.name} ({len(rubric.tests)} tests, "
        f"{rubric.max_score:g} points): mean {np.mean(s):.2f}, median {np.median(s):.2f}, "
        f"min {np.min(s):g}, max {np.max(s):g}; {faulted} student(s) with a faulted test\n"
        f"  outputs: {out}/{GRADES_FILE}, {STUDENTS_FILE}, {REPORT_FILE}, students/<id>/"
    )


def rebuild(out_dir: str | Path, rubric: str | None = None) -> pd.DataFrame:
    """Rebuild the class outputs of a finished grading folder from its results files."""
    out = Path(out_dir)
    students = sorted(p.name for p in (out / "students").iterdir() if p.is_dir())
    if rubric is None:
        first = json.loads((out / "students" / students[0] / RESULTS_FILE).read_text())
        rubric = first["extra_data"].get("rubric_path") or first["extra_data"]["rubric"]
    return write_class_outputs(out, load_rubric(rubric), students)
