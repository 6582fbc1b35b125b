"""Where the configs and templates are: the checkout's folders, or their copies inside the wheel.

Recommended import: ``from eval import paths``.

A checkout (or ``pip install -e .``) reads ``configs/`` and ``templates/`` beside the packages;
an installed wheel carries the same files as ``eval/_configs`` and ``eval/_templates``
(``[tool.setuptools.package-dir]`` in pyproject.toml), so ``python -m eval`` runs from any
directory.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _first(*candidates: Path) -> Path:
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[0]


def config_dir() -> Path:
    """The config tree of ``python -m eval`` and ``python -m eval.grade``."""
    return _first(_PACKAGE / "_configs", _PACKAGE.parent / "configs")


def templates_dir() -> Path:
    """The students' templates (the grading interface, ``make_estimator(context)``)."""
    return _first(_PACKAGE / "_templates", _PACKAGE.parent / "templates")
