"""The history check flags development narration in shipped text and nothing legitimate."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "check_history_words.py"

_spec = importlib.util.spec_from_file_location("check_history_words", SCRIPT)
assert _spec is not None and _spec.loader is not None
check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check)


@pytest.mark.parametrize(
    "line",
    [
        "Recovery strategies (issue 8) re-spread the particles.",
        "as in issue #12",
        "the issue's 'done when' list",
        "Measured by the lead on this project's 2-core machine.",
        "this 2-core box spins",
        "a machine shared by six developers (load average ~7)",
        "at a load of 3-5",
        "measured at 01:15 UTC",
        "in the two previous runs (the previous commit and the one before)",
        "left as found",
        "on this 24 GB machine the estimate is",
        "written in this session",
        "on this development machine Python lives under /root",
        "timings on the shared machine",
    ],
)
def test_history_phrases_are_flagged(line: str) -> None:
    assert check.find_history(line), line


@pytest.mark.parametrize(
    "line",
    [
        '@pytest.fixture(scope="session")',
        "the child runs in its own session; its process group is killed",
        "starts the child in a fresh session (setsid)",
        "known issues are listed in the tracker",
        "vectorised over the leading axis",
        "Timings on a shared machine are noisy: compare figures from the same run only.",
        "on 2026-12-15 20:02 UTC, on:",
        "- CPU: Intel Xeon; 2 logical cores (2 usable by this process)",
        "the load on the filter grows with N",
        "no such user on this machine",
    ],
)
def test_legitimate_uses_are_not_flagged(line: str) -> None:
    assert check.find_history(line) == [], line


def test_the_script_reports_file_and_line_and_exits_1(tmp_path: Path) -> None:
    bad = tmp_path / "bad.md"
    bad.write_text("fine\nsee issue 3 for why\n")
    good = tmp_path / "good.md"
    good.write_text("what the code does and why\n")
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(bad), str(good)], capture_output=True, text=True
    )
    assert done.returncode == 1
    assert "bad.md:2: 'issue 3'" in done.stdout and "good.md" not in done.stdout
    done = subprocess.run([sys.executable, str(SCRIPT), str(good)], capture_output=True, text=True)
    assert done.returncode == 0 and "1 files clean" in done.stdout


def test_the_shipped_files_include_sources_tests_and_docs() -> None:
    files = {p.relative_to(REPO).as_posix() for p in check.shipped_files()}
    assert {"README.md", "eval/__main__.py", "tests/test_docs.py", "mkdocs.yml"} <= files
    assert "scripts/check_history_words.py" not in files
