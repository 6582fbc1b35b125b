"""Fail on development history in shipped text: work-item numbers, people, machines, load.

    python scripts/check_history_words.py [PATH ...]

Shipped text (the README, the changelog, the docs, the configs, the package sources, the
templates, the tests and the scripts) says what the code does and why. It never says which
work item or person did something ("issue 8", "the lead"), in which work session, or on what
machine under what load a figure was measured ("this 2-core box", "load average 7"): that
belongs in the version history, and a results page states its machine as data, written by
the script that measured it.

Each pattern below is precise enough not to flag the legitimate uses of its words: a process
*session* (``setsid``, pytest's ``scope="session"``), "issues" in general, "the leading
axis", a results page's "generated on DATE UTC". Prints ``file:line: text`` for each hit
and exits 1 if there is any, else 0.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: (pattern, what it catches). Case-insensitive.
PATTERNS: tuple[tuple[str, str], ...] = (
    (r"\bissues?\s*#?\d+", "a work-item number"),
    (r"\bthe issue'?s\b", "a work item as the reason"),
    (r"\bdone when\b", "a work item's acceptance criterion"),
    (r"\bthe lead\b", "a person of the team"),
    (
        r"\b(?:this|that|the|a|previous|next|earlier|later|same|one|each|every) "
        r"(?:work |development |coding )?session\b(?! of the child| leader)",
        "a work session",
    ),
    (r"\b\d+-core (?:box|machine|computer|server)\b", "the development machine"),
    (r"\bthis (?:box|development machine|dev machine)\b", "the development machine"),
    (r"\b(?:this|our|the) project's (?:\d+-core )?machine\b", "the development machine"),
    (r"\b(?:the|this|our) shared (?:\d+-core )?(?:box|machine)\b", "the development machine"),
    (r"\bon this \d+ ?GB machine\b", "the development machine"),
    (r"\bload(?: average)? (?:of )?~?\d", "the machine's load"),
    (r"\bload average\b", "the machine's load"),
    (r"\b(?:two|three|four|five|six|seven|eight|\d+) developers\b", "the team"),
    (r"\bmeasured at \d{1,2}:\d{2}\b", "a time of day of a measurement"),
    (r"\bthe previous commit\b|\bthe commit before\b", "the version history"),
    (r"\bleft as found\b", "the work's history"),
)

#: What is shipped: paths (folders or files) relative to the repository root.
SHIPPED = (
    "README.md",
    "CHANGELOG.md",
    "docs",
    "configs",
    "models",
    "estimators",
    "datasets",
    "eval",
    "templates",
    "tests",
    "scripts",
    "mkdocs.yml",
    "pyproject.toml",
    ".ci",
)
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ""}

#: Files that must name the patterns: this checker and its test.
EXEMPT = {"scripts/check_history_words.py", "tests/test_check_history_words.py"}

_COMPILED = [(re.compile(p, re.IGNORECASE), why) for p, why in PATTERNS]


def shipped_files(root: Path = ROOT) -> list[Path]:
    """The tracked files under :data:`SHIPPED` (all files when not in a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--", *SHIPPED],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        paths = [root / p for p in out]
    except (OSError, subprocess.CalledProcessError):
        paths = [
            p
            for s in SHIPPED
            for p in ((root / s).rglob("*") if (root / s).is_dir() else [root / s])
        ]
    return sorted(
        p
        for p in paths
        if p.is_file() and p.suffix in SUFFIXES and p.relative_to(root).as_posix() not in EXEMPT
    )


def find_history(text: str) -> list[tuple[int, str, str]]:
    """``(line number, matched text, what it is)`` for every hit in ``text``."""
    hits = []
    for n, line in enumerate(text.splitlines(), start=1):
        for pattern, why in _COMPILED:
            for m in pattern.finditer(line):
                hits.append((n, m.group(0), why))
    return hits


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    files = [Path(a).resolve() for a in args] if args else shipped_files()
    total = 0
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        for n, found, why in find_history(text):
            rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
            print(f"{rel}:{n}: {found!r} ({why})")
            total += 1
    if total:
        print(f"error: {total} development-history phrase(s) in shipped text", file=sys.stderr)
        return 1
    print(f"history check: {len(files)} files clean")
    return 0


if __name__ == "__main__":
    sys.exit(main())
