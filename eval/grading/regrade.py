"""Regrading a class: skip every student whose submission, rubric and project are unchanged.

Recommended import: ``from eval.grading.regrade import grading_key, is_current``.

A student's **grading key** is a SHA-256 over the content of their entry (the file, or every
file of their folder), the rubric (its file, every parsed test with its dataset config, and the
content of every data file or folder a test reads), the project's own code and configs
(:func:`project_version`), and the grading options. After a student's ``results.json`` is
written, the key goes beside it in ``grading_key.json``; a later class run into the same output
folder skips that student while the key is the same (``regrade=all`` grades everyone again).
A grading that dies half-way leaves no key (the old one is removed before grading starts), so
that student is graded again next time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path
from typing import Any

from datasets.atomic import atomic_write_text
from eval.grading.rubric import REPO_ROOT, Rubric

KEY_FILE = "grading_key.json"
PLAN_FILE = "regrade_plan.json"
#: What ``regrade=`` accepts: ``changed`` (default) skips unchanged students, ``all`` does not.
MODES = ("changed", "all")
_SKIP_DIRS = {"__pycache__", ".git", ".mypy_cache", ".ruff_cache", ".pytest_cache"}


def _files(root: Path) -> Iterable[Path]:
    if root.is_file():
        yield root
        return
    for p in sorted(root.rglob("*")):
        skipped = _SKIP_DIRS.intersection(p.relative_to(root).parts[:-1])
        if p.is_file() and not skipped and p.suffix not in (".pyc", ".pyo"):
            yield p


def tree_digest(root: Path) -> str:
    """SHA-256 over a file's bytes, or over every file of a folder (relative names and bytes)."""
    h = hashlib.sha256()
    root = Path(root)
    if not root.exists():
        h.update(b"<missing>")
        return h.hexdigest()
    for p in _files(root):
        rel = p.name if root.is_file() else p.relative_to(root).as_posix()
        h.update(rel.encode() + b"\0")
        with p.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        h.update(b"\0")
    return h.hexdigest()


@lru_cache(maxsize=1)
def project_version() -> str:
    """SHA-256 of the project's code, configs and bundled data (its version for regrading):
    every file a Gradescope bundle or a student kit copies."""
    from eval.grading.packaging import project_items

    h = hashlib.sha256()
    for part in project_items():
        h.update(part.encode() + b"\0" + tree_digest(REPO_ROOT / part).encode())
    return h.hexdigest()


def rubric_digest(rubric: Rubric) -> str:
    """SHA-256 of the rubric as parsed (tests, datasets, leaderboard) and of its data files."""
    h = hashlib.sha256()
    doc = dataclasses.asdict(dataclasses.replace(rubric, path=None))
    h.update(json.dumps(doc, sort_keys=True, default=str).encode())
    for test in rubric.tests:
        for key in ("path", "root"):
            value = test.dataset.get(key)
            if isinstance(value, str) and value:
                h.update(key.encode() + b"\0" + tree_digest(Path(value)).encode())
    return h.hexdigest()


def grading_key(entry: Path, rubric: Rubric, options: dict[str, Any]) -> str:
    """The key of grading ``entry`` on ``rubric`` with ``options`` by this project version."""
    parts = {
        "submission": tree_digest(entry),
        "rubric": rubric_digest(rubric),
        "project": project_version(),
        "options": {str(k): str(v) for k, v in sorted(options.items())},
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def is_current(target: Path, key: str) -> bool:
    """Whether ``target`` (a student's output folder) holds results graded with ``key``."""
    try:
        saved = json.loads((target / KEY_FILE).read_text())
        json.loads((target / "results.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(saved, dict) and saved.get("key") == key


def write_key(target: Path, key: str) -> None:
    atomic_write_text(target / KEY_FILE, json.dumps({"key": key}) + "\n")


def clear_key(target: Path) -> None:
    (target / KEY_FILE).unlink(missing_ok=True)


def write_plan(out: Path, keys: dict[str, str]) -> None:
    """The keys of the students this run grades (each job records its own when done)."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / PLAN_FILE, json.dumps(keys, indent=1, sort_keys=True) + "\n")


def planned_key(out: Path, student: str) -> str | None:
    try:
        plan = json.loads((out / PLAN_FILE).read_text())
    except (OSError, ValueError):
        return None
    value = plan.get(student) if isinstance(plan, dict) else None
    return value if isinstance(value, str) else None
