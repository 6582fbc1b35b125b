"""The installed version of pfcompare and, in a git checkout, the commit: recorded in every run.

Recommended import: ``from eval.version import __version__, provenance``.
"""

from __future__ import annotations

import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent


def _version() -> str:
    try:
        return metadata.version("pfcompare")
    except metadata.PackageNotFoundError:  # a checkout on PYTHONPATH, not installed
        try:
            import tomllib

            data = tomllib.loads((_ROOT / "pyproject.toml").read_text())
            return str(data["project"]["version"])
        except (OSError, KeyError, ValueError):
            return "unknown"


__version__ = _version()


@cache
def git_commit() -> str | None:
    """The commit of the checkout the code runs from (``None`` for an installed wheel or no
    git); ``+dirty`` when tracked files differ from it."""
    if not (_ROOT / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(_ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{head}+dirty" if head and dirty else head or None


def provenance() -> dict[str, str | None]:
    """``{"version": ..., "git_commit": ...}`` for metrics.json and results.csv."""
    return {"version": __version__, "git_commit": git_commit()}
