"""What a student handed in, as something the grader can run: files, folders and notebooks.

Recommended import: ``from eval.grading.intake import list_students, prepare``.

A class folder holds one entry per student: a ``.py`` file, a ``.ipynb`` notebook or a folder
(id: the file's stem or the folder's name). Every other file is an entry too (id: its full
name) that is graded as ``unsupported_file``: nothing in the folder is silently dropped, except
hidden names (starting with ``.`` or ``_``) and ``__pycache__``.

:func:`prepare` turns an entry into the path the child imports (a notebook becomes a module,
:mod:`eval.grading.notebook`), or says why there is none, with the status code of that reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from eval.grading import GradingError

#: Suffixes of files that are submissions; any other file is ``unsupported_file``.
SUBMISSION_SUFFIXES = (".py", ".ipynb")
UNSUPPORTED = "unsupported_file"


@dataclass(frozen=True, kw_only=True)
class Prepared:
    """An entry made ready: ``path`` to import, or ``None`` with ``problem`` and ``status``."""

    path: Path | None
    problem: str = ""
    status: str = "import_error"
    notes: tuple[str, ...] = field(default_factory=tuple)


def student_id(entry: Path) -> str:
    if entry.is_dir() or entry.suffix in SUBMISSION_SUFFIXES:
        return entry.stem if entry.is_file() else entry.name
    return entry.name


def list_students(folder: Path) -> list[tuple[str, Path]]:
    """``(student id, entry)`` for every entry of ``folder``, sorted by id (deterministic)."""
    if not folder.is_dir():
        raise GradingError(f"{folder}: no such submissions folder")
    entries = [
        (student_id(p), p)
        for p in sorted(folder.iterdir())
        if not p.name.startswith((".", "_")) and (p.is_dir() or p.is_file())
    ]
    ids = [s for s, _ in entries]
    dup = sorted({s for s in ids if ids.count(s) > 1})
    if dup:
        raise GradingError(
            f"{folder}: two entries for the same student id(s) {dup} (e.g. a .py and a .ipynb); "
            "keep one"
        )
    if not entries:
        raise GradingError(f"{folder}: no submissions (expected .py or .ipynb files or folders)")
    return sorted(entries)


def _unsupported(entry: Path) -> Prepared:
    kind = f"a {entry.suffix} file" if entry.suffix else "a file without a suffix"
    return Prepared(
        path=None,
        status=UNSUPPORTED,
        problem=f"{UNSUPPORTED}: {entry.name} is {kind}; a submission is a .py file, a .ipynb "
        "notebook or a folder",
    )


def _notebook(nb: Path, work_dir: Path) -> Prepared:
    from eval.grading.notebook import notebook_to_module

    try:
        path, notes = notebook_to_module(nb, work_dir / "notebook")
    except GradingError as exc:
        return Prepared(path=None, status=UNSUPPORTED, problem=f"{UNSUPPORTED}: {exc}")
    return Prepared(path=path, notes=tuple(notes))


def prepare(entry: Path, work_dir: Path) -> Prepared:
    """The importable submission of ``entry``; a notebook is converted into ``work_dir``."""
    from eval.grading.grader import find_submission

    if entry.is_file():
        if entry.suffix == ".ipynb":
            return _notebook(entry, work_dir)
        if entry.suffix != ".py":
            return _unsupported(entry)
    path, problem = find_submission(entry)
    if path is not None or not entry.is_dir():
        return Prepared(path=path, problem=problem)
    books = sorted(p for p in entry.glob("*.ipynb") if not p.name.startswith("."))
    if not list(entry.glob("*.py")):
        if (entry / "submission.ipynb").is_file():
            return _notebook(entry / "submission.ipynb", work_dir)
        if len(books) == 1:
            return _notebook(books[0], work_dir)
        if len(books) > 1:
            problem = (
                f"{len(books)} notebooks and no submission.ipynb: cannot tell which one to grade"
            )
        others = sorted(p.name for p in entry.iterdir() if not p.name.startswith("."))
        if not books and others:
            shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
            return Prepared(
                path=None,
                status=UNSUPPORTED,
                problem=f"{UNSUPPORTED}: no .py file or .ipynb notebook among {shown}",
            )
    return Prepared(path=None, problem=problem)
