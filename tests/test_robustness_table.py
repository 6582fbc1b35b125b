"""``python -m eval.robustness``: the goals table (one scenario, quick), Markdown formatting."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import shared_data

from eval import robustness


def test_format_table_marks_missed_goals() -> None:
    rows = [
        robustness.Row("a", "1.0", "<= 2", True, "x=1"),
        robustness.Row("b", "3.0", "<= 2", False, "x=2"),
    ]
    table = robustness.format_table(rows).splitlines()
    assert table[0].startswith("| scenario | measured | goal | met |")
    assert table[2] == "| a | 1.0 | <= 2 | yes | `x=1` |"
    assert table[3] == "| b | 3.0 | <= 2 | NO | `x=2` |"


def test_lab4_report_row_reproduces_the_report(capsys: pytest.CaptureFixture[str]) -> None:
    shared_data("hmc_e205_pylon_square", robustness.LAB_LOGS[0])
    assert robustness.main(["--only", "lab4-report", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "| lab4-report | path RMSE 0.2" in out and "| yes |" in out


def test_seed_ranges_parse_and_bad_ones_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert robustness.seed_range("10..19") == range(10, 20)
    assert robustness.seed_range("3") == range(3, 4)
    for bad in ("5..2", "-1..3", "a..b"):
        with pytest.raises(ValueError):
            robustness.seed_range(bad)
    assert robustness.main(["--only", "lab4-report", "--seeds", "5..2"]) == 2
    assert "error: --seeds" in capsys.readouterr().err


def test_the_results_page_holds_the_rows_of_the_chosen_seeds(tmp_path: Path) -> None:
    """One seed the defaults do not run (7), an override of the PF runs, a written page."""
    shared_data("hmc_e205_pylon_square", robustness.LAB_LOGS[0])
    page = tmp_path / "robustness.md"
    argv = ["--only", "lab4-report", "--seeds", "7", "--pf", "resampler=systematic"]
    assert robustness.main([*argv, "--markdown", str(page)]) == 0
    text = page.read_text()
    assert text.startswith(f"# {robustness.PAGE_TITLE} (filter seeds 7)\n")
    assert (
        "python -m eval.robustness --only lab4-report --seeds 7 --pf resampler=systematic" in text
    )
    row = next(line for line in text.splitlines() if line.startswith("| lab4-report |"))
    assert "seed=7 resampler=systematic`" in row
    rmse = float(row.split("path RMSE ")[1].split()[0])
    assert 0.1 < rmse < 0.4
