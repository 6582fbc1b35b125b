"""``python -m eval``: one evaluation run (a Hydra app; ``-m`` for sweeps).

Exit codes: 0 success; 2 bad input (dataset, config); 130 interrupted (Ctrl-C); in a sweep,
1 when some runs failed (each has its error in its ``failed.json``; the others are saved).
User errors print one line on stderr, never a traceback.

A run directory that already holds a finished run of the same config (``metrics.json`` complete)
is skipped (``output.resume=false`` runs it anyway), so a repeated sweep resumes; in a sweep the
sweeper (:mod:`eval.sweeper`) drops those runs before launching any job.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":  # first: Ctrl-C during the imports below exits 130 too
    from eval import interrupt

    interrupt.install()

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from models.errors import EstimationError


@hydra.main(config_path="../configs", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    out_dir = HydraConfig.get().runtime.output_dir
    multirun = HydraConfig.get().mode == RunMode.MULTIRUN
    if multirun and "sweep_batch" in cfg:  # a job of several runs (hydra.sweeper.runs_per_job)
        from eval.batch import run_batch

        run_batch(str(cfg.sweep_batch))
        return None
    try:
        plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    except Exception as exc:  # omegaconf's MissingMandatoryValue and interpolation errors
        message = f"error: config: {exc}".splitlines()[0]
        if multirun:
            from eval.results import record_failure

            record_failure(out_dir, message.removeprefix("error: "), kind="bad_input")
            print(f"failed: {out_dir}: {message}", file=sys.stderr)
            return None
        print(message, file=sys.stderr)
        sys.exit(2)
    assert isinstance(plain, dict)
    if multirun:  # a failing run is recorded in its directory and the sweep goes on
        from eval.batch import run_one

        return run_one(plain, out_dir)  # type: ignore[arg-type]
    from eval.runner import format_summary, run

    output = plain.setdefault("output", {})
    if output.get("resume", True):
        from eval.sweep import resume_status

        status = resume_status(out_dir, plain, invalidate_stale=True)  # type: ignore[arg-type]
        if status.skip:  # a repeated sweep runs only what is missing
            print(f"skipped: {out_dir} already holds a finished run of this config")
            return status.path_rmse
        if status.note:
            print(status.note, file=sys.stderr)
    from eval import interrupt

    try:
        with interrupt.armed():
            result = run(plain, out_dir)  # type: ignore[arg-type]
            interrupt.check()  # Ctrl-C while the (complete) outputs were written: stop here
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    print(format_summary(result.metrics, out_dir))
    value = result.metrics["path_rmse"]
    return float(value) if value is not None else None


if __name__ == "__main__":
    from eval.overrides import cli_guard

    cli_guard(sys.argv[1:])  # unknown group options and keys: one line, exit 2 (not Hydra's 1)
    for tok in sys.argv[1:]:
        key, _, value = tok.partition("=")
        if key.lstrip("+") == "hydra.sweeper.runs_per_job" and not (
            value.isdigit() and int(value) >= 1
        ):
            print(
                f"error: hydra.sweeper.runs_per_job must be an integer >= 1, got {value!r}",
                file=sys.stderr,
            )
            sys.exit(2)
    from eval import sweeper

    sweeper.LAST_OUTCOME = None
    try:
        main()
    except KeyboardInterrupt:  # Ctrl-C outside the run itself (start-up, composition)
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    if sweeper.LAST_OUTCOME is not None and sweeper.LAST_OUTCOME.failed:
        failed = sweeper.LAST_OUTCOME.failed
        print(
            f"error: {len(failed)} of {sweeper.LAST_OUTCOME.total} runs failed (the error of each "
            f"is in its failed.json, e.g. {failed[0]}); repeat the command to retry only those",
            file=sys.stderr,
        )
        sys.exit(1)
