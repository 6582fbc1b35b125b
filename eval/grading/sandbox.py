"""Run one submission on one episode in a child process with limits; the parent keeps the truth.

Recommended import: ``from eval.grading.sandbox import Limits, run_in_child``.

:func:`run_in_child` starts ``python -m eval.grading.child`` in a fresh session (its own process
group), in an empty temporary working directory, with a minimal environment (no variable of the
grading process leaks, single-threaded BLAS, ``PYTHONHASHSEED=0``). The child sets its own
``RLIMIT_AS`` (memory), ``RLIMIT_CPU`` (CPU time), ``RLIMIT_FSIZE`` (file size) and
``RLIMIT_CORE`` before it imports the submission. The parent sends the episode one step at a
time and enforces the wall-clock limit while it waits for each reply; the submission's stdout
and stderr are drained by a thread into a bounded buffer (the first ``output_bytes`` are kept,
the rest counted and dropped), so printing megabytes can neither block the child nor fill the
parent's memory. Whatever happens, the child's whole process group is killed before returning.

The result is a :class:`ChildRun`: the ``(T, 3)`` poses the submission reported (NaN after a
failure), its covariances, a ``status`` code and a one-line ``reason``.
"""

from __future__ import annotations

import contextlib
import os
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
from eval.grading import protocol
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
)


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
    #: Run the child as this user (the grader must be root): it can then neither signal nor
    #: read the grading processes, nor read files that user cannot read. None: the grader's.
    user: str | None = None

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
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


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


def run_in_child(
    submission: Path,
    episode: Episode,
    context: SubmissionContext,
    prior: Prior,
    seed: int,
    limits: Limits,
) -> ChildRun:
    """Run ``submission`` over ``episode`` in a limited child process; never raises for
    anything the submission does."""
    n = episode.n_steps
    poses = np.full((n, 3), np.nan)
    covs = np.full((n, 2, 2), np.nan)
    to_child_r, to_child_w = os.pipe()
    from_child_r, from_child_w = os.pipe()
    out_r, out_w = os.pipe()
    workdir = Path(tempfile.mkdtemp(prefix="pfgrade-"))
    cpu_import = limits.import_time_limit
    cmd = [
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
    if limits.user:
        import pwd

        pw = pwd.getpwnam(limits.user)
        os.chown(workdir, pw.pw_uid, pw.pw_gid)
        cmd += ["--user", f"{pw.pw_uid}:{pw.pw_gid}"]
    t0 = time.monotonic()
    status, reason, tb = "ok", "", ""
    steps_done = 0
    details: dict[str, Any] = {}
    try:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=out_w,
            stderr=out_w,
            pass_fds=(to_child_r, from_child_w),
            cwd=workdir,
            env=child_env(workdir),
            start_new_session=True,
            close_fds=True,
        )
    finally:
        for fd in (to_child_r, from_child_w, out_w):
            os.close(fd)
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
                "submission": str(submission.resolve()),
                "context": context.to_message(),
                "prior": prior_message(prior),
                "seed": int(seed),
                "cpu_limit": limits.cpu,
            },
        )
        msg = protocol.recv(from_child_r, deadline)
        if msg.get("type") == "error":
            status, reason = _from_error(msg, limits, n)
            tb = str(msg.get("traceback", ""))
        else:
            phase = "make_estimator"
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
                    for k in range(n):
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
                        protocol.send(to_child_w, {"type": "end"})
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
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=5)
        _kill_group(proc)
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
    )


def _row_width(episode: Episode) -> int:
    for m in episode.measurements:
        a = np.asarray(m)
        if a.ndim == 2:
            return int(a.shape[1])
    return 2


def _closed_reason(
    proc: subprocess.Popen[bytes], phase: str, k: int, n: int, limits: Limits
) -> tuple[str, str]:
    try:
        code = proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        code = None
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
