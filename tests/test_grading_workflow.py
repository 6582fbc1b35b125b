"""The instructor's workflow: the Gradescope bundle run on a simulated ``/autograder`` tree, the
student kit (and that nothing hidden leaks into it), notebook submissions, files that are not
submissions, the leaderboard, and regrading a class that did not change."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import nbformat
import pytest
import yaml

from eval.grading import GradingError
from eval.grading.classreport import write_class_outputs
from eval.grading.grader import grade_submission
from eval.grading.gradescope import validate_results
from eval.grading.intake import list_students, prepare
from eval.grading.notebook import notebook_source
from eval.grading.rubric import load_rubric, parse_rubric

REPO = Path(__file__).resolve().parents[1]
STARTER = REPO / "templates" / "starter.py"
REFERENCE = REPO / "templates" / "reference.py"

#: A quick rubric: one visible and one hidden 300-step test, a leaderboard.
SMALL: dict[str, Any] = {
    "name": "workflow-test",
    "description": "the hidden test is a varied run",
    "import_time_limit": 60,
    "defaults": {"particles": 150, "start": "known", "time_limit": 60, "memory_mb": 1024},
    "leaderboard": [
        {"name": "Score", "value": "score"},
        {"name": "Hidden ATE (m)", "test": 2},
    ],
    "tests": [
        {
            "name": "public short run",
            "dataset": {"name": "csv", "path": "short.csv"},
            "metric": "ate_rmse",
            "full_credit": 0.2,
            "zero_credit": 1.0,
            "points": 10,
        },
        {
            "name": "secret varied run 8675309",
            "dataset": {"name": "sim", "seed": 8675309, "n_steps": 300, "layout": "varied"},
            "metric": "ate_rmse",
            "full_credit": 0.2,
            "zero_credit": 1.0,
            "points": 10,
            "visibility": "after_due_date",
        },
    ],
}


def env(**extra: str) -> dict[str, str]:
    e = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg", **extra}
    e.pop("HYDRA_FULL_ERROR", None)
    return e


def run(module: str, *args: str, timeout: float = 600, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env(),
        cwd=kw.get("cwd", REPO),
    )


@pytest.fixture(scope="module")
def small_rubric(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The quick rubric in its own folder, with its public data file beside it."""
    from datasets.csv_format import write_csv
    from datasets.simulate import SimConfig, simulate_table

    folder = tmp_path_factory.mktemp("rubric")
    data, scenario = simulate_table(SimConfig(n_steps=300, profile="fixed"), seed=4)
    write_csv(folder / "short.csv", data, scenario)
    path = folder / "small.yaml"
    path.write_text(yaml.safe_dump(SMALL, sort_keys=False))
    return path


def notebook(path: Path, cells: list[tuple[str, str]]) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell(src) if kind == "code" else nbformat.v4.new_markdown_cell(src)
        for kind, src in cells
    ]
    nbformat.write(nb, str(path))
    return path


STARTER_CELLS = [
    ("markdown", "# My filter\nThe starter, as a notebook."),
    ("code", "%matplotlib inline\n!pip install nothing\nimport numpy as np"),
    ("code", "%%timeit\nnp.zeros(3)"),
    ("code", STARTER.read_text()),
    ("code", "files = !ls\nmake_estimator?\nif False:\n    %time np.zeros(1)\nX = 1"),
]


# -- Gradescope bundle ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def bundle_tree(tmp_path_factory: pytest.TempPathFactory, small_rubric: Path) -> Path:
    """A simulated /autograder tree: the bundle unzipped into source/ (Gradescope's layout)."""
    tmp = tmp_path_factory.mktemp("bundle")
    proc = run("eval.grading.bundle", f"rubric={small_rubric}", f"out={tmp / 'ag.zip'}")
    assert proc.returncode == 0, proc.stderr
    root = tmp / "autograder"
    with zipfile.ZipFile(tmp / "ag.zip") as zf:
        zf.extractall(root / "source")
        for name in ("setup.sh", "run_autograder"):
            assert zf.getinfo(name).external_attr >> 16 & 0o111  # executable
    return root


def run_autograder(root: Path, submission: list[Path]) -> dict[str, Any]:
    import shutil

    shutil.rmtree(root / "submission", ignore_errors=True)
    shutil.rmtree(root / "results", ignore_errors=True)
    (root / "submission").mkdir()
    for f in submission:
        shutil.copy2(f, root / "submission" / f.name)
    # The worktree's own code must not be what runs: a PYTHONPATH pointing elsewhere is replaced.
    e = env(PFCOMPARE_AUTOGRADER_ROOT=str(root), PFCOMPARE_PYTHON=sys.executable)
    e["PYTHONPATH"] = "/nonexistent"
    proc = subprocess.run(
        ["bash", str(root / "source" / "run_autograder")],
        capture_output=True,
        text=True,
        timeout=600,
        env=e,
        cwd="/",
    )
    assert proc.returncode == 0, proc.stderr
    doc: dict[str, Any] = json.loads((root / "results" / "results.json").read_text())
    validate_results(doc)
    return doc


def test_the_bundle_grades_a_submission_like_the_grader_does(
    bundle_tree: Path, small_rubric: Path
) -> None:
    doc = run_autograder(bundle_tree, [STARTER])
    direct = grade_submission(STARTER, load_rubric(small_rubric))
    assert doc["score"] == direct.score
    assert [t["score"] for t in doc["tests"]] == [o.score for o in direct.outcomes]
    # Every test is in the results, with its own visibility (Gradescope hides the hidden one).
    assert [t["visibility"] for t in doc["tests"]] == ["visible", "after_due_date"]
    assert [e["name"] for e in doc["leaderboard"]] == ["Score", "Hidden ATE (m)"]
    assert doc["leaderboard"][1]["value"] == pytest.approx(direct.outcomes[1].value, abs=1e-6)


def test_the_bundle_grades_a_notebook_and_reports_what_it_dropped(bundle_tree: Path) -> None:
    nb = notebook(bundle_tree.parent / "lab.ipynb", STARTER_CELLS)
    doc = run_autograder(bundle_tree, [nb])
    assert all(t["extra_data"]["harness_status"] == "ok" for t in doc["tests"])
    notes = doc["extra_data"]["notes"]
    assert len(notes) == 6 and "%matplotlib inline" in doc["output"]


def test_the_bundle_without_a_submission_still_writes_results(bundle_tree: Path) -> None:
    doc = run_autograder(bundle_tree, [])
    assert doc["score"] == 0
    reasons = {t["extra_data"]["reason"] for t in doc["tests"]}
    assert len(reasons) == 1 and "no Python file" in reasons.pop()


def test_the_bundle_rejects_a_pdf_as_an_unsupported_file(bundle_tree: Path) -> None:
    pdf = bundle_tree.parent / "report.pdf"
    pdf.write_bytes(b"%PDF-1.4\n")
    doc = run_autograder(bundle_tree, [pdf])
    assert doc["score"] == 0
    assert {t["extra_data"]["harness_status"] for t in doc["tests"]} == {"unsupported_file"}


def test_the_bundle_holds_the_rubric_its_data_and_the_setup(bundle_tree: Path) -> None:
    src = bundle_tree / "source"
    rubric = yaml.safe_load((src / "rubric.yaml").read_text())
    assert rubric["tests"][0]["dataset"]["path"] == "data/test1_short.csv"
    assert (src / "data" / "test1_short.csv").is_file()
    assert (src / "data" / "test1_short.yaml").is_file()  # the sidecar (map) goes with it
    assert (src / "pfcompare" / "pyproject.toml").is_file()
    setup = (src / "setup.sh").read_text()
    assert "bubblewrap" in setup and 'pip install "$SRC/pfcompare"' in setup
    check = subprocess.run(["bash", "-n", str(src / "setup.sh")], capture_output=True)
    assert check.returncode == 0, check.stderr


def test_the_bundle_is_the_same_bytes_when_built_twice(tmp_path: Path, small_rubric: Path) -> None:
    from eval.grading.bundle import build_bundle

    build_bundle(str(small_rubric), tmp_path / "a.zip")
    build_bundle(str(small_rubric), tmp_path / "b.zip")
    assert (tmp_path / "a.zip").read_bytes() == (tmp_path / "b.zip").read_bytes()


# -- student kit ---------------------------------------------------------------------------


def _distinctive_reference_lines() -> list[str]:
    """Lines of the reference solution found in no other file of the project (tests aside)."""
    others = [
        p.read_text(errors="replace")
        for part in ("models", "estimators", "datasets", "eval", "configs", "templates")
        for p in (REPO / part).rglob("*")
        if p.is_file() and p.suffix in (".py", ".yaml", ".md") and p != REFERENCE
    ]
    blob = "\n".join([*others, (REPO / "README.md").read_text()])
    lines = {ln.strip() for ln in REFERENCE.read_text().splitlines()}
    return sorted(ln for ln in lines if len(ln) >= 20 and ln not in blob)


def test_the_student_kit_holds_no_reference_solution_and_no_hidden_test(tmp_path: Path) -> None:
    from eval.grading.release import build_kit

    kit = tmp_path / "kit"
    files = build_kit("default", kit)
    names = {p.as_posix() for p in files}
    assert {"starter.py", "public_rubric.yaml", "STUDENT.md"} <= names
    assert "pfcompare/templates/starter.py" in names
    assert not any(n.endswith("reference.py") for n in names)
    rubric = load_rubric("default")
    hidden = [t for t in rubric.tests if t.visibility != "visible"]
    assert hidden
    secrets = _distinctive_reference_lines()
    assert len(secrets) > 20  # the check has teeth: the reference's own code lines
    for t in hidden:
        secrets.append(t.name)
        secrets.append(yaml.safe_dump(t.dataset, default_flow_style=True).strip())
        secrets.append(f"seed: {t.dataset['seed']}")
    for rel in files:
        text = (kit / rel).read_bytes().decode("utf-8", errors="replace")
        leaked = [s for s in secrets if s in text]
        assert not leaked, (rel, leaked[:3])
    public = yaml.safe_load((kit / "public_rubric.yaml").read_text())
    assert [t["name"] for t in public["tests"]] == [
        t.name for t in rubric.tests if t.visibility == "visible"
    ]


def test_a_student_grades_the_starter_with_the_kit_alone(
    tmp_path: Path, small_rubric: Path
) -> None:
    from eval.grading.release import build_kit

    kit = tmp_path / "kit"
    build_kit(str(small_rubric), kit)
    text = "\n".join(p.read_text(errors="replace") for p in kit.rglob("*.yaml"))
    assert "8675309" not in text and "secret varied run" not in text
    e = env()
    e["PYTHONPATH"] = str(kit / "pfcompare")
    proc = subprocess.run(
        [sys.executable, "-m", "eval.grade", "submission=../starter.py", f"out={tmp_path / 'o'}"],
        cwd=kit / "pfcompare",
        capture_output=True,
        text=True,
        timeout=600,
        env=e,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "o" / "results.json").read_text())
    assert [t["name"] for t in doc["tests"]] == ["public short run"]
    direct = grade_submission(STARTER, load_rubric(small_rubric).visible_only())
    assert doc["score"] == direct.score


@pytest.mark.parametrize(
    ("module", "args", "words"),
    [
        ("eval.grading.bundle", ["rubric=default"], "missing out="),
        ("eval.grading.bundle", ["out=x.tar"], "must name a .zip"),
        ("eval.grading.bundle", ["out=x.zip", "rubric=nonexistent"], "no such rubric"),
        ("eval.grading.release", ["out"], "expected key=value"),
        ("eval.grading.release", ["out=k", "colour=blue"], "unknown option 'colour'"),
        ("eval.grading.autograder", ["roots=/x"], "unknown option 'roots'"),
    ],
)
def test_packaging_commands_reject_bad_options_in_one_line(
    tmp_path: Path, module: str, args: list[str], words: str
) -> None:
    proc = run(module, *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr
    assert not list(tmp_path.iterdir())  # nothing half-written


# -- notebooks and files that are not submissions -------------------------------------------


def test_a_notebook_is_its_code_cells_in_order_without_ipython_syntax(tmp_path: Path) -> None:
    src, notes = notebook_source(notebook(tmp_path / "n.ipynb", STARTER_CELLS))
    compile(src, "n.py", "exec")  # valid Python
    assert "%" not in src.replace("% ", "") and "!pip" not in src and "?" not in src
    assert src.index("import numpy") < src.index("def make_estimator") < src.index("X = 1")
    assert "np.zeros(3)" not in src  # the %%timeit cell is dropped whole
    assert len(notes) == 6
    assert notes[0] == "code cell 1, line 1: IPython syntax '%matplotlib inline' dropped"
    assert "cell magic '%%timeit'" in notes[2]
    assert "if False:\n    pass" in src  # an indented magic keeps its block valid


def test_a_broken_notebook_is_an_unsupported_file(tmp_path: Path) -> None:
    (tmp_path / "bad.ipynb").write_text("{ not json")
    prep = prepare(tmp_path / "bad.ipynb", tmp_path / "work")
    assert prep.path is None and prep.status == "unsupported_file"
    assert "not a valid Jupyter notebook" in prep.problem
    empty = notebook(tmp_path / "empty.ipynb", [("markdown", "only words")])
    assert "no code cells" in prepare(empty, tmp_path / "work").problem


def test_every_file_of_a_class_folder_is_a_row(tmp_path: Path, small_rubric: Path) -> None:
    folder = tmp_path / "class"
    folder.mkdir()
    (folder / "ann.py").write_text(STARTER.read_text())
    notebook(folder / "ben.ipynb", STARTER_CELLS)
    (folder / "cat.pdf").write_bytes(b"%PDF")
    (folder / "dan").mkdir()
    (folder / "dan" / "report.docx").write_bytes(b"PK")
    (folder / ".DS_Store").write_bytes(b"")
    ids = [sid for sid, _ in list_students(folder)]
    assert ids == ["ann", "ben", "cat.pdf", "dan"]
    rub = load_rubric(small_rubric)
    out = tmp_path / "out"
    for sid, entry in list_students(folder):
        prep = prepare(entry, out / "students" / sid)
        grade_submission(
            prep.path,
            rub,
            out / "students" / sid,
            student=sid,
            problem=prep.problem,
            problem_status=prep.status,
            notes=prep.notes,
        )
    grades = write_class_outputs(out, rub, ids)
    status = grades.groupby("student")["status"].agg(set).to_dict()
    assert status == {
        "ann": {"ok"},
        "ben": {"ok"},
        "cat.pdf": {"unsupported_file"},
        "dan": {"unsupported_file"},
    }
    scores = grades.groupby("student")["score"].sum()
    assert scores["ann"] == scores["ben"] > 0  # the notebook is the same code as ann's file
    assert "report.docx" in grades[grades.student == "dan"]["reason"].iloc[0]
    # The leaderboard: ranked by score, then hidden ATE; n/a (did not run) last.
    board = (out / "leaderboard.csv").read_text().splitlines()
    assert board[0] == "rank,student,Score,Hidden ATE (m)"
    assert [row.split(",")[1] for row in board[1:]] == ["ann", "ben", "cat.pdf", "dan"]
    assert board[3].endswith(",0,n/a")
    report = (out / "report.md").read_text()
    assert "## Leaderboard" in report and "| 1 | ann |" in report


def test_leaderboard_entries_are_validated(tmp_path: Path) -> None:
    def doc(board: Any) -> dict[str, Any]:
        return {**SMALL, "leaderboard": board}

    cases = [
        ([{"name": "x"}], "exactly one of value"),
        ([{"name": "x", "value": "score", "test": 1}], "exactly one of value"),
        ([{"name": "x", "value": "median"}], "value must be one of score, percent"),
        ([{"name": "x", "test": 9}], "no test 9"),
        ([{"name": "x", "test": 1, "order": "up"}], "order must be asc or desc"),
        ([{"name": "x", "test": 1, "colour": 2}], "unknown key(s) ['colour']"),
        ({"name": "x"}, "must be a list"),
    ]
    for board, words in cases:
        with pytest.raises(GradingError, match=None) as info:
            parse_rubric(doc(board), base=tmp_path)
        assert words in str(info.value) and "\n" not in str(info.value)
    r = parse_rubric(doc([{"name": "ATE", "test": "public short run"}]), base=tmp_path)
    assert r.leaderboard[0].order == "asc" and r.leaderboard[0].test == "public short run"
    # The public view keeps only the entries of visible tests.
    r = parse_rubric(SMALL, base=tmp_path).visible_only()
    assert [e.name for e in r.leaderboard] == ["Score"]


# -- regrading -----------------------------------------------------------------------------


def test_regrading_an_unchanged_class_skips_everyone(tmp_path: Path, small_rubric: Path) -> None:
    folder = tmp_path / "class"
    folder.mkdir()
    for name in ("amy", "bob", "cyd"):
        (folder / f"{name}.py").write_text(STARTER.read_text() + f"\n# {name}\n")
    out = tmp_path / "out"
    args = [f"submissions={folder}", f"rubric={small_rubric}", f"out={out}"]

    def grade(*extra: str) -> tuple[str, dict[str, float]]:
        proc = run("eval.grade", *args, *extra)
        assert proc.returncode == 0, proc.stderr
        times = {
            s: (out / "students" / s / "results.json").stat().st_mtime_ns
            for s in ("amy", "bob", "cyd")
        }
        return proc.stdout, times

    first, t1 = grade()
    assert "student(s) unchanged" not in first
    again, t2 = grade()
    assert "3 of 3 student(s) unchanged" in again and t2 == t1
    (folder / "bob.py").write_text(STARTER.read_text() + "\n# bob, second try\n")
    changed, t3 = grade()
    assert "2 of 3 student(s) unchanged" in changed
    assert t3["bob"] != t2["bob"] and t3["amy"] == t2["amy"] and t3["cyd"] == t2["cyd"]
    forced, t4 = grade("regrade=all")
    assert "student(s) unchanged" not in forced and all(t4[s] != t3[s] for s in t4)
    # A different rubric (other thresholds) is a change too.
    other = small_rubric.parent / "other.yaml"
    doc = yaml.safe_load(small_rubric.read_text())
    doc["tests"][0]["zero_credit"] = 2.0
    other.write_text(yaml.safe_dump(doc))
    proc = run("eval.grade", f"submissions={folder}", f"rubric={other}", f"out={out}")
    assert proc.returncode == 0 and "student(s) unchanged" not in proc.stdout
    summary = json.loads((out / "students" / "amy" / "results.json").read_text())
    assert summary["extra_data"]["rubric"] == "workflow-test"


def test_a_bad_regrade_option_is_one_line_exit_2(tmp_path: Path) -> None:
    proc = run("eval.grade", f"submissions={tmp_path}", "regrade=some")
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: regrade must be one of changed, all, got 'some'"


def test_the_grading_key_follows_every_input(tmp_path: Path, small_rubric: Path) -> None:
    from eval.grading.regrade import grading_key

    sub = tmp_path / "s.py"
    sub.write_text("x = 1\n")
    rub = load_rubric(small_rubric)
    base = grading_key(sub, rub, {"visible_only": "null"})
    assert grading_key(sub, rub, {"visible_only": "null"}) == base
    assert grading_key(sub, rub, {"visible_only": "true"}) != base
    assert grading_key(sub, rub.visible_only(), {"visible_only": "null"}) != base
    sub.write_text("x = 2\n")
    assert grading_key(sub, rub, {"visible_only": "null"}) != base
    sub.write_text("x = 1\n")
    data = small_rubric.parent / "short.csv"
    saved = data.read_bytes()
    try:
        data.write_bytes(saved.replace(b"0.1", b"0.2", 1))
        assert grading_key(sub, rub, {"visible_only": "null"}) != base
    finally:
        data.write_bytes(saved)
