"""Results pages are written by the scripts that measure them: command, date, machine, table."""

from __future__ import annotations

import datetime as dt
import re
from pathlib import Path

import pytest

from eval import accuracy, bench, resultsdoc


def test_a_results_page_states_its_command_date_and_machine(tmp_path: Path) -> None:
    page = tmp_path / "r.md"
    when = dt.datetime(2026, 1, 2, 3, 4, tzinfo=dt.UTC)
    resultsdoc.write_results_page(
        page, "Title", "python -m eval.x --y", ["Intro."], ["| a |", "| - |"], now=when
    )
    text = page.read_text()
    assert text.startswith("# Title\n")
    assert "```sh\npython -m eval.x --y\n```" in text
    assert "on 2026-01-02 03:04 UTC, on:" in text
    assert re.search(r"^- CPU: .+; \d+ logical cores", text, re.M)
    assert re.search(r"^- Python 3\.\d+.*numpy \d", text, re.M)
    assert text.rstrip().endswith("| a |\n| - |")


def test_the_machine_description_comes_from_the_system() -> None:
    lines = resultsdoc.machine_description()
    assert [line.split(":")[0] for line in lines[:3]] == ["- CPU", "- memory", "- OS"]
    assert lines[3].startswith("- Python ")
    assert resultsdoc.command_line("eval.bench", ["--sizes", "1e3", "a b"]) == (
        "python -m eval.bench --sizes 1e3 'a b'"
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("load", "says"),
    [(3.5, "more than the cores: other work shared the CPU"), (1.1, "not oversubscribed")],
)
def test_the_load_line_says_which_case_applies(load: float, says: str) -> None:
    line = resultsdoc.load_line(load, 2)
    assert f"(1-minute mean): {load:.1f} on 2 cores" in line and says in line
    other = "not oversubscribed" if load > 2 else "shared the CPU"
    assert other not in line


def test_the_accuracy_page_holds_measured_values(tmp_path: Path) -> None:
    page = tmp_path / "acc.md"
    code = accuracy.main(
        ["--rows", "3", "--seeds", "2", "--particles", "100", "--markdown", str(page)]
    )
    assert code == 0
    text = page.read_text()
    assert "python -m eval.accuracy --rows 3 --seeds 2 --particles 100 --markdown" in text
    rows = [line for line in text.splitlines() if line.startswith("| PF") or "EKF" in line]
    assert len(rows) == 3
    cells = [c.strip() for c in rows[2].split("|")]  # EKF: deterministic, sensible errors
    path_rmse = [float(v) for v in cells[3].split(" / ")]
    assert len(path_rmse) == 2 and all(0.0 < v < 0.2 for v in path_rmse)
    assert cells[7] == "–"  # no ESS for a Kalman filter


def test_accuracy_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert accuracy.main(["--seeds", "0"]) == 2
    assert accuracy.main(["--suite", "e205", "--data-root", "/nonexistent"]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_the_speed_page_is_the_benchmark_table(tmp_path: Path) -> None:
    row = {
        "implementation": "compiled",
        "particles": 1000,
        "steps": 1010,
        "rate_median": 2.5e7,
        "rate_min": 2.0e7,
        "rate_max": 3.0e7,
        "ratio_to_numpy": 8.0,
        "whole_run_s": 0.0404,
        "peak_rss_mb": 170.0,
        "ate_m": 0.166,
    }
    page = tmp_path / "speed.md"
    bench.write_markdown(page, [row], ["--sizes", "1e3"])
    text = page.read_text()
    assert "python -m eval.bench --sizes 1e3" in text
    assert (
        "| compiled | 1,000 | 1010 | 25.00 M/s (20.00-30.00) | 8.00x | 0.0404 s | 170 MB |" in text
    )
