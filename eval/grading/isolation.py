"""The outer sandbox of a test's child: bubblewrap namespaces and a cgroup for the whole student.

Recommended import: ``from eval.grading.isolation import resolve_sandbox, bwrap_argv, Cgroup``.

Two ways to run a child (the ``sandbox=`` option of ``python -m eval.grade``):

``bwrap``
    The child runs inside `bubblewrap <https://github.com/containers/bubblewrap>`_ (Debian's
    ``bubblewrap`` package): new PID, network, IPC, UTS and cgroup namespaces; every
    capability dropped; ``--die-with-parent`` and ``--new-session``. Its file system is built
    from nothing: read-only binds of ``/usr`` (and the ``/lib``, ``/bin`` links), the Python
    installation and its site-packages, the project's code packages (``models``,
    ``estimators``, ``datasets`` without its ``data/`` folder, ``eval``, ``templates``), and
    the student's own submission, copied for this test, at ``/submission``; a fresh ``/proc``
    that shows only the sandbox's processes, a minimal ``/dev``, and a size-capped private
    tmpfs at ``/tmp`` (the working directory and ``HOME``) that vanishes with the test. The
    rubric, the checkout's data, other students' files and the grader's processes are not in
    that view at all.
``process``
    The child as a plain subprocess in its own session (resource limits per process only).

:func:`resolve_sandbox` picks ``bwrap`` by default where it runs (probed once per process by
starting a tiny sandbox) and ``process`` otherwise; asking for ``bwrap`` where it cannot run
is a :class:`~eval.grading.GradingError` (exit 2).

:class:`Cgroup` limits the memory (``memory.max`` / ``memory.limit_in_bytes``, swap included)
and the number of tasks (``pids.max``) of *all* processes of one test together, and reports
whether the kernel's OOM killer fired inside it. It needs a writable cgroup hierarchy (the
grader runs as root, or a delegated cgroup v2 subtree); elsewhere :meth:`Cgroup.create`
returns None and only the per-process limits of :mod:`eval.grading.child` apply
(``RLIMIT_AS`` per process: several processes can together hold more).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import signal
import site
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from eval.grading import GradingError

REPO_ROOT = Path(__file__).resolve().parents[2]
SANDBOXES = ("bwrap", "process")
#: The project's code packages the child may import (read-only; ``datasets/data`` is hidden).
PROJECT_PACKAGES = ("models", "estimators", "datasets", "eval", "templates")
#: Where the student's copied submission appears inside the bubblewrap sandbox.
SUBMISSION_MOUNT = "/submission"
SANDBOX_TMP = "/tmp"

_counter = itertools.count()


def bwrap_path() -> str | None:
    return shutil.which("bwrap")


@lru_cache(maxsize=1)
def bwrap_problem() -> str:
    """Why bubblewrap cannot run here ('' when it can): probed once by starting a sandbox
    with the namespaces the grader uses."""
    exe = bwrap_path()
    if exe is None:
        return "bubblewrap is not installed (Debian/Ubuntu: apt-get install bubblewrap)"
    probe = [
        exe,
        *_namespace_args(),
        "--ro-bind",
        "/",
        "/",
        "--proc",
        "/proc",
        "--dev",
        "/dev",
        "true",
    ]
    try:
        res = subprocess.run(probe, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"bubblewrap cannot start a sandbox here ({exc})"
    if res.returncode != 0:
        why = (res.stderr.strip().splitlines() or [f"exit code {res.returncode}"])[-1]
        return f"bubblewrap cannot start a sandbox here ({why})"
    return ""


def resolve_sandbox(name: str | None) -> str:
    """``bwrap`` or ``process`` for a ``sandbox=`` option (None or ``auto``: bwrap where it
    runs, else process); an explicit ``bwrap`` that cannot run is a :class:`GradingError`."""
    choice = (name or "auto").strip().lower()
    if choice in ("auto", "null", "none", ""):
        return "bwrap" if not bwrap_problem() else "process"
    if choice not in SANDBOXES:
        raise GradingError(f"sandbox must be bwrap, process or auto, got {name!r}")
    if choice == "bwrap" and bwrap_problem():
        raise GradingError(f"sandbox=bwrap: {bwrap_problem()}")
    return choice


def _namespace_args() -> list[str]:
    return [
        "--unshare-pid",
        "--unshare-net",
        "--unshare-ipc",
        "--unshare-uts",
        "--unshare-cgroup-try",
        "--die-with-parent",
        "--new-session",
        "--cap-drop",
        "ALL",
    ]


def _python_roots() -> list[Path]:
    """The folders of the Python installation the child needs (prefixes and site-packages)."""
    roots: list[Path] = []
    for p in (sys.base_prefix, sys.prefix, sys.exec_prefix, *site.getsitepackages()):
        roots.append(Path(p))
        roots.append(Path(p).resolve())
    roots.append(Path(sys.executable).parent)
    roots.append(Path(sys.executable).resolve().parent)
    out: list[Path] = []
    for r in sorted(set(roots), key=lambda p: len(p.parts)):
        if not r.is_dir() or any(r.is_relative_to(o) for o in out):
            continue
        if r.is_relative_to("/usr") or r == Path("/"):
            continue  # /usr is bound whole
        out.append(r)
    return out


def _system_args() -> list[str]:
    args = ["--ro-bind", "/usr", "/usr"]
    for name in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        p = Path("/") / name
        if p.is_symlink():
            args += ["--symlink", os.readlink(p), str(p)]
        elif p.is_dir():
            args += ["--ro-bind", str(p), str(p)]
    for f in ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/localtime"):
        if Path(f).exists():
            args += ["--ro-bind", f, f]
    return args


def bwrap_argv(
    inner: list[str],
    *,
    submission_dir: Path,
    env: dict[str, str],
    tmp_mb: int,
) -> list[str]:
    """The bubblewrap command line that runs ``inner`` in the sandbox described above;
    ``submission_dir`` (the per-test copy) is bound read-only at :data:`SUBMISSION_MOUNT`."""
    exe = bwrap_path()
    if exe is None:  # pragma: no cover - resolve_sandbox checked it
        raise GradingError("bubblewrap is not installed")
    # The private tmpfs first: binds that live under /tmp (a project unpacked there) are then
    # mounted on top of it instead of being hidden by it.
    args = [exe, *_namespace_args(), "--hostname", "grading"]
    args += ["--perms", "1777", "--size", str(int(tmp_mb) * 1024 * 1024), "--tmpfs", SANDBOX_TMP]
    args += _system_args()
    for root in _python_roots():
        args += ["--ro-bind", str(root), str(root)]
    for pkg in PROJECT_PACKAGES:
        p = REPO_ROOT / pkg
        if p.is_dir():
            args += ["--ro-bind", str(p), str(p)]
    data = REPO_ROOT / "datasets" / "data"
    if data.is_dir():
        args += ["--perms", "0555", "--size", "4096", "--tmpfs", str(data)]
    args += ["--ro-bind", str(submission_dir), SUBMISSION_MOUNT]
    args += ["--proc", "/proc", "--dev", "/dev"]
    args += ["--chdir", SANDBOX_TMP, "--clearenv"]
    for key, value in env.items():
        args += ["--setenv", key, value]
    return [*args, "--", *inner]


def sandbox_env() -> dict[str, str]:
    """The child's environment inside bubblewrap (the tmpfs is its home and its temp)."""
    return {
        "PATH": "/usr/bin:/bin",
        "PYTHONPATH": str(REPO_ROOT),
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "PYTHONUNBUFFERED": "1",
        "HOME": SANDBOX_TMP,
        "TMPDIR": SANDBOX_TMP,
        "LANG": "C.UTF-8",
        "MPLBACKEND": "Agg",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
        "NUMBA_CACHE_DIR": f"{SANDBOX_TMP}/.numba",
    }


def process_cpu(pid: int) -> float | None:
    """CPU seconds of process ``pid`` and the children it waited for (``/proc/PID/stat``)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    ticks = sum(int(v) for v in fields[11:15])  # utime stime cutime cstime
    return ticks / os.sysconf("SC_CLK_TCK")


def main_process(proc: subprocess.Popen[bytes], bwrap: bool) -> int | None:
    """The host PID of the child's Python process (inside bubblewrap: the init's child)."""
    if not bwrap:
        return proc.pid
    for init in sandbox_children(proc.pid):
        kids = sandbox_children(init)
        if kids:
            return kids[0]
    return None


def sandbox_children(pid: int) -> list[int]:
    """Direct children of ``pid`` (bubblewrap's: the sandbox's PID-namespace init)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(v) for v in text.split()]


def end_sandbox(proc: subprocess.Popen[bytes]) -> None:
    """Kill every process of a bubblewrap sandbox (the caller then reaps ``proc``).

    SIGKILL to the namespace's init makes the kernel kill every process in the PID namespace
    (double-forked ``setsid`` daemons included) and the init's exit waits for them; bubblewrap
    then exits, so reaping ``proc`` means the whole sandbox has ended."""
    if proc.returncode is not None:
        return  # reaped: the sandbox has ended (and the PID may be reused)
    for child in sandbox_children(proc.pid):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(child, signal.SIGKILL)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


# ---------------------------------------------------------------------------------------------
# cgroups: memory and task limits for all processes of one test together


def _cgroup_mounts() -> dict[str, Path]:
    """``{"v2": mountpoint}`` and/or ``{"memory": ..., "pids": ...}`` (v1 hierarchies)."""
    found: dict[str, Path] = {}
    try:
        lines = Path("/proc/self/mountinfo").read_text().splitlines()
    except OSError:
        return found
    for line in lines:
        left, _, right = line.partition(" - ")
        parts, rparts = left.split(), right.split()
        if len(parts) < 5 or len(rparts) < 3:
            continue
        mnt, fstype, opts = Path(parts[4]), rparts[0], rparts[2].split(",")
        if fstype == "cgroup2":
            controllers = mnt / "cgroup.controllers"
            with contextlib.suppress(OSError):
                if {"memory", "pids"} <= set(controllers.read_text().split()):
                    found.setdefault("v2", mnt)
        elif fstype == "cgroup":
            for ctl in ("memory", "pids", "cpuacct"):
                if ctl in opts:
                    found.setdefault(ctl, mnt)
    return found


def _own_path(controller: str) -> str:
    """This process's cgroup path in a v1 controller's hierarchy ('' for v2: use '0::')."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            num, ctls, path = line.split(":", 2)
            if (controller == "" and num == "0") or controller in ctls.split(","):
                return path.lstrip("/")
    return ""


def _parent_dir(mount: Path, controller: str) -> Path:
    own = mount / _own_path(controller)
    return own if own.is_dir() else mount


@dataclass
class Cgroup:
    """One test's cgroup(s); ``procs_files`` are what a new process writes its PID into."""

    dirs: list[Path]
    version: int
    memory_bytes: int
    max_tasks: int

    @classmethod
    def create(cls, memory_mb: int, max_tasks: int) -> Cgroup | None:
        """Make a fresh cgroup with these limits, or None where cgroups are not writable."""
        mounts = _cgroup_mounts()
        name = f"pfgrade-{os.getpid()}-{next(_counter)}"
        mem = int(memory_mb) * 1024 * 1024
        made: list[Path] = []
        try:
            if "memory" in mounts and "pids" in mounts:
                mdir = _parent_dir(mounts["memory"], "memory") / name
                pdir = _parent_dir(mounts["pids"], "pids") / name
                mdir.mkdir()
                made.append(mdir)
                pdir.mkdir()
                made.append(pdir)
                (mdir / "memory.limit_in_bytes").write_text(str(mem))
                swap = mdir / "memory.memsw.limit_in_bytes"
                if swap.exists():
                    swap.write_text(str(mem))
                (pdir / "pids.max").write_text(str(int(max_tasks)))
                if "cpuacct" in mounts:
                    with contextlib.suppress(OSError):
                        cdir = _parent_dir(mounts["cpuacct"], "cpuacct") / name
                        cdir.mkdir()
                        made.append(cdir)
                return cls(dirs=made, version=1, memory_bytes=mem, max_tasks=max_tasks)
            if "v2" in mounts:
                parent = _parent_dir(mounts["v2"], "")
                sub = (parent / "cgroup.subtree_control").read_text().split()
                if not {"memory", "pids"} <= set(sub):
                    return None
                d = parent / name
                d.mkdir()
                made.append(d)
                (d / "memory.max").write_text(str(mem))
                with contextlib.suppress(OSError):
                    (d / "memory.swap.max").write_text("0")
                (d / "pids.max").write_text(str(int(max_tasks)))
                return cls(dirs=made, version=2, memory_bytes=mem, max_tasks=max_tasks)
        except OSError:
            for d in reversed(made):
                with contextlib.suppress(OSError):
                    d.rmdir()
        return None

    @property
    def procs_files(self) -> list[str]:
        return [str(d / "cgroup.procs") for d in self.dirs]

    def describe(self) -> str:
        return (
            f"cgroup v{self.version}: {self.memory_bytes // (1024 * 1024)} MB and "
            f"{self.max_tasks} tasks for all processes together"
        )

    def oom_kills(self) -> int:
        """How many processes the kernel's OOM killer ended in this cgroup."""
        name = "memory.oom_control" if self.version == 1 else "memory.events"
        with contextlib.suppress(OSError, ValueError):
            for line in (self.dirs[0] / name).read_text().splitlines():
                key, _, value = line.partition(" ")
                if key == "oom_kill":
                    return int(value)
        return 0

    def cpu_seconds(self) -> float | None:
        """CPU time of every process that ran in the cgroup (None: not accounted here)."""
        with contextlib.suppress(OSError, ValueError, IndexError):
            if self.version == 2:
                for line in (self.dirs[0] / "cpu.stat").read_text().splitlines():
                    key, _, value = line.partition(" ")
                    if key == "usage_usec":
                        return int(value) / 1e6
            elif len(self.dirs) > 2:
                return int((self.dirs[2] / "cpuacct.usage").read_text()) / 1e9
        return None

    def pids(self) -> list[int]:
        out: set[int] = set()
        for f in self.procs_files:
            with contextlib.suppress(OSError, ValueError):
                out.update(int(v) for v in Path(f).read_text().split())
        return sorted(out)

    def kill_all(self, timeout: float = 10.0) -> bool:
        """SIGKILL every process in the cgroup until it is empty; True when it is."""
        end = time.monotonic() + timeout
        if self.version == 2:
            with contextlib.suppress(OSError):
                (self.dirs[0] / "cgroup.kill").write_text("1")
        while True:
            pids = self.pids()
            if not pids:
                return True
            if time.monotonic() > end:
                return False
            for pid in pids:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.01)

    def remove(self) -> None:
        for d in reversed(self.dirs):
            for _ in range(50):
                try:
                    d.rmdir()
                    break
                except FileNotFoundError:
                    break
                except OSError:
                    time.sleep(0.02)


@lru_cache(maxsize=1)
def cgroups_problem() -> str:
    """Why the grader cannot give a test its own cgroup here ('' when it can)."""
    probe = Cgroup.create(256, 16)
    if probe is None:
        return "no writable cgroup with the memory and pids controllers (run the grader as root)"
    probe.remove()
    return ""


def join_cgroup_prefix(cgroup: Cgroup | None) -> list[str]:
    """A ``/bin/sh`` prefix that moves itself into the cgroup, then ``exec``s the command (so
    the sandbox is inside the limits from its first instruction)."""
    if cgroup is None:
        return []
    files = cgroup.procs_files
    script = 'for f in "$@"; do [ "$f" = -- ] && break; echo $$ > "$f" || exit 125; done; '
    script += 'while [ "$1" != -- ]; do shift; done; shift; exec "$@"'
    return ["/bin/sh", "-c", script, "sh", *files, "--"]
