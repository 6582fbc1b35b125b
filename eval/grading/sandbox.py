"""Run one submission on one episode in a child process with limits; the parent keeps the truth.

Recommended import: ``from eval.grading.sandbox import Limits, run_in_child``.

:func:`run_in_child` copies the submission (a file, or a package folder) into a fresh temporary
folder and starts ``python -m eval.grading.child`` on that copy, either inside bubblewrap
(``Limits.sandbox == "bwrap"``: namespaces, a file system that holds only the interpreter, the
project's code and the copy; see :mod:`eval.grading.isolation`) or as a plain subprocess
(``"process"``), in a fresh session, with a minimal environment (no variable of the grading
process leaks, single-threaded BLAS, ``PYTHONHASHSEED=0``). Where the grader may create cgroups,
the child and everything it starts share one cgroup that caps their memory and task count
together and lets the parent kill all of them. The child sets its own
``RLIMIT_AS`` (memory), ``RLIMIT_CPU`` (CPU time), ``RLIMIT_FSIZE`` (file size) and
``RLIMIT_CORE`` before it imports the submission. The parent sends the episode one step at a
time and enforces the wall-clock limit both while it writes (non-blocking, so a child that
never reads cannot stall it) and while it waits for each reply; the submission's stdout
and stderr are drained by a thread into a bounded buffer (the first ``output_bytes`` are kept,
the rest counted and dropped), so printing megabytes can neither block the child nor fill the
parent's memory. Whatever happens, every process of the test (with bubblewrap: the whole PID
namespace; with a cgroup: every member) has ended before :func:`run_in_child` returns.

The result is a :class:`ChildRun`: the ``(T, 3)`` poses the submission reported (NaN after a
failure), its covariances, a ``status`` code and a one-line ``reason``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from datasets.types import Episode
from estimators.base import FloatArray, Prior
from estimators.run import clean_rows
from eval.grading import isolation, protocol
from eval.grading.context import SubmissionContext

REPO_ROOT = Path(__file__).resolve().parents[2]

#: Status codes of a test run (``ok`` is the only one that earns metric-based credit).
STATUSES = (
    "ok",
    "import_error",
    "interface_error",
    "exception",
    "invalid_output",
    "timeout",
    "cpu_limit",
    "memory_limit",
    "exit",
    "crash",
    "protocol_error",
    "over_budget",
)
#: Largest submission (a file or a package folder) the grader copies into a test's sandbox.
MAX_SUBMISSION_BYTES = 50 * 1024 * 1024


@dataclass(frozen=True, kw_only=True)
class Limits:
    """Resource limits of one test run.

    ``time_limit``: wall-clock seconds for ``make_estimator``, ``reset`` and every step;
    ``cpu_limit``: CPU seconds for the same (default: ``time_limit``); ``import_time_limit``:
    wall-clock (and CPU) seconds for starting Python and importing the submission;
    ``memory_mb``: address-space limit of the child; ``output_bytes``: how much of the
    submission's printed output is kept; ``fsize_mb``: largest file the child may write.
    """

    time_limit: float = 60.0
    cpu_limit: float | None = None
    import_time_limit: float = 30.0
    memory_mb: int = 2048
    output_bytes: int = 16_384
    fsize_mb: int = 64
    #: Run the child as this user (the grader must be root; ``sandbox="process"`` only):
    #: it can then neither signal nor read the grading processes. None: the grader's.
    user: str | None = None
    #: ``"bwrap"`` (bubblewrap namespaces) or ``"process"`` (a plain subprocess).
    sandbox: str = "process"
    #: Size of the private tmpfs (``/tmp``, the child's home) inside bubblewrap, MB.
    tmp_mb: int = 256
    #: Most tasks (processes and threads) of the test together (needs a cgroup).
    max_tasks: int = 128

    @property
    def cpu(self) -> float:
        return float(self.cpu_limit if self.cpu_limit is not None else self.time_limit)


@dataclass(kw_only=True)
class ChildRun:
    """What one run of a submission produced (only numbers the parent validated)."""

    poses: FloatArray  #: (T, 3) reported x, y, yaw; NaN rows after a failure
    covs: FloatArray  #: (T, 2, 2) reported position covariance; NaN where none
    status: str
    reason: str
    steps_done: int
    wall_s: float
    output: str = ""  #: the submission's printed output (truncated)
    output_total_bytes: int = 0
    traceback: str = ""
    details: dict[str, Any] = field(default_factory=dict)
    #: CPU seconds of the test's processes after the import (``make_estimator``, ``reset``
    #: and the steps) as the parent measured them (see :func:`_cpu_now`); None where it
    #: could not
    cpu_s: float | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class _Drain(threading.Thread):
    """Reads a pipe to EOF, keeping the first ``keep`` bytes and counting the rest."""

    def __init__(self, fd: int, keep: int) -> None:
        super().__init__(daemon=True)
        self.fd = fd
        self.keep = keep
        self.buf = bytearray()
        self.total = 0

    def run(self) -> None:
        try:
            while True:
                chunk = os.read(self.fd, 1 << 16)
                if not chunk:
                    break
                self.total += len(chunk)
                room = self.keep - len(self.buf)
                if room > 0:
                    self.buf += chunk[:room]
        except OSError:
            pass
        finally:
            os.close(self.fd)

    def text(self) -> str:
        out = self.buf.decode("utf-8", errors="replace")
        if self.total > len(self.buf):
            out += (
                f"\n[... output truncated: the submission printed {self.total:,} bytes; "
                f"the first {len(self.buf):,} are kept]"
            )
        return out


def child_env(workdir: Path) -> dict[str, str]:
    """The child's whole environment: nothing of the grading process's variables leaks."""
    return {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "PYTHONPATH": str(REPO_ROOT),
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "PYTHONUNBUFFERED": "1",
        "HOME": str(workdir),
        "TMPDIR": str(workdir),
        "LANG": "C.UTF-8",
        "MPLBACKEND": "Agg",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
        "NUMBA_CACHE_DIR": str(workdir / ".numba"),
    }


def prior_message(prior: Prior) -> dict[str, Any]:
    return {
        "kind": prior.kind,
        "pose": prior.pose.tolist(),
        "pose_std": list(prior.pose_std),
        "box": None if prior.box is None else [float(v) for v in prior.box],
        "yaw_std": float(prior.yaw_std),
    }


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def _from_error(msg: dict[str, Any], limits: Limits, n: int) -> tuple[str, str]:
    kind = str(msg.get("kind", ""))
    stage = str(msg.get("stage", ""))
    step = msg.get("step")
    message = str(msg.get("message", ""))[:400]
    where = f"at step {step} (of {n})" if isinstance(step, int) else f"in {stage}()"
    if stage == "import" and kind == "import":
        if message.startswith("SystemExit") or "sys.exit" in message:
            return "import_error", "the submission called sys.exit while being imported"
        return "import_error", f"could not import the submission: {message}"
    if kind == "interface":
        return "interface_error", message
    if kind == "harness":
        return "crash", f"the harness could not start the submission: {message}"
    if kind == "memory":
        return (
            "memory_limit",
            f"exceeded the memory limit of {limits.memory_mb} MB {where} ({message})",
        )
    if kind == "exit":
        return "exit", f"the submission {message} {where}"
    if kind == "invalid_output":
        return "invalid_output", f"invalid output {where}: {message}"
    return "exception", f"raised {message} {where}"


def _validate_step(
    reply: dict[str, Any], k: int, pose_indices: list[int]
) -> tuple[FloatArray, FloatArray | None, str]:
    """The pose (3,) and optional position covariance of a step reply, or an error text."""
    if reply.get("type") != "step" or reply.get("k") != k:
        return np.full(3, np.nan), None, "the child sent an unexpected message"
    try:
        mean = np.asarray(reply.get("mean"), dtype=np.float64)
    except (TypeError, ValueError):
        return np.full(3, np.nan), None, "StepOutput.mean is not a numeric array"
    if mean.ndim != 1 or mean.size <= max(pose_indices):
        return (
            np.full(3, np.nan),
            None,
            f"StepOutput.mean has shape {mean.shape}; expected a 1-D state with x, y, yaw at "
            f"indices {pose_indices}",
        )
    pose = mean[pose_indices]
    if not np.all(np.isfinite(pose)):
        return pose, None, f"non-finite estimate {np.array2string(pose, precision=3)}"
    cov = None
    raw = reply.get("cov")
    if raw is not None:
        try:
            c = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            c = np.empty(0)
        if c.shape == (mean.size, mean.size):
            ix, iy = pose_indices[0], pose_indices[1]
            cov = c[np.ix_([ix, iy], [ix, iy])]
    return pose, cov, ""


def copy_submission(submission: Path, dest: Path) -> Path:
    """Copy a submission file (alone) or package folder into ``dest``; returns the copy's
    path. Symbolic links are copied as links (inside bubblewrap their targets do not exist)."""
    dest.mkdir(parents=True, exist_ok=True)
    if submission.is_dir():
        total = sum(p.stat().st_size for p in submission.rglob("*") if p.is_file())
        if total > MAX_SUBMISSION_BYTES:
            raise ValueError(f"the submission folder holds {total:,} bytes (more than 50 MB)")
        target = dest / submission.name
        shutil.copytree(
            submission, target, symlinks=True, ignore=shutil.ignore_patterns("__pycache__")
        )
    else:
        if submission.stat().st_size > MAX_SUBMISSION_BYTES:
            raise ValueError("the submission file is larger than 50 MB")
        target = dest / submission.name
        shutil.copy2(submission, target)
    for p in [dest, *dest.rglob("*")]:
        if not p.is_symlink():
            p.chmod(0o755 if p.is_dir() else 0o644)
    return target


def run_in_child(
    submission: Path,
    episode: Episode,
    context: SubmissionContext,
    prior: Prior,
    seed: int,
    limits: Limits,
    *,
    max_steps: int | None = None,
) -> ChildRun:
    """Run ``submission`` over ``episode`` in a limited child process; never raises for
    anything the submission does. ``max_steps``: stop after that many steps (a shorter
    repeat run; the context still says the episode's length)."""
    n = episode.n_steps
    n_run = n if max_steps is None else max(0, min(n, int(max_steps)))
    poses = np.full((n, 3), np.nan)
    covs = np.full((n, 2, 2), np.nan)
    workdir = Path(tempfile.mkdtemp(prefix="pfgrade-"))
    os.chmod(workdir, 0o755)
    rundir = workdir / "run"
    rundir.mkdir()
    t0 = time.monotonic()
    details: dict[str, Any] = {"sandbox": limits.sandbox}
    try:
        copy = copy_submission(submission, workdir / "submission")
    except (OSError, ValueError) as exc:
        _rmtree(workdir)
        return ChildRun(
            poses=poses,
            covs=covs,
            status="import_error",
            reason=f"could not copy the submission: {exc}",
            steps_done=0,
            wall_s=time.monotonic() - t0,
            details=details,
        )
    to_child_r, to_child_w = os.pipe()
    from_child_r, from_child_w = os.pipe()
    out_r, out_w = os.pipe()
    cpu_import = limits.import_time_limit
    bwrap = limits.sandbox == "bwrap"
    inner = [
        sys.executable,
        "-B",
        "-s",
        "-m",
        "eval.grading.child",
        "--in-fd",
        str(to_child_r),
        "--out-fd",
        str(from_child_w),
        "--memory-mb",
        str(int(limits.memory_mb)),
        "--cpu-import",
        str(cpu_import),
        "--cpu-hard",
        str(cpu_import + limits.cpu + 2.0),
        "--fsize-mb",
        str(int(limits.fsize_mb)),
    ]
    if limits.user and not bwrap:
        import pwd

        pw = pwd.getpwnam(limits.user)
        for p in (workdir, rundir):
            os.chown(p, pw.pw_uid, pw.pw_gid)
        inner += ["--user", f"{pw.pw_uid}:{pw.pw_gid}"]
    cgroup = isolation.Cgroup.create(limits.memory_mb, limits.max_tasks)
    details["limits"] = (
        cgroup.describe()
        if cgroup is not None
        else "per process only (RLIMIT_AS, RLIMIT_CPU); no cgroup for the whole test"
    )
    if bwrap:
        sub_path = f"{isolation.SUBMISSION_MOUNT}/{copy.name}"
        env = isolation.sandbox_env()
        cmd = isolation.bwrap_argv(inner, submission_dir=copy.parent, env=env, tmp_mb=limits.tmp_mb)
        popen_env: dict[str, str] = {"PATH": "/usr/bin:/bin"}
    else:
        sub_path = str(copy)
        cmd = inner
        popen_env = child_env(rundir)
    cmd = [*isolation.join_cgroup_prefix(cgroup), *cmd]
    status, reason, tb = "ok", "", ""
    steps_done = 0
    cpu_s: float | None = None
    cpu_at_import: float | None = None
    try:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=out_w,
            stderr=out_w,
            pass_fds=(to_child_r, from_child_w),
            cwd=rundir,
            env=popen_env,
            start_new_session=True,
            close_fds=True,
        )
    except OSError as exc:
        for fd in (to_child_r, from_child_w, out_w, to_child_w, from_child_r, out_r):
            os.close(fd)
        if cgroup is not None:
            cgroup.remove()
        _rmtree(workdir)
        return ChildRun(
            poses=poses,
            covs=covs,
            status="crash",
            reason=f"the harness could not start the child: {exc}",
            steps_done=0,
            wall_s=time.monotonic() - t0,
            details=details,
        )
    finally:
        for fd in (to_child_r, from_child_w, out_w):
            with contextlib.suppress(OSError):
                os.close(fd)
    os.set_blocking(to_child_w, False)
    drain = _Drain(out_r, limits.output_bytes)
    drain.start()
    phase = "import"
    k = -1
    deadline = t0 + limits.import_time_limit
    try:
        protocol.send(
            to_child_w,
            {
                "type": "init",
                "submission": sub_path,
                "context": context.to_message(),
                "prior": prior_message(prior),
                "seed": int(seed),
                "cpu_limit": limits.cpu,
            },
            deadline,
        )
        msg = protocol.recv(from_child_r, deadline)
        if msg.get("type") == "error":
            status, reason = _from_error(msg, limits, n)
            tb = str(msg.get("traceback", ""))
        elif msg.get("type") != "imported":
            status, reason = "protocol_error", "the child sent an unexpected message"
        else:
            phase = "make_estimator"
            cpu_at_import = _cpu_now(proc, cgroup, bwrap)
            t_test = time.monotonic()
            details["import_s"] = t_test - t0
            deadline = t_test + limits.time_limit
            msg = protocol.recv(from_child_r, deadline)
            if msg.get("type") == "error":
                status, reason = _from_error(msg, limits, n)
                tb = str(msg.get("traceback", ""))
            elif msg.get("type") != "ready":
                status, reason = "protocol_error", "the child sent an unexpected message"
            else:
                pose_indices = msg.get("pose_indices")
                if (
                    not isinstance(pose_indices, list)
                    or len(pose_indices) != 3
                    or not all(isinstance(i, int) and 0 <= i < 64 for i in pose_indices)
                ):
                    status = "invalid_output"
                    reason = f"state_space.pose_indices must be three indices, got {pose_indices!r}"
                else:
                    phase = "step"
                    r = _row_width(episode)
                    for k in range(n_run):
                        rows = clean_rows(episode.measurements[k])
                        protocol.send(
                            to_child_w,
                            {
                                "type": "step",
                                "k": k,
                                "dt": float(episode.dt[k]),
                                "control": np.asarray(episode.controls[k]).tolist(),
                                "rows": rows.reshape(-1).tolist(),
                                "r": r,
                            },
                            deadline,
                        )
                        reply = protocol.recv(from_child_r, deadline)
                        if reply.get("type") == "error":
                            status, reason = _from_error(reply, limits, n)
                            tb = str(reply.get("traceback", ""))
                            break
                        pose, cov, err = _validate_step(reply, k, pose_indices)
                        if err:
                            status, reason = "invalid_output", f"invalid output at step {k}: {err}"
                            break
                        poses[k] = pose
                        if cov is not None:
                            covs[k] = cov
                        steps_done = k + 1
                    if status == "ok":
                        cpu_s = _cpu_now(proc, cgroup, bwrap)
                        protocol.send(to_child_w, {"type": "end"}, time.monotonic() + 5.0)
    except protocol.Timeout:
        if phase == "import":
            status = "timeout"
            reason = f"importing the submission took longer than {limits.import_time_limit:g} s"
        else:
            where = f"at step {k} (of {n})" if phase == "step" else f"in {phase}()"
            status = "timeout"
            reason = f"exceeded the wall-clock limit of {limits.time_limit:g} s {where}"
    except protocol.Closed:
        status, reason = _closed_reason(proc, phase, k, n, limits)
    except protocol.ProtocolError as exc:
        status, reason = "protocol_error", f"the child broke the protocol: {exc}"
    except (BrokenPipeError, ConnectionError):
        status, reason = _closed_reason(proc, phase, k, n, limits)
    finally:
        if status == "ok":
            _wait(proc, 5.0)
        cpu_end = _cpu_now(proc, cgroup, bwrap)
        _finish(proc, cgroup, bwrap)
        if cpu_s is None:
            cpu_s = cpu_end
        if cpu_s is not None and cpu_at_import is not None:
            details["cpu_import_s"] = cpu_at_import
            cpu_s = max(0.0, cpu_s - cpu_at_import)
        else:
            cpu_s = None
        if cgroup is not None:
            oom = cgroup.oom_kills()
            if oom and status != "import_error":
                status = "memory_limit"
                reason = (
                    f"exceeded the memory limit of {limits.memory_mb} MB for all its processes "
                    f"together (the kernel ended {oom} of them)"
                )
            cgroup.remove()
        for fd in (to_child_w, from_child_r):
            os.close(fd)
        drain.join(timeout=5)
        _rmtree(workdir)
    if status != "ok":
        poses[steps_done:] = np.nan
    return ChildRun(
        poses=poses,
        covs=covs,
        status=status,
        reason=reason,
        steps_done=steps_done,
        wall_s=time.monotonic() - t0,
        output=drain.text(),
        output_total_bytes=drain.total,
        traceback=tb,
        details=details,
        cpu_s=cpu_s,
    )


def _cpu_now(
    proc: subprocess.Popen[bytes], cgroup: isolation.Cgroup | None, bwrap: bool
) -> float | None:
    """CPU seconds the test's processes used so far, as the parent measures them: the
    cgroup's accounting (every process) where there is one, else the child's Python process
    (``/proc/PID/stat``, with the children it waited for)."""
    if cgroup is not None:
        cpu = cgroup.cpu_seconds()
        if cpu is not None:
            return cpu
    pid = isolation.main_process(proc, bwrap)
    return None if pid is None else isolation.process_cpu(pid)


def _finish(proc: subprocess.Popen[bytes], cgroup: isolation.Cgroup | None, bwrap: bool) -> None:
    """End every process of the test and reap the child."""
    if bwrap:
        isolation.end_sandbox(proc)
    else:
        _kill_group(proc)
    _wait(proc, 10.0)
    if cgroup is not None:
        cgroup.kill_all()


def _wait(proc: subprocess.Popen[bytes], timeout: float) -> int | None:
    """``proc.wait`` with a timeout; None when the child is still running."""
    if proc.returncode is not None:
        return proc.returncode
    end = time.monotonic() + timeout
    pause = 0.0005
    while True:
        try:
            pid, wstatus = os.waitpid(proc.pid, os.WNOHANG)
        except ChildProcessError:
            proc.returncode = proc.returncode if proc.returncode is not None else -1
            return proc.returncode
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(wstatus)
            return proc.returncode
        if time.monotonic() > end:
            return None
        time.sleep(pause)
        pause = min(pause * 2, 0.02)


def _row_width(episode: Episode) -> int:
    for m in episode.measurements:
        a = np.asarray(m)
        if a.ndim == 2:
            return int(a.shape[1])
    return 2


def _closed_reason(
    proc: subprocess.Popen[bytes], phase: str, k: int, n: int, limits: Limits
) -> tuple[str, str]:
    code = _wait(proc, 5.0)
    if code is not None and code > 128 and limits.sandbox == "bwrap":
        code = -(code - 128)  # bubblewrap exits 128 + N when its command died of signal N
    where = f"at step {k} (of {n})" if phase == "step" else f"in {phase}"
    if code is not None and code < 0:
        sig = -code
        if sig == signal.SIGXCPU:
            budget = limits.import_time_limit if phase == "import" else limits.cpu
            return "cpu_limit", f"exceeded the CPU-time limit of {budget:g} s {where} (SIGXCPU)"
        if sig == signal.SIGKILL:
            return (
                "crash",
                f"was killed (SIGKILL) {where}: the CPU-time hard limit or the system's "
                "out-of-memory killer",
            )
        return "crash", f"crashed with {_signal_name(code)} {where}"
    if code is None:
        return "crash", f"stopped answering {where}"
    return "exit", f"the process exited with code {code} {where} without a result (os._exit?)"


def _rmtree(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True)
