"""A student's submission as an estimator part: ``estimator=submission estimator.path=FILE``.

Recommended import: ``from eval.submission import load``.

The file (or a folder with ``__init__.py``) defines ``make_estimator(context)``, the grading
interface (:mod:`eval.grading.context`, ``templates/starter.py``). :func:`load` imports it in
this process and builds the estimator with the context the grader would give it for this run
(particle budget, map, ``dt``, ``n_steps``, eq. (2)'s mean speed, the start kind), so the same
file runs through ``python -m eval``, sweeps and reports beside the built-in filters. This runs
the file as trusted local code: ``python -m eval.grade`` stays the sandbox for untrusted code.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

import numpy as np

from datasets.types import Episode
from estimators.base import Prior, Snapshot, StepOutput
from models.base import POSE_SPACE, StateSpace
from models.errors import EstimationError
from models.motion import seed_mean_speed


class SubmissionError(EstimationError):
    """The submission cannot be loaded or built (exit code 2)."""


def import_file(path: Path) -> Any:
    """Import ``path`` (a ``.py`` file or a folder with ``__init__.py``) as its own module."""
    p = path.resolve()
    name = f"pfcompare_submission_{hashlib.sha1(str(p).encode()).hexdigest()[:10]}"
    if name in sys.modules:
        return sys.modules[name]
    if p.is_dir():
        init = p / "__init__.py"
        if not init.is_file():
            raise SubmissionError(f"estimator.path: {path} is a folder without __init__.py")
        spec = importlib.util.spec_from_file_location(
            name, init, submodule_search_locations=[str(p)]
        )
    elif p.is_file():
        spec = importlib.util.spec_from_file_location(name, p)
    else:
        raise SubmissionError(f"estimator.path: no such file or folder: {path}")
    if spec is None or spec.loader is None:
        raise SubmissionError(f"estimator.path: cannot import {path}")
    if str(p.parent) not in sys.path:
        sys.path.append(str(p.parent))  # the submission may import its own helper modules
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        why = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise SubmissionError(f"estimator.path: importing {path} failed ({why})") from None
    return module


def make_context(episode: Episode, particles: int, start: str) -> Any:
    """The :class:`~eval.grading.context.SubmissionContext` of a run (no ground truth)."""
    from eval.grading.context import SubmissionContext

    sc = episode.scenario
    has_path = sc.expected_path is not None and sc.has_expected_path
    return SubmissionContext(
        particles=int(particles),
        dt=float(episode.nominal_dt),
        n_steps=episode.n_steps,
        landmarks=sc.landmarks.copy(),
        expected_path=(
            sc.expected_path.copy() if sc.expected_path is not None else np.zeros((0, 2))
        ),
        start_pose=sc.start_pose.copy(),
        start=start,
        mean_speed=(
            seed_mean_speed(sc.path_length, episode.n_steps, episode.nominal_dt)
            if has_path
            else float("nan")
        ),
        test_name=episode.name,
    )


class SubmissionEstimator:
    """A submission's estimator with the project's full interface.

    ``state_space`` and ``snapshot`` are optional for a submission (as in grading): without a
    ``state_space`` the first three entries of the estimate are ``x, y, yaw``; without
    ``snapshot`` the belief for plots is the last estimate and covariance. Everything else
    (``prepare``, ``run_episode``, ``uses_compiled``) is the submission's own.
    """

    def __init__(self, inner: Any, label: str) -> None:
        for method in ("reset", "step"):
            if not callable(getattr(inner, method, None)):
                raise SubmissionError(
                    f"make_estimator returned {type(inner).__name__}, which has no {method}()"
                )
        self._inner = inner
        self.label = label
        space = getattr(inner, "state_space", None)
        self._own_space = isinstance(space, StateSpace)
        self._space: StateSpace = space if isinstance(space, StateSpace) else POSE_SPACE
        self._last: StepOutput | None = None

    @property
    def state_space(self) -> StateSpace:
        return self._space

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        self._last = None
        self._inner.reset(prior, rng)

    def step(self, dt: float, control: Any, measurement: Any) -> StepOutput:
        out = self._inner.step(dt, control, measurement)
        if not isinstance(out, StepOutput):
            raise SubmissionError(
                f"{self.label}: step() returned {type(out).__name__}, not a StepOutput"
            )
        if not self._own_space:  # [x, y, yaw] first: keep the pose only
            mean = np.asarray(out.mean, dtype=np.float64).reshape(-1)[:3]
            cov = None if out.cov is None else np.asarray(out.cov, dtype=np.float64)[:3, :3]
            out = StepOutput(
                mean=mean,
                cov=cov,
                ess=out.ess,
                resampled=out.resampled,
                updated=out.updated,
                log_likelihood=out.log_likelihood,
                recovered=out.recovered,
                nis=out.nis,
                nis_dof=out.nis_dof,
            )
        self._last = out
        return out

    def snapshot(self) -> Snapshot:
        own = getattr(self._inner, "snapshot", None)
        if callable(own) and self._own_space:
            snap = own()
            if isinstance(snap, Snapshot):
                return snap
        if self._last is None:
            return Snapshot()
        return Snapshot(mean=self._last.mean, cov=self._last.cov)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._inner, name)


def load(
    *, path: str, episode: Episode, num_particles: int, start: str = "unknown"
) -> SubmissionEstimator:
    """The estimator ``make_estimator(context)`` of the submission at ``path`` builds for this
    run (``num_particles``: the top-level ``particles``, the budget the context carries)."""
    module = import_file(Path(path))
    factory = getattr(module, "make_estimator", None)
    if not callable(factory):
        raise SubmissionError(f"estimator.path: {path} defines no make_estimator(context)")
    context = make_context(episode, num_particles, start)
    try:
        inner = factory(context)
    except EstimationError:
        raise
    except Exception as exc:
        why = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise SubmissionError(f"{path}: make_estimator(context) failed ({why})") from None
    return SubmissionEstimator(inner, Path(path).stem)
