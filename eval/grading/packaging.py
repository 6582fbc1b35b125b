"""Shared by the Gradescope bundle and the student kit: copy the project and a rubric's data.

Recommended import: ``from eval.grading.packaging import copy_project, portable_rubric``.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from eval.grading import GradingError
from eval.grading.rubric import REPO_ROOT, Rubric

#: Besides the packages pyproject.toml lists, what a copy of the project holds (what
#: ``pip install`` and ``python -m eval.grade`` need).
PROJECT_EXTRAS = ("pyproject.toml", "README.md", "configs", "templates")


def project_items() -> tuple[str, ...]:
    """The project's installable parts: the top-level folder of every package pyproject.toml
    lists, then :data:`PROJECT_EXTRAS`."""
    import tomllib

    meta = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    packages = meta.get("tool", {}).get("setuptools", {}).get("packages", [])
    tops = dict.fromkeys(str(p).split(".")[0] for p in packages)
    return (*tops, *PROJECT_EXTRAS)


_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", ".*")


def copy_project(dest: Path, *, skip: Callable[[Path], bool] = lambda p: False) -> list[Path]:
    """Copy the project's installable tree into ``dest``; ``skip(relative path)`` leaves
    files out. Returns the files written (relative to ``dest``)."""
    written: list[Path] = []
    for item in project_items():
        src = REPO_ROOT / item
        if not src.exists():
            continue
        files = [src] if src.is_file() else sorted(p for p in src.rglob("*") if p.is_file())
        for f in files:
            rel = f.relative_to(REPO_ROOT)
            if any(part.startswith(".") or part == "__pycache__" for part in rel.parts):
                continue
            if f.suffix in (".pyc", ".pyo") or skip(rel):
                continue
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(f, dest / rel)
            written.append(rel)
    return written


def portable_rubric(
    rubric: Rubric,
    dest: Path,
    data_dir: str = "data",
    tests: Sequence[Any] | None = None,
    drop_keys: Sequence[str] = (),
) -> dict[str, Any]:
    """A rubric document for ``dest/rubric.yaml`` whose data files are copied under
    ``dest/data_dir`` (paths relative to the rubric), with only ``tests`` (default: all) and
    without the test keys ``drop_keys``."""
    if rubric.path is None or not rubric.path.is_file():
        raise GradingError("a rubric file is needed to package it")
    doc = yaml.safe_load(rubric.path.read_text(encoding="utf-8"))
    raw_tests = doc.get("tests", [])
    keep = list(rubric.tests if tests is None else tests)
    defaults = dict(doc.get("defaults", {}) or {})
    for key in ("dataset", *drop_keys):
        defaults.pop(key, None)
    out_tests = []
    for spec in keep:
        raw = {k: v for k, v in raw_tests[spec.number - 1].items() if k not in drop_keys}
        dataset = dict(spec.dataset)
        for key in ("path", "root"):
            value = dataset.get(key)
            if not isinstance(value, str) or not value:
                continue
            src = Path(value)
            if not src.exists():
                raise GradingError(f"rubric test {spec.number}: {src} does not exist")
            rel = Path(data_dir) / f"test{spec.number}_{src.name}"
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            if src.is_dir():
                shutil.copytree(src, target, ignore=_IGNORE, dirs_exist_ok=True)
            else:
                shutil.copy2(src, target)
                sidecar = src.with_suffix(".yaml")
                if sidecar.is_file():
                    shutil.copy2(sidecar, target.with_suffix(".yaml"))
            dataset[key] = rel.as_posix()
        raw["dataset"] = dataset
        out_tests.append(raw)
    doc["defaults"] = defaults
    doc["tests"] = out_tests
    names = {t.name for t in keep}
    numbers = {t.number: t.name for t in keep}
    board = []
    for e in doc.get("leaderboard", []) or []:
        t = e.get("test") if isinstance(e, dict) else None
        name = numbers.get(t) if isinstance(t, int) else t
        if t is None or name in names:
            if isinstance(t, int):
                e = {**e, "test": name}
            board.append(e)
    if "leaderboard" in doc:
        doc["leaderboard"] = board
    return dict(doc)


def parse_options(argv: list[str], allowed: dict[str, str | None], prog: str) -> dict[str, str]:
    """``key=value`` options; an unknown key, a bare word or a missing required key is one
    :class:`GradingError` line. ``allowed`` maps each key to its default (None: required)."""
    opts: dict[str, str] = {}
    for tok in argv:
        if tok in ("-h", "--help"):
            keys = " ".join(f"{k}=..." if v is None else f"[{k}={v}]" for k, v in allowed.items())
            print(f"usage: python -m {prog} {keys}")
            raise SystemExit(0)
        if "=" not in tok:
            raise GradingError(f"{prog}: expected key=value, got {tok!r}")
        key, value = tok.split("=", 1)
        if key not in allowed:
            raise GradingError(f"{prog}: unknown option {key!r}; valid: {', '.join(allowed)}")
        opts[key] = value
    for key, default in allowed.items():
        if key not in opts:
            if default is None:
                raise GradingError(f"{prog}: missing {key}=...")
            opts[key] = default
    return opts


def run_main(main: Callable[[list[str]], int]) -> None:
    """Run a packaging command: bad input is one line on stderr and exit code 2."""
    from models.errors import EstimationError

    try:
        code = main(sys.argv[1:])
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        code = 130
    sys.exit(code)
