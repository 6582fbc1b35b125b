"""The child process that runs one submission on one test: ``python -m eval.grading.child``.

Started only by :mod:`eval.grading.sandbox`, never by hand. It applies its resource limits
*before* it imports anything of the submission, then speaks :mod:`eval.grading.protocol` over
two inherited pipe file descriptors (``--in-fd``, ``--out-fd``); the submission's own stdout and
stderr go to a third pipe the parent drains and truncates. The child only ever receives the
:class:`~eval.grading.context.SubmissionContext`, the prior and each step's ``dt``, control
and measurement rows: the ground truth stays in the parent.

Message sequence (child side)::

    <- init {submission, context, prior, seed, cpu_limit}
    -> imported                      (the submission's module ran; the test clock starts)
    -> ready {pose_indices, dim}     (make_estimator and reset returned)
    <- step {k, dt, control, rows}   -> step {k, mean, cov}      (once per time step)
    <- end                           (the child exits 0)

Any failure is sent as ``error {stage, kind, step, message, traceback}`` and the child exits.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import resource
import sys
import traceback
from pathlib import Path
from typing import Any

#: Largest state vector a submission may report (a PF reports its estimate, not its particles).
MAX_STATE_DIM = 64


def _set_limits(memory_mb: int, cpu_s: float, cpu_hard_s: float, fsize_mb: int) -> None:
    """Address-space, CPU-time, file-size and core-dump limits of this process."""
    mem = int(memory_mb) * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    soft = max(1, int(cpu_s + 0.999))
    hard = max(soft + 1, int(cpu_hard_s + 0.999))
    resource.setrlimit(resource.RLIMIT_CPU, (soft, hard))
    fsize = int(fsize_mb) * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _cpu_used() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return float(ru.ru_utime + ru.ru_stime)


def _extend_cpu(seconds: float) -> None:
    """Move the soft CPU limit to ``used + seconds`` (never past the hard limit)."""
    _, hard = resource.getrlimit(resource.RLIMIT_CPU)
    soft = int(_cpu_used() + seconds + 0.999)
    if hard != resource.RLIM_INFINITY:
        soft = min(soft, hard - 1)
    resource.setrlimit(resource.RLIMIT_CPU, (max(1, soft), hard))


def _short_traceback(exc: BaseException, limit: int = 12) -> str:
    lines = traceback.format_exception(type(exc), exc, exc.__traceback__)
    text = "".join(lines).rstrip()
    kept = text.splitlines()[-limit:]
    return "\n".join(kept)


def _error(
    stage: str, exc: BaseException | None, step: int | None, kind: str = "", message: str = ""
) -> dict[str, Any]:
    if exc is not None:
        if isinstance(exc, MemoryError):
            kind = "memory"
        elif isinstance(exc, SystemExit):
            kind = "exit"
            message = f"called sys.exit({exc.code!r})"
        else:
            kind = kind or "exception"
        if not message:
            first = str(exc).splitlines()[0] if str(exc) else ""
            message = f"{type(exc).__name__}: {first}"[:300] if first else type(exc).__name__
    return {
        "type": "error",
        "stage": stage,
        "kind": kind,
        "step": step,
        "message": message,
        "traceback": _short_traceback(exc) if exc is not None else "",
    }


def load_submission(path: Path) -> Any:
    """Import a submission file, or a folder with ``__init__.py``, as module ``submission``."""
    if path.is_dir():
        init = path / "__init__.py"
        spec = importlib.util.spec_from_file_location(
            "submission", init, submodule_search_locations=[str(path)]
        )
        sys.path.append(str(path.parent))
    else:
        spec = importlib.util.spec_from_file_location("submission", path)
        sys.path.append(str(path.parent))
    if spec is None or spec.loader is None:  # pragma: no cover - paths are checked by the parent
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules["submission"] = module
    spec.loader.exec_module(module)
    return module


def _to_float_array(value: Any, what: str) -> Any:
    import numpy as np

    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _InvalidOutput(f"{what} is not numeric ({type(value).__name__}): {exc}") from None
    return arr


class _InvalidOutput(Exception):
    pass


def _step_reply(k: int, out: Any) -> dict[str, Any]:
    if not hasattr(out, "mean"):
        raise _InvalidOutput(
            f"step returned {type(out).__name__}, not a StepOutput (an object with .mean)"
        )
    mean = _to_float_array(out.mean, "StepOutput.mean")
    if mean.size > MAX_STATE_DIM:
        raise _InvalidOutput(f"StepOutput.mean has {mean.size} entries (more than {MAX_STATE_DIM})")
    cov = getattr(out, "cov", None)
    cov_list = None
    if cov is not None:
        c = _to_float_array(cov, "StepOutput.cov")
        if c.size <= MAX_STATE_DIM * MAX_STATE_DIM:
            cov_list = c.tolist()
    return {"type": "step", "k": k, "mean": mean.tolist(), "cov": cov_list}


def seed_global_rngs(seed: int) -> None:
    """Seed the global generators a submission might use instead of the ``rng`` it is given
    (``random``, numpy's legacy ``np.random.*``) from the test's seed, before its import: the
    same test then gives the same numbers on every grading."""
    import random

    import numpy as np

    state = np.random.SeedSequence([int(seed), 0x5EED]).generate_state(2)
    random.seed(int(state[0]))
    np.random.seed(int(state[1]))  # noqa: NPY002 - seeding the legacy state is the point


def serve(in_fd: int, out_fd: int) -> int:
    """Run the protocol; returns the exit code."""
    import numpy as np

    from estimators.base import Prior
    from eval.grading import protocol
    from eval.grading.context import SubmissionContext

    init = protocol.recv(in_fd)
    seed_global_rngs(int(init["seed"]))
    stage = "import"
    try:
        module = load_submission(Path(init["submission"]))
    except BaseException as exc:
        protocol.send(out_fd, _error(stage, exc, None, kind="import"))
        return 1
    _extend_cpu(float(init["cpu_limit"]))
    protocol.send(out_fd, {"type": "imported"})
    factory = getattr(module, "make_estimator", None)
    if not callable(factory):
        protocol.send(
            out_fd,
            _error(
                "import",
                None,
                None,
                kind="interface",
                message="the submission defines no function make_estimator(context)",
            ),
        )
        return 1
    context = SubmissionContext.from_message(init["context"])
    p = init["prior"]
    prior = Prior(
        kind=p["kind"],
        pose=np.asarray(p["pose"], dtype=np.float64),
        pose_std=tuple(p["pose_std"]),
        box=None if p["box"] is None else tuple(p["box"]),
        yaw_std=float(p["yaw_std"]),
    )
    rng = np.random.default_rng(np.random.SeedSequence(int(init["seed"])))
    stage = "make_estimator"
    try:
        est = factory(context)
        for name in ("reset", "step"):
            if not callable(getattr(est, name, None)):
                protocol.send(
                    out_fd,
                    _error(
                        stage,
                        None,
                        None,
                        kind="interface",
                        message=f"make_estimator returned {type(est).__name__}, "
                        f"which has no method {name}()",
                    ),
                )
                return 1
        space = getattr(est, "state_space", None)
        pose_indices = [int(i) for i in getattr(space, "pose_indices", (0, 1, 2))]
        dim = int(getattr(space, "dim", 3)) if space is not None else None
        stage = "reset"
        est.reset(prior, rng)
    except BaseException as exc:
        protocol.send(out_fd, _error(stage, exc, None))
        return 1
    protocol.send(out_fd, {"type": "ready", "pose_indices": pose_indices, "dim": dim})
    stage = "step"
    while True:
        msg = protocol.recv(in_fd)
        if msg.get("type") == "end":
            return 0
        k = int(msg["k"])
        control = np.asarray(msg["control"], dtype=np.float64)
        rows = np.asarray(msg["rows"], dtype=np.float64).reshape(-1, int(msg["r"]))
        try:
            out = est.step(float(msg["dt"]), control, rows)
            reply = _step_reply(k, out)
        except _InvalidOutput as exc:
            protocol.send(out_fd, _error(stage, None, k, kind="invalid_output", message=str(exc)))
            return 1
        except BaseException as exc:
            protocol.send(out_fd, _error(stage, exc, k))
            return 1
        try:
            protocol.send(out_fd, reply)
        except protocol.ProtocolError as exc:
            protocol.send(out_fd, _error(stage, None, k, kind="invalid_output", message=str(exc)))
            return 1


def _preload() -> None:
    """Import numpy and the project's models and estimators before the submission (and before
    switching users: the Python installation need not be readable by the child's user)."""
    for name in (
        "json",
        "numpy.random",
        "estimators.base",
        "estimators.extraction",
        "estimators.particle_filter",
        "estimators.resampling",
        "eval.grading.context",
        "eval.grading.protocol",
        "models.measurement",
        "models.motion",
    ):
        importlib.import_module(name)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval.grading.child")
    ap.add_argument("--in-fd", type=int, required=True)
    ap.add_argument("--out-fd", type=int, required=True)
    ap.add_argument("--memory-mb", type=int, required=True)
    ap.add_argument("--cpu-import", type=float, required=True)
    ap.add_argument("--cpu-hard", type=float, required=True)
    ap.add_argument("--fsize-mb", type=int, default=64)
    ap.add_argument("--user", default="", help="uid:gid to switch to (the parent is root)")
    args = ap.parse_args(argv)
    _set_limits(args.memory_mb, args.cpu_import, args.cpu_hard, args.fsize_mb)
    _preload()
    if args.user:
        try:
            uid, gid = (int(v) for v in args.user.split(":"))
            os.setgroups([])
            os.setgid(gid)
            os.setuid(uid)
        except (OSError, ValueError) as exc:
            from eval.grading import protocol

            protocol.send(
                args.out_fd,
                _error("setup", None, None, kind="harness", message=f"cannot switch user: {exc}"),
            )
            return 1
    code = serve(args.in_fd, args.out_fd)
    sys.stdout.flush()
    sys.stderr.flush()
    return code


if __name__ == "__main__":
    code = main()
    # os._exit: skip interpreter teardown, so a submission's atexit hooks and lingering
    # threads cannot change what happens after the protocol ended.
    os._exit(code)
