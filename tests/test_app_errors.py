"""Every app answers a bad argument with one line on stderr (the key, the valid choices, a
"did you mean" where one is close) and exit code 2: never a usage block or Hydra's message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from clitools import REPO, cli_env, one_error_line


def _app(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )


STARTER = str(REPO / "templates" / "starter.py")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ([f"submission={STARTER}", "rubrik=default"], "'rubrik'; valid: child_user, out,"),
        ([f"submission={STARTER}", "visible_only=maybe"], "visible_only must be true, false"),
        (["submissions=/nowhere", "particles=3"], "unknown config key 'particles'"),
        ([f"submission={STARTER}", "hydra/launcher=jobblib"], "unknown hydra/launcher 'jobblib'"),
        ([f"submission={STARTER}", "rubric=nope"], "nope"),
        (["submission=missing.py"], "missing.py: no such submission file or folder"),
    ],
)
def test_grade_bad_arguments(args: list[str], expected: str, tmp_path: Path) -> None:
    proc = _app("eval.grade", *args, f"out={tmp_path / 'out'}", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc)
    assert expected in line
    if "rubrik" in args[-1]:
        assert line.endswith("did you mean 'rubric'? (use +rubrik=... to add a new key)")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--nope", "x"], "unknown option '--nope'; valid: --help"),
        ([], "the following arguments are required: sweep_dir"),
        (["a", "b"], "unexpected argument 'b'"),
        (["/no/such/sweep"], "no such sweep directory"),
    ],
)
def test_report_bad_arguments(args: list[str], expected: str, tmp_path: Path) -> None:
    proc = _app("eval.report", *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert expected in one_error_line(proc)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--size", "10"], "unknown option '--size'; valid: --help, --impls,"),
        (["--sizes", "abc"], "--sizes: comma-separated numbers, got 'abc'"),
        (["--repeats", "many"], "argument --repeats: invalid int value: 'many'"),
        (["--impls", "numpyy"], "unknown implementation(s) ['numpyy']"),
    ],
)
def test_bench_bad_arguments(args: list[str], expected: str, tmp_path: Path) -> None:
    proc = _app("eval.bench", *args, "--out", str(tmp_path / "b.csv"), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc)
    assert expected in line
    if args[0] == "--size":
        assert line.endswith("did you mean '--sizes'?")
    assert not (tmp_path / "b.csv").exists()
