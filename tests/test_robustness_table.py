"""``python -m eval.robustness``: the goals table (one scenario, quick), Markdown formatting."""

from __future__ import annotations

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
