"""Faults: outputs are written atomically (metrics.json last), an interrupted run leaves no
metrics.json, and Ctrl-C on a run or a sweep stops promptly with exit code 130 and leaves the
finished runs intact."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest
from clitools import popen_cli

from datasets import atomic
from eval import results
from eval.runner import run

#: Seconds from SIGINT to exit that count as "promptly" (measured: 0.5-3 s on a loaded 2-core
#: machine; the filter checks for signals between numpy calls of a few milliseconds).
PROMPT_S = 10.0


def _cfg(**over: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "dataset": {"name": "sim", "seed": 0, "n_steps": 300},
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "resampler": {"name": "systematic"},
        "extractor": {"name": "max_weight"},
        "start": {"kind": "known", "pose_std": [0.01, 0.01, 0.01]},
        "likelihood": {"name": "gaussian"},
        "recovery": {"name": "respread"},
        "particles": 50,
        "seed": 0,
        "resample_threshold": None,
        "output": {"plots": False, "snapshot_every": 50, "progress": False},
    }
    cfg.update(over)
    return cfg


def test_atomic_write_never_leaves_a_partial_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "metrics.json"
    target.write_text("old, complete")

    def crash(src: str, dst: str) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        atomic.atomic_write_text(target, "new" * 10_000)
    assert target.read_text() == "old, complete"  # the old file or the new one, never half
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]  # no temporary left


@pytest.mark.parametrize("fail_on", ["steps.csv", "belief.npz"])
def test_interrupted_save_leaves_no_metrics_json(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fail_on: str
) -> None:
    real_bytes, real_text = results.atomic_write_bytes, results.atomic_write_text

    def maybe_crash(write: Any) -> Any:
        def inner(path: Path, data: Any, **kwargs: Any) -> None:
            if Path(path).name == fail_on:
                raise KeyboardInterrupt  # Ctrl-C in the middle of writing the outputs
            write(path, data, **kwargs)

        return inner

    monkeypatch.setattr(results, "atomic_write_bytes", maybe_crash(real_bytes))
    monkeypatch.setattr(results, "atomic_write_text", maybe_crash(real_text))
    with pytest.raises(KeyboardInterrupt):
        run(_cfg(), tmp_path)
    assert not (tmp_path / "metrics.json").exists()
    assert not results.is_complete(tmp_path)
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_complete_run_is_marked_complete(tmp_path: Path) -> None:
    run(_cfg(), tmp_path)
    assert results.is_complete(tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["complete"] is True and m["n_steps"] == 300
    (tmp_path / "metrics.json").write_text('{"complete": tr')  # a truncated file is not complete
    assert not results.is_complete(tmp_path)


def _wait_for(predicate: Any, proc: Any, timeout: float = 120.0) -> None:
    start = time.monotonic()
    while not predicate():
        if proc.poll() is not None:
            _, err = proc.communicate()
            pytest.fail(f"the run ended before the signal (rc {proc.returncode}): {err}")
        if time.monotonic() - start > timeout:
            proc.kill()
            pytest.fail("the run did not start in time")
        time.sleep(0.05)


def _interrupt(proc: Any) -> tuple[int, str, float]:
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    except Exception:
        proc.kill()
        raise
    return proc.returncode, err, time.monotonic() - t0


def test_ctrl_c_on_a_run_exits_130_promptly_without_metrics(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # 200000 particles x 2000 steps: about a minute of filtering, interrupted after 1 s of it.
    proc = popen_cli(
        "particles=200000",
        "dataset=sim",
        "dataset.n_steps=2000",
        "output.plots=false",
        "output.progress=false",
        f"hydra.run.dir={out}",
        cwd=tmp_path,
    )
    _wait_for(lambda: (out / ".hydra" / "config.yaml").exists(), proc)
    time.sleep(1.0)
    code, err, took = _interrupt(proc)
    assert code == 130, err
    assert err.strip() == "interrupted"
    assert took < PROMPT_S, took
    assert not (out / "metrics.json").exists() and not (out / "steps.csv").exists()


def test_ctrl_c_on_a_sweep_keeps_the_finished_runs(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    # The 100-particle job finishes in about a second; the 200000-particle one is interrupted.
    proc = popen_cli(
        "-m",
        "particles=100,200000",
        "estimator.compiled=false",  # the numpy path: job 1 lasts long enough to interrupt
        "dataset=sim",
        "dataset.n_steps=300",
        "output.plots=false",
        "output.progress=false",
        f"hydra.sweep.dir={sweep}",
        cwd=tmp_path,
    )

    def job(token: str) -> Path:
        # Job directories are named by their overrides (hydra.sweep.subdir), e.g.
        # "dataset.n_steps=300,dataset=sim,...,particles=100".
        found = [d for d in sweep.glob("*") if token in d.name.split(",")]
        return found[0] if found else sweep / "missing"

    _wait_for(
        lambda: (
            (job("particles=100") / "metrics.json").exists()
            and (job("particles=200000") / ".hydra").exists()
        ),
        proc,
    )
    time.sleep(1.0)
    done, cut = job("particles=100"), job("particles=200000")
    finished = (done / "metrics.json").read_bytes()
    code, err, took = _interrupt(proc)
    assert code == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert took < PROMPT_S, took
    assert results.is_complete(done)
    assert (done / "metrics.json").read_bytes() == finished  # untouched
    assert results.load_run(done).steps.shape[0] == 300
    assert not (cut / "metrics.json").exists()
    assert not results.is_complete(cut)


def test_sigterm_is_not_swallowed(tmp_path: Path) -> None:
    # SIGTERM (a batch scheduler's stop) is left to its default: the process ends at once and
    # still leaves no metrics.json behind.
    out = tmp_path / "run"
    proc = popen_cli(
        "particles=200000",
        "dataset=sim",
        "dataset.n_steps=2000",
        "output.plots=false",
        "output.progress=false",
        f"hydra.run.dir={out}",
        cwd=tmp_path,
    )
    _wait_for(lambda: (out / ".hydra" / "config.yaml").exists(), proc)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGTERM
    assert not (out / "metrics.json").exists()
    assert os.path.isdir(out)


_SWALLOW = """
import os, signal, sys
from eval import interrupt
interrupt.install()
with interrupt.armed():
    try:
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C inside a run is only recorded ...
    except BaseException:
        print("raised", flush=True)  # ... never raised (numba, bare excepts)
    print("still running", flush=True)
    try:
        interrupt.check()  # the runner's per-step check
    except KeyboardInterrupt:
        print("stopped by check", flush=True)
        sys.exit(130)
print("not stopped", flush=True)
"""

_UNARMED = """
import os, signal
from eval import interrupt
interrupt.install()
print("before", flush=True)
os.kill(os.getpid(), signal.SIGINT)  # outside a run: leave at once
print("after", flush=True)
"""


@pytest.mark.parametrize(
    ("code", "stdout", "stderr"),
    [(_SWALLOW, "still running\nstopped by check\n", ""), (_UNARMED, "before\n", "interrupted\n")],
    ids=["swallowed-inside-a-run", "outside-a-run"],
)
def test_interrupt_handler(tmp_path: Path, code: str, stdout: str, stderr: str) -> None:
    import subprocess
    import sys

    from clitools import cli_env

    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=cli_env(), capture_output=True, text=True
    )
    assert proc.returncode == 130
    assert proc.stdout == stdout and proc.stderr == stderr
