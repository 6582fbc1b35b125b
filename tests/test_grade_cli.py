"""``python -m eval.grade`` end to end: a student's local run, a 30-student class graded in
parallel with the joblib launcher, bad input, and the templates on the default rubric."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from eval.grading.grader import grade_submission
from eval.grading.gradescope import validate_results
from eval.grading.rubric import load_rubric

REPO = Path(__file__).resolve().parents[1]
TEMPLATES = REPO / "templates"

CLASS_RUBRIC = {
    "name": "class-test",
    "import_time_limit": 60,
    "defaults": {"particles": 200, "start": "known", "time_limit": 12, "memory_mb": 1024},
    "tests": [
        {
            "name": "public run",
            "dataset": {"name": "sim", "seed": 21, "n_steps": 300},
            "metric": "ate_rmse",
            "full_credit": 0.4,
            "zero_credit": 1.5,
            "points": 5,
        },
        {
            "name": "hidden run",
            "dataset": {"name": "sim", "seed": 22, "n_steps": 300, "lidar_miss": 0.2},
            "start": "unknown",
            "seed": 7,
            "metric": "path_rmse",
            "full_credit": 0.3,
            "zero_credit": 1.0,
            "points": 5,
            "visibility": "hidden",
        },
    ],
}

STARTER_VARIANT = """
from estimators.extraction import {ext}
from estimators.particle_filter import ParticleFilter
from models.measurement import SeedPylonMeasurement
from models.motion import SeedMotion


def make_estimator(context):
    lm = (float(context.landmarks[0, 0]), float(context.landmarks[0, 1]))
    return ParticleFilter(
        motion=SeedMotion(mean_speed=context.mean_speed),
        measurement=SeedPylonMeasurement(landmark=lm, sigma={sigma}),
        num_particles=context.particles,
        extractor={ext},
    )
"""
BROKEN = {
    "raise": (
        "from templates.starter import make_estimator as base\n"
        "class E:\n"
        "    def __init__(self, c): self.inner = base(c); self.k = 0\n"
        "    def reset(self, p, r): self.inner.reset(p, r)\n"
        "    def step(self, dt, u, z):\n"
        "        self.k += 1\n"
        "        if self.k > {k}: raise RuntimeError('bug')\n"
        "        return self.inner.step(dt, u, z)\n"
        "def make_estimator(c): return E(c)\n",
        "exception",
    ),
    "import": ("import not_a_module_{k}\n", "import_error"),
    "tuple": (
        "class E:\n"
        "    def reset(self, p, r): pass\n"
        "    def step(self, dt, u, z): return (0.0, 0.0, 0.0)\n"
        "def make_estimator(c): return E()\n",
        "invalid_output",
    ),
    "exit": (
        "import sys\ndef make_estimator(c): sys.exit({k})\n",
        "exit",
    ),
    "hog": (
        "def make_estimator(c): return bytearray(60 * 1024**3)\n",
        "memory_limit",
    ),
    "loop": ("def make_estimator(c):\n    while True: pass\n", "timeout"),
}


def run_grade(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, "-m", "eval.grade", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def make_class(folder: Path) -> dict[str, str]:
    """30 students: 3 copies of the reference, 16 starter variants, 11 broken ones.
    Returns the expected harness status of each."""
    expected: dict[str, str] = {}
    ref = (TEMPLATES / "reference.py").read_text()
    for i in range(3):
        (folder / f"ref_copy_{i}.py").write_text(ref)
        expected[f"ref_copy_{i}"] = "ok"
    i = 0
    for sigma in (0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 2.0):
        for ext in ("max_weight", "mean"):
            sid = f"variant_{i:02d}"
            d = folder / sid  # half of them as folders, as Gradescope downloads look
            if i % 2:
                d.mkdir()
                (d / "my_filter.py").write_text(STARTER_VARIANT.format(ext=ext, sigma=sigma))
            else:
                (folder / f"{sid}.py").write_text(STARTER_VARIANT.format(ext=ext, sigma=sigma))
            expected[sid] = "ok"
            i += 1
    counts = {"raise": 3, "import": 2, "tuple": 2, "exit": 2, "hog": 1, "loop": 1}
    for kind, n in counts.items():
        code, status = BROKEN[kind]
        for j in range(n):
            sid = f"broken_{kind}_{j}"
            (folder / f"{sid}.py").write_text(code.replace("{k}", str(10 + 40 * j)))
            expected[sid] = status
    assert len(expected) == 30
    return expected


@pytest.mark.slow
def test_class_of_30_grades_in_parallel_with_joblib(tmp_path: Path) -> None:
    subs = tmp_path / "subs"
    subs.mkdir()
    expected = make_class(subs)
    rubric_path = tmp_path / "class.yaml"
    rubric_path.write_text(yaml.safe_dump(CLASS_RUBRIC))
    out = tmp_path / "out"
    proc = run_grade(
        f"submissions={subs}",
        f"rubric={rubric_path}",
        f"out={out}",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "graded 30 students" in proc.stdout
    multirun = yaml.safe_load((out / "multirun.yaml").read_text())
    assert "joblib" in multirun["hydra"]["launcher"]["_target_"]
    assert multirun["hydra"]["launcher"]["n_jobs"] == 2
    assert len(list((out / "jobs").iterdir())) == 30

    grades = pd.read_csv(out / "grades.csv", keep_default_na=False, na_values=[""])
    assert len(grades) == 60 and sorted(set(grades["student"])) == sorted(expected)
    for sid, status in expected.items():
        doc = json.loads((out / "students" / sid / "results.json").read_text())
        validate_results(doc)
        rows = grades[grades["student"] == sid]
        assert set(rows["status"]) == {status}, (sid, rows[["status", "reason"]].values)
        assert doc["score"] == pytest.approx(rows["score"].sum(), abs=1e-3)
        if status != "ok":
            assert doc["score"] == 0.0 and all(rows["reason"].str.len() > 10)
        assert (out / "students" / sid / "summary.txt").read_text().startswith(sid)

    # Isolation: the reference copies score exactly what the reference scores alone.
    alone = grade_submission(TEMPLATES / "reference.py", load_rubric(rubric_path))
    for i in range(3):
        rows = grades[grades["student"] == f"ref_copy_{i}"]
        assert rows["score"].sum() == pytest.approx(alone.score, abs=1e-4)
        assert list(rows["value"]) == pytest.approx([o.value for o in alone.outcomes], rel=1e-5)
    assert alone.score == 10.0

    students = pd.read_csv(out / "students.csv")
    assert len(students) == 30 and students["max_score"].eq(10.0).all()
    report = (out / "report.md").read_text()
    assert "30 students, 2 tests, 10 points" in report
    for png in ("score_distribution.png", "pass_rates.png", "metric_distribution.png"):
        assert f"]({png})" in report
        assert (out / png).stat().st_size > 10_000
    assert "| timeout | 2 | 1 |" in report and "| exception | 6 | 3 |" in report
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 3 and "30 students" in page


def test_class_grades_with_the_submitit_local_launcher(tmp_path: Path) -> None:
    """The SLURM path's code, run locally: the same jobs through hydra-submitit-launcher."""
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "good.py").write_text((TEMPLATES / "reference.py").read_text())
    (subs / "bad.py").write_text(BROKEN["tuple"][0])
    doc = {**CLASS_RUBRIC, "tests": CLASS_RUBRIC["tests"][:1]}
    rubric_path = tmp_path / "r.yaml"
    rubric_path.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    proc = run_grade(
        f"submissions={subs}",
        f"rubric={rubric_path}",
        f"out={out}",
        "hydra/launcher=submitit_local",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    multirun = yaml.safe_load((out / "multirun.yaml").read_text())
    assert "submitit" in multirun["hydra"]["launcher"]["_target_"]
    grades = pd.read_csv(out / "grades.csv", keep_default_na=False, na_values=[""])
    assert dict(zip(grades["student"], grades["score"], strict=True)) == {"bad": 0.0, "good": 5.0}
    assert list(grades["status"]) == ["invalid_output", "ok"]


def test_student_local_run_sees_only_visible_tests(tmp_path: Path) -> None:
    rubric_path = tmp_path / "r.yaml"
    rubric_path.write_text(yaml.safe_dump(CLASS_RUBRIC))
    out = tmp_path / "mine"
    proc = run_grade(
        f"submission={TEMPLATES / 'starter.py'}",
        f"rubric={rubric_path}",
        f"out={out}",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("starter: ") and "public run" in proc.stdout
    assert "hidden run" not in proc.stdout
    doc = json.loads((out / "results.json").read_text())
    validate_results(doc)
    assert [t["name"] for t in doc["tests"]] == ["public run"]
    assert (out / "summary.txt").read_text() in proc.stdout


def test_cli_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    for args, words in (
        ((), "exactly one of submission=FILE"),
        ((f"submission={tmp_path / 'nope.py'}",), "no such submission"),
        ((f"submissions={tmp_path / 'nodir'}",), "no such submissions folder"),
        ((f"submission={TEMPLATES / 'starter.py'}", "rubric=nonexistent"), "no such rubric"),
    ):
        proc = run_grade(*args, f"out={tmp_path / 'o'}", cwd=tmp_path)
        assert proc.returncode == 2, (args, proc.stderr)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and words in lines[0], (args, proc.stderr)
        assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_reference_full_marks_and_starter_partial_on_default_rubric() -> None:
    from concurrent.futures import ThreadPoolExecutor

    rubric = load_rubric("default")
    with ThreadPoolExecutor(max_workers=2) as pool:
        ref, starter = pool.map(
            lambda p: grade_submission(p, rubric),
            [TEMPLATES / "reference.py", TEMPLATES / "starter.py"],
        )
    assert all(o.status == "ok" for o in ref.outcomes + starter.outcomes)
    assert ref.score == ref.max_score == 100.0
    assert 30.0 < starter.score < 80.0, starter.score
    # Full marks with a margin: every reference value at most 85% of its full-credit bound.
    for o in ref.outcomes:
        assert o.value is not None and o.value <= 0.85 * o.test.full_credit, (o.test.name, o.value)
