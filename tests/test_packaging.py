"""The wheel carries the configs, templates and default dataset: installed into a fresh virtual
environment, ``python -m eval`` runs from an empty folder, far from any checkout."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HYDRA_FULL_ERROR")}
    env["MPLBACKEND"] = "Agg"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The python of a fresh venv with the wheel installed (its dependencies come from the
    system site-packages, so nothing is downloaded but the build backend)."""
    root = tmp_path_factory.mktemp("wheel")
    dist = root / "dist"
    # built from a copy of the sources, so setuptools' build/ and *.egg-info stay out of the
    # checkout (and nothing left in it can end up in the wheel)
    source = root / "source"
    shutil.copytree(
        REPO,
        source,
        ignore=shutil.ignore_patterns(
            ".git",
            "outputs",
            "build",
            "*.egg-info",
            "__pycache__",
            ".*_cache",
            "site",
            ".venv",
            # written by the suite's other worker while this copy is made
            ".hypothesis",
            ".benchmarks",
        ),
    )
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(source)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = dist.glob("pfcompare-*.whl")
    env_dir = root / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=True)
    python = env_dir / "bin" / "python"
    install = subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert install.returncode == 0, install.stderr
    return python


@pytest.mark.slow
def test_the_wheel_runs_the_main_command_from_any_folder(installed: Path, tmp_path: Path) -> None:
    where = subprocess.run(
        [
            str(installed),
            "-c",
            "import eval, eval.paths as p; print(eval.__file__, p.config_dir())",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=_env(),
        timeout=120,
    )
    assert where.returncode == 0, where.stderr
    module_file, config_dir = where.stdout.split()
    assert str(REPO) not in module_file and "site-packages" in module_file
    assert config_dir.endswith(os.path.join("eval", "_configs"))
    run = subprocess.run(
        # The numpy path: the compiled one would first compile its kernels (minutes) in the
        # fresh install, which tests/test_compiled.py covers.
        [
            str(installed),
            "-m",
            "eval",
            "estimator=pf",
            "particles=1000",
            "estimator.compiled=false",
            "output.plots=false",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    (metrics_file,) = tmp_path.glob("outputs/runs/*/metrics.json")
    m = json.loads(metrics_file.read_text())
    assert m["complete"] and m["dataset"] == "sim_default" and m["particles"] == 1000
    assert 0 < m["path_rmse"] < 0.5
    assert (
        m["version"] == tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    )
    assert m["git_commit"] is None  # an installed wheel knows no checkout
    bad = subprocess.run(
        [str(installed), "-m", "eval", "estimatr=pf"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=_env(),
        timeout=120,
    )
    assert bad.returncode == 2
    assert (
        bad.stderr.strip().splitlines() == [bad.stderr.strip()]
        and "did you mean 'estimator'?" in bad.stderr
    )


@pytest.mark.slow
def test_the_wheel_carries_the_templates_and_the_rubric(installed: Path, tmp_path: Path) -> None:
    code = (
        "from eval import paths; from eval.grading import rubric;"
        "print((paths.templates_dir() / 'starter.py').is_file(), rubric.RUBRIC_DIR.is_dir())"
    )
    out = subprocess.run(
        [str(installed), "-c", code], cwd=tmp_path, capture_output=True, text=True, env=_env()
    )
    assert out.stdout.split() == ["True", "True"], out.stderr
