"""Sweeps end to end: one directory per combination, resume, launchers, the report, exit codes."""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from eval.report import REPORT_HTML, REPORT_MD, RESULTS_CSV, collect_runs
from eval.results import is_complete, load_metrics
from eval.stats import metric_interval
from eval.sweep import SweepProgress, count_finished, progress_enabled, resume_status

REPO = Path(__file__).resolve().parents[1]
#: A short simulated dataset and small particle counts: each run takes well under a second.
SMALL = ["dataset=sim", "dataset.n_steps=300", "output.plots=false"]
SWEEP = ["particles=10,30", "start=known,unknown", "seed=0,1,2", *SMALL]


def run_py(*args: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def sweep(sweep_dir: Path, *overrides: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return run_py("-m", "eval", "-m", *overrides, f"hydra.sweep.dir={sweep_dir}", cwd=cwd)


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 12-run sweep (2 particle counts x 2 starts x 3 seeds), basic launcher."""
    root = tmp_path_factory.mktemp("sweep")
    proc = sweep(root / "s", *SWEEP, cwd=root)
    assert proc.returncode == 0, proc.stderr
    assert "report: " in proc.stdout  # the callback wrote the report at the end
    (root / "stderr.txt").write_text(proc.stderr)
    return root / "s"


def run_dirs(sweep_dir: Path) -> list[Path]:
    return sorted(p for p in sweep_dir.iterdir() if p.is_dir() and (p / ".hydra").is_dir())


def test_one_stable_directory_per_combination(swept: Path) -> None:
    names = [p.name for p in run_dirs(swept)]
    assert len(names) == 12
    assert "dataset.n_steps=300,dataset=sim,particles=10,seed=0,start=known" in names
    assert all("output.plots" not in n for n in names)
    for d in run_dirs(swept):
        assert is_complete(d)
        m = load_metrics(d)
        assert f"particles={m['particles']}" in d.name and f"seed={m['seed']}" in d.name
        assert f"start={m['start']}" in d.name
        assert m["config"]["output"]["progress"] is False  # one bar per sweep, not per run


def test_report_files_and_table_values(swept: Path) -> None:
    for name in (RESULTS_CSV, REPORT_MD, REPORT_HTML):
        assert (swept / name).stat().st_size > 500
    csv = pd.read_csv(swept / RESULTS_CSV)
    assert len(csv) == 12
    assert {"path_rmse", "ate_rmse", "config.particles", "config.start.kind", "overrides"} <= set(
        csv.columns
    )
    md = (swept / REPORT_MD).read_text()
    # the table row for 10 particles, known start equals the mean/CI of the saved metrics
    vals = [
        load_metrics(d)["path_rmse"]
        for d in run_dirs(swept)
        if "particles=10," in d.name and d.name.endswith("start=known")
    ]
    assert len(vals) == 3
    ci = metric_interval("path_rmse", vals)
    row = next(ln for ln in md.splitlines() if ln.startswith("| 1 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:8] == ["pf", "multinomial", "max_weight", "seed / seed", "10", "known", "3"]
    assert cells[8] == f"{ci.mean:.3f} [{ci.lo:.3f}, {ci.hi:.3f}]"
    assert sum(1 for ln in md.splitlines() if ln.startswith("| ") and ln[2].isdigit()) == 4
    # a rerun command per row, over its seeds
    assert (
        "python -m eval -m particles=10 start=known 'seed=range(3)' dataset=sim "
        "dataset.n_steps=300 output.plots=False" in md
    )
    for fig in ("particles_vs_rmse", "median_trajectories", "running_rmse", "diagnostics_pf"):
        png = swept / "report_figures" / f"ds1_{fig}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
        assert f"report_figures/ds1_{fig}.png" in md
    html = (swept / REPORT_HTML).read_text()
    assert html.count('src="data:image/png;base64,') == 4
    assert "http://" not in html and "https://" not in html  # nothing to fetch
    assert "<table" in html and "Particles against path RMSE" in html


def test_report_cli_reads_saved_results_only(swept: Path, tmp_path: Path) -> None:
    before = {p: p.stat().st_mtime_ns for p in swept.rglob("metrics.json")}
    proc = run_py("-m", "eval.report", str(swept), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "report of 12 runs" in proc.stdout
    assert {p: p.stat().st_mtime_ns for p in swept.rglob("metrics.json")} == before


def test_report_bad_dir_exit_2_one_line(tmp_path: Path) -> None:
    proc = run_py("-m", "eval.report", str(tmp_path / "nope"), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"error: no such sweep directory: {tmp_path}/nope"]
    empty = tmp_path / "empty"
    (empty / "a" / ".hydra").mkdir(parents=True)
    (empty / "a" / ".hydra" / "overrides.yaml").write_text("- seed=1\n")
    proc = run_py("-m", "eval.report", str(empty), cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "no finished runs" in proc.stderr
    assert not (empty / REPORT_MD).exists()


def test_resume_runs_only_the_missing(tmp_path: Path) -> None:
    sd = tmp_path / "s"
    over = ["particles=10,20", "seed=0,1,2", *SMALL]
    proc = sweep(sd, *over, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    dirs = run_dirs(sd)
    assert len(dirs) == 6
    # simulate a sweep killed half-way: two runs lost their metrics.json (one keeps a stale
    # steps.csv, as a run killed between its files would)
    killed = [dirs[1], dirs[4]]
    for d in killed:
        (d / "metrics.json").unlink()
    (killed[1] / "belief.npz").unlink()
    kept = {d: (d / "metrics.json").stat().st_mtime_ns for d in dirs if d not in killed}
    col = collect_runs(sd)
    assert len(col.runs) == 4 and sorted(col.unfinished) == sorted(d.name for d in killed)
    proc = sweep(sd, *over, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    # the finished runs are dropped before launching: no job starts for them
    assert "sweep: 6 runs, 4 already finished, 2 launched, 0 failed" in proc.stdout
    assert "skipped: " not in proc.stdout
    ran = [ln for ln in proc.stdout.splitlines() if ln.strip().startswith("outputs: ")]
    assert len(ran) == 2
    assert sorted(Path(ln.split("outputs: ")[1]).name for ln in ran) == sorted(
        d.name for d in killed
    )
    assert {d: (d / "metrics.json").stat().st_mtime_ns for d in kept} == kept
    assert all(is_complete(d) for d in dirs)
    assert "report: " in proc.stdout and len(pd.read_csv(sd / RESULTS_CSV)) == 6


def test_resume_reruns_when_the_config_differs(tmp_path: Path) -> None:
    out = tmp_path / "r"
    common = [*SMALL, "seed=1", f"hydra.run.dir={out}"]
    first = run_py("-m", "eval", "particles=10", *common, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    again = run_py("-m", "eval", "particles=10", "output.plots=true", *common, cwd=tmp_path)
    assert again.returncode == 0 and again.stdout.startswith("skipped: ")
    other = run_py("-m", "eval", "particles=12", *common, cwd=tmp_path)
    assert other.returncode == 0 and "another config" in other.stderr
    assert load_metrics(out)["particles"] == 12
    forced = run_py("-m", "eval", "particles=12", "output.resume=false", *common, cwd=tmp_path)
    assert forced.returncode == 0 and "path RMSE" in forced.stdout


def test_resume_status_unit(tmp_path: Path) -> None:
    cfg = {"particles": 10, "seed": 0, "output": {"plots": True}}
    assert not resume_status(tmp_path, cfg).skip
    saved = {"complete": True, "path_rmse": 0.5, "config": {**cfg, "output": {"plots": False}}}
    (tmp_path / "metrics.json").write_text(json.dumps(saved))
    st = resume_status(tmp_path, cfg)
    assert st.skip and st.path_rmse == 0.5
    st = resume_status(tmp_path, {**cfg, "seed": 1}, invalidate_stale=True)
    assert not st.skip and st.note and not (tmp_path / "metrics.json").exists()
    (tmp_path / "metrics.json").write_text('{"complete": tru')  # a torn write
    assert not resume_status(tmp_path, cfg).skip


@pytest.mark.slow
def test_joblib_and_submitit_local_launchers(tmp_path: Path) -> None:
    for launcher in ("joblib", "submitit_local"):
        sd = tmp_path / launcher
        extra = ["hydra.launcher.n_jobs=2"] if launcher == "joblib" else []
        proc = sweep(
            sd, f"hydra/launcher={launcher}", *extra, "particles=10,20", *SMALL, cwd=tmp_path
        )
        assert proc.returncode == 0, proc.stderr
        dirs = run_dirs(sd)
        assert [d.name for d in dirs] == [
            "dataset.n_steps=300,dataset=sim,particles=10",
            "dataset.n_steps=300,dataset=sim,particles=20",
        ]
        assert [load_metrics(d)["particles"] for d in dirs] == [10, 20]
        assert "report: " in proc.stdout and len(pd.read_csv(sd / RESULTS_CSV)) == 2
        if launcher == "submitit_local":
            assert (sd / ".submitit").is_dir()  # it really went through submitit
    # resume through submitit too: decided before launching, so no job is submitted at all
    before = [(d / "metrics.json").stat().st_mtime_ns for d in dirs]
    logs = sorted((sd / ".submitit").rglob("*_log.out"))
    again = sweep(sd, "hydra/launcher=submitit_local", "particles=10,20", *SMALL, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert [(d / "metrics.json").stat().st_mtime_ns for d in dirs] == before
    assert sorted((sd / ".submitit").rglob("*_log.out")) == logs  # no new job
    assert "2 already finished, 0 launched" in again.stdout


def test_slurm_launcher_config_composes(tmp_path: Path) -> None:
    proc = run_py(
        "-m", "eval", "hydra/launcher=slurm", "hydra.launcher.partition=short", "--cfg", "hydra",
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    launcher = yaml.safe_load(proc.stdout)["hydra"]["launcher"]
    assert launcher["_target_"].endswith("submitit_launcher.SlurmLauncher")
    assert launcher["partition"] == "short" and launcher["cpus_per_task"] == 1
    assert launcher["timeout_min"] == 30 and launcher["array_parallelism"] == 64


def test_progress_only_on_a_terminal(tmp_path: Path, swept: Path) -> None:
    assert progress_enabled("auto", stream=open(os.devnull, "w")) is False  # noqa: SIM115
    assert progress_enabled(True) and not progress_enabled(False)
    # the sweep bar under a pseudo-terminal: the counts of finished runs appear
    master, slave = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "eval", "-m", "particles=10", "seed=0,1", *SMALL,
         f"hydra.sweep.dir={tmp_path / 's'}"],
        cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=slave,
    )  # fmt: skip
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            break
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    assert proc.wait(timeout=120) == 0
    err = b"".join(chunks).decode(errors="replace")
    assert "sweep:" in err and "2/2" in err
    # not a terminal (the fixture's sweep): no bar at all, neither the sweep's nor a run's
    quiet = (swept.parent / "stderr.txt").read_text()
    assert "sweep:" not in quiet and "run/s" not in quiet and "step/s" not in quiet


def test_sweep_progress_counts_finished_runs(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text("{}")
    bar = SweepProgress(tmp_path, total=3, interval_s=0.01, file=open(os.devnull, "w"))  # noqa: SIM115
    assert bar.count == 1  # a resumed sweep starts from what is already there
    for name in ("b", "c", "d"):  # more than the total: clamped
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text("{}")
    bar.close()
    assert bar.count == 3 and count_finished(tmp_path) == 4


def test_estimator_sweep_comparison_table(tmp_path: Path) -> None:
    sd = tmp_path / "s"
    proc = sweep(sd, "estimator=pf,ekf", "particles=10,20", "seed=0,1", *SMALL, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    md = (sd / REPORT_MD).read_text()
    rows = [ln for ln in md.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    # the EKF ignores particles: its 4 runs are one row of 2 seeds (2 repeats counted once)
    assert [r.split("|")[2].strip() for r in rows] == ["ekf", "pf", "pf"]
    ekf = [c.strip() for c in rows[0].strip("|").split("|")]
    assert ekf[2:6] == ["—", "—", "seed / seed", "—"] and ekf[7] == "2"
    assert ekf[8].endswith("(all 2 seeds equal)")  # deterministic: no fake interval
    assert "2 runs repeat another run's config and seed" in md
    # its rerun command leaves out the particle count it ignores
    assert "python -m eval -m estimator=ekf seed=0,1 dataset=sim dataset.n_steps=300" in md
