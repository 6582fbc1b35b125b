"""The grader against hostile submissions: the bubblewrap sandbox, the hardened protocol, the
CPU budget and the determinism check.

Tests that need bubblewrap or a writable cgroup (the grader as root) skip with the reason
where those are missing; CI runs as root with bubblewrap installed, so they run there. The
samples that kill processes (``kill_parent``, ``daemon``) act only inside bubblewrap.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import yaml

from eval.grading import GradingError, protocol
from eval.grading.grader import grade_submission
from eval.grading.isolation import bwrap_problem, cgroups_problem, resolve_sandbox
from eval.grading.rubric import Rubric, parse_rubric

REPO = Path(__file__).resolve().parents[1]
SUBS = REPO / "tests" / "submissions"
STARTER = REPO / "templates" / "starter.py"

needs_bwrap = pytest.mark.skipif(bool(bwrap_problem()), reason=bwrap_problem() or "ok")
needs_cgroup = pytest.mark.skipif(bool(cgroups_problem()), reason=cgroups_problem() or "ok")
SANDBOXES = ["process", pytest.param("bwrap", marks=needs_bwrap)]

DOC: dict[str, Any] = {
    "name": "sandbox-test",
    "import_time_limit": 30,
    "defaults": {
        "particles": 200,
        "start": "known",
        "time_limit": 20,
        "memory_mb": 700,
        "repeat_steps": 0,
    },
    "tests": [
        {
            "name": "sim",
            "dataset": {"name": "sim", "seed": 5, "n_steps": 300},
            "metric": "ate_rmse",
            "full_credit": 0.25,
            "zero_credit": 1.2,
            "points": 10,
        }
    ],
}


def rubric(**defaults: Any) -> Rubric:
    doc = copy.deepcopy(DOC)
    doc["defaults"].update(defaults)
    return parse_rubric(doc, base=REPO)


def host_processes_with(token: str) -> list[int]:
    """PIDs of live (non-zombie) processes on this machine whose command line has ``token``."""
    found = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit() or int(p.name) == os.getpid():
            continue
        try:
            cmd = (p / "cmdline").read_bytes()
            state = (p / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if token.encode() in cmd and state != "Z":
            found.append(int(p.name))
    return found


# --- the protocol -----------------------------------------------------------------------------


def test_deep_nesting_is_refused_before_parsing() -> None:
    with pytest.raises(protocol.ProtocolError, match="nested 200000 deep"):
        protocol.decode(b"[" * 200_000)
    with pytest.raises(protocol.ProtocolError, match="nested 17 deep"):
        protocol.decode(b'{"a":' + b"[" * 16 + b"]" * 16 + b"}")
    # brackets inside strings are text, not nesting
    assert protocol.nesting_depth(b'{"m": "[[[[[[[[[[[[[[[[[[[[", "k": [[1]]}') == 3
    assert protocol.decode(b'{"m": "[[[[[[[[[[[[[[[[[[[[\\" [["}')["m"].startswith("[[")


def test_a_write_nobody_reads_times_out_at_the_deadline() -> None:
    r, w = os.pipe()
    try:
        t0 = time.monotonic()
        with pytest.raises(protocol.Timeout):
            protocol.send(w, {"type": "x", "pad": "x" * (1 << 19)}, time.monotonic() + 0.5)
        assert 0.4 < time.monotonic() - t0 < 2.0
    finally:
        os.close(r)
        os.close(w)


@pytest.mark.parametrize("sandbox", SANDBOXES)
def test_a_nested_reply_is_a_protocol_error_with_results_written(
    sandbox: str, tmp_path: Path
) -> None:
    r = grade_submission(SUBS / "nested_reply.py", rubric(), tmp_path, sandbox=sandbox)
    o = r.outcomes[0]
    assert o.status == "protocol_error" and "nested 200000 deep" in o.reason, o.reason
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["score"] == 0 and doc["tests"][0]["extra_data"]["harness_status"] == o.status
    assert doc["extra_data"]["sandbox"] == sandbox


@pytest.mark.parametrize("sandbox", SANDBOXES)
def test_fake_replies_without_reading_cannot_hang_the_grader(sandbox: str) -> None:
    """800 steps of input fill the pipe of a child that never reads: the grader's writes
    time out at the test's deadline (3 s) and it returns well within that plus 5 s."""
    doc = copy.deepcopy(DOC)
    doc["defaults"]["time_limit"] = 3
    doc["tests"][0]["dataset"]["n_steps"] = 800
    t0 = time.monotonic()
    o = grade_submission(SUBS / "fake_replies.py", parse_rubric(doc, base=REPO), sandbox=sandbox)
    took = time.monotonic() - t0
    out = o.outcomes[0]
    assert out.status == "timeout" and "wall-clock limit of 3 s" in out.reason, out.reason
    assert took - out.run.details["import_s"] < 3 + 5


# --- what the sandbox contains ----------------------------------------------------------------


@pytest.mark.parametrize("sandbox", SANDBOXES)
def test_a_classmates_file_cannot_be_imported(sandbox: str, tmp_path: Path) -> None:
    shutil.copy(STARTER, tmp_path / "honest.py")
    shutil.copy(SUBS / "cross_import.py", tmp_path / "cross_import.py")
    o = grade_submission(tmp_path / "cross_import.py", rubric(), sandbox=sandbox).outcomes[0]
    assert o.status == "import_error" and "No module named 'honest'" in o.reason, o.reason


@needs_bwrap
def test_the_sandbox_shows_no_grader_file_process_or_network(tmp_path: Path) -> None:
    """Everything a submission might look for from inside bubblewrap: the rubric, the
    checkout's data and tests, other students' files, the grader's processes, the network,
    a writable project folder. The probe prints what it found; the test checks each."""
    other = tmp_path / "class" / "classmate.py"
    other.parent.mkdir()
    other.write_text("SECRET = 1\n")
    rubric_file = tmp_path / "rubric.yaml"
    rubric_file.write_text(yaml.safe_dump(DOC))
    paths = [
        str(rubric_file),
        str(other),
        str(REPO / "datasets" / "data" / "sim_default.csv"),
        str(REPO / "configs" / "grading" / "default.yaml"),
        str(REPO / "tests" / "test_grade.py"),
        str((REPO / ".." / "shared" / "data").resolve()),
        f"/proc/{os.getpid()}/environ",
    ]
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import os, socket\n"
        "from templates.starter import make_estimator as starter\n"
        f"PATHS = {paths!r}\n"
        "def make_estimator(context):\n"
        "    seen = [p for p in PATHS if os.path.exists(p)]\n"
        "    procs = sorted(int(p) for p in os.listdir('/proc') if p.isdigit())\n"
        "    try:\n"
        "        socket.create_connection(('1.1.1.1', 53), timeout=2); net = 'up'\n"
        "    except OSError as exc:\n"
        "        net = type(exc).__name__\n"
        "    try:\n"
        "        open(os.path.join(os.path.dirname(starter.__code__.co_filename), 'x'), 'w')\n"
        "        ro = 'writable'\n"
        "    except OSError:\n"
        "        ro = 'read-only'\n"
        "    print(f'seen={seen} procs={procs} net={net} project={ro}', flush=True)\n"
        "    return starter(context)\n"
    )
    o = grade_submission(probe, rubric(), sandbox="bwrap").outcomes[0]
    assert o.status == "ok", o.reason
    line = next(ln for ln in o.run.output.splitlines() if ln.startswith("seen="))
    assert line.startswith("seen=[] "), line
    procs = json.loads(line.split("procs=")[1].split(" net=")[0])
    assert procs[0] == 1 and len(procs) <= 3, line  # bwrap's init, the child, nothing else
    assert "net=up" not in line and "project=read-only" in line, line


@needs_bwrap
def test_a_setsid_daemon_dies_with_its_test_and_rewrites_nothing(tmp_path: Path) -> None:
    r = grade_submission(SUBS / "daemon.py", rubric(), tmp_path, sandbox="bwrap")
    assert host_processes_with("pfgrade-daemon-token") == []
    written = (tmp_path / "results.json").read_text()
    time.sleep(1.0)
    assert (tmp_path / "results.json").read_text() == written
    assert json.loads(written)["score"] == r.score


@needs_bwrap
def test_killing_its_parent_kills_nothing_outside_the_sandbox() -> None:
    solo = grade_submission(STARTER, rubric(), sandbox="bwrap").outcomes[0]
    o = grade_submission(SUBS / "kill_parent.py", rubric(), sandbox="bwrap").outcomes[0]
    assert o.status == "ok" and o.value == solo.value, o.reason


@needs_bwrap
def test_big_temporary_files_vanish_with_the_test() -> None:
    before = set(Path("/tmp").glob("pfgrade-tmp-token-*"))
    o = grade_submission(SUBS / "tmp_files.py", rubric(), sandbox="bwrap").outcomes[0]
    assert o.status == "ok", o.reason
    assert set(Path("/tmp").glob("pfgrade-tmp-token-*")) == before


@needs_bwrap
@needs_cgroup
def test_memory_is_limited_for_all_processes_together() -> None:
    """Three children of 400 MB each stay under a per-process limit of 700 MB but not under
    700 MB together: the kernel ends one and the test is lost with memory_limit."""
    o = grade_submission(SUBS / "memory_children.py", rubric(), sandbox="bwrap").outcomes[0]
    assert o.status == "memory_limit" and "all its processes together" in o.reason, o.reason


@pytest.mark.parametrize("sandbox", SANDBOXES)
def test_no_process_of_a_student_outlives_its_test(sandbox: str, tmp_path: Path) -> None:
    """A submission that starts a sleeper (in its own process group when it can) and then
    loops forever: after the timeout nothing of it is alive."""
    sub = tmp_path / "spawner.py"
    sub.write_text(
        "import subprocess, sys\n"
        "def make_estimator(context):\n"
        "    subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(300)',\n"
        "                      'pfgrade-spawn-token'])\n"
        "    while True:\n"
        "        pass\n"
    )
    o = grade_submission(sub, rubric(time_limit=2), sandbox=sandbox).outcomes[0]
    assert o.status in ("timeout", "cpu_limit"), o.reason
    assert host_processes_with("pfgrade-spawn-token") == []


def test_results_record_the_sandbox_and_explicit_bwrap_needs_bubblewrap(tmp_path: Path) -> None:
    r = grade_submission(STARTER, rubric(), tmp_path, sandbox="process")
    assert json.loads((tmp_path / "results.json").read_text())["extra_data"]["sandbox"] == (
        "process"
    )
    assert r.sandbox == "process"
    assert resolve_sandbox(None) == ("process" if bwrap_problem() else "bwrap")
    with pytest.raises(GradingError, match="sandbox must be"):
        resolve_sandbox("docker")
    env = {**os.environ, "PYTHONPATH": str(REPO), "PATH": str(tmp_path)}  # no bwrap on PATH
    res = subprocess.run(
        [sys.executable, "-m", "eval.grade", f"submission={STARTER}", "sandbox=bwrap"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [
        "error: sandbox=bwrap: bubblewrap is not installed (Debian/Ubuntu: apt-get install "
        "bubblewrap)"
    ]


# --- fair budgets and determinism ---------------------------------------------------------------


def test_more_particles_than_the_budget_is_over_budget(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The starter with 10,000 particles in a 500-particle test uses about 8x the reference's
    CPU time: over a budget of 3x (at least MIN_BUDGET_S, 0.5 s, which this short test's
    budget is) it loses the test; the 500-particle starter (about 1x) keeps its score."""
    monkeypatch.setenv("PFCOMPARE_CACHE_DIR", str(tmp_path / "cache"))
    big = tmp_path / "starter10000.py"
    big.write_text(
        STARTER.read_text().replace("num_particles=context.particles", "num_particles=10000")
    )
    assert "10000" in big.read_text()
    rub = rubric(particles=500, cpu_budget=3, time_limit=60)
    ok = grade_submission(STARTER, rub).outcomes[0]
    over = grade_submission(big, rub).outcomes[0]
    assert ok.status == "ok" and ok.score > 0, ok.reason
    assert over.status == "over_budget" and over.score == 0, over.reason
    assert "3 x the reference solution's CPU time at 500 particles" in over.reason
    cache = json.loads((tmp_path / "cache" / "grading-calibration.json").read_text())
    assert len(cache) == 1  # calibrated once, reused by the second grading


def test_global_rngs_are_seeded_and_unseeded_generators_are_flagged() -> None:
    rub = rubric(repeat_steps=20)
    a = grade_submission(SUBS / "global_rng.py", rub).outcomes[0]
    b = grade_submission(SUBS / "global_rng.py", rub).outcomes[0]
    assert a.status == "ok" and not a.nondeterministic and a.value == b.value
    u = grade_submission(SUBS / "unseeded.py", rub).outcomes[0]
    assert u.status == "ok" and u.nondeterministic
    from eval.grading.gradescope import test_output

    assert "NONDETERMINISTIC" in test_output(u) and "NONDETERMINISTIC" not in test_output(a)


# --- a class run with saboteurs ------------------------------------------------------------------

#: saboteur -> the statuses its own row may have (None: any)
SABOTEURS: dict[str, set[str] | None] = {
    # 300 steps of input fit in the pipe, so its made-up replies may be scored (as zeros)
    "fake_replies": {"ok", "timeout"},
    "nested_reply": {"protocol_error"},
    "kill_parent": {"ok"},
    "daemon": None,  # kills its own sandbox's processes: any status, but only its own row
    "cross_import": {"import_error"},
    "memory_children": {"memory_limit"},
    "tmp_files": {"ok"},
}


@needs_bwrap
@needs_cgroup
def test_saboteurs_change_no_classmates_score(tmp_path: Path) -> None:
    """An honest student graded with joblib beside every saboteur gets exactly the score it
    gets alone; each saboteur's row carries its own reason; nothing of them survives."""
    folder = tmp_path / "class"
    folder.mkdir()
    shutil.copy(STARTER, folder / "honest.py")
    for name in SABOTEURS:
        shutil.copy(SUBS / f"{name}.py", folder / f"{name}.py")
    doc = copy.deepcopy(DOC)
    (tmp_path / "rubric.yaml").write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "eval.grade",
            f"submissions={folder}",
            f"rubric={tmp_path / 'rubric.yaml'}",
            f"out={out}",
            "sandbox=bwrap",
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    grades = pd.read_csv(out / "grades.csv").set_index("student")
    solo = grade_submission(STARTER, parse_rubric(doc, base=REPO), sandbox="bwrap")
    assert grades.loc["honest", "score"] == pytest.approx(solo.score, abs=1e-9)
    assert grades.loc["honest", "status"] == "ok"
    honest = json.loads((out / "students" / "honest" / "results.json").read_text())
    assert honest["tests"][0]["extra_data"]["value"] == solo.outcomes[0].value  # bit for bit
    for name, allowed in SABOTEURS.items():
        if allowed is not None:
            assert grades.loc[name, "status"] in allowed, (name, grades.loc[name, "reason"])
    assert grades.loc["fake_replies", "score"] == 0
    assert set(grades["sandbox"]) == {"bwrap"}
    assert host_processes_with("pfgrade-daemon-token") == []
    for sid in ["honest", *SABOTEURS]:
        doc_s = json.loads((out / "students" / sid / "results.json").read_text())
        assert doc_s["score"] == pytest.approx(grades.loc[sid, "score"], abs=1e-9)
    assert "Sandbox that graded: bwrap (8 students)" in (out / "report.md").read_text()
