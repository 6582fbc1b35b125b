"""``python -m eval``: one evaluation run (a Hydra app; ``-m`` for sweeps).

Exit codes: 0 success; 2 bad input (dataset, config); 130 interrupted (Ctrl-C).
User errors print one line on stderr, never a traceback.

A run directory that already holds a finished run of the same config (``metrics.json`` complete)
is skipped (``output.resume=false`` runs it anyway), so a repeated sweep resumes.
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

from eval import paths
from models.errors import EstimationError


@hydra.main(config_path=str(paths.config_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    from eval.runner import format_summary, run

    out_dir = HydraConfig.get().runtime.output_dir
    try:
        plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    except Exception as exc:  # omegaconf's MissingMandatoryValue and interpolation errors
        from eval.overrides import first_line

        print(f"error: config: {first_line(exc)}", file=sys.stderr)
        sys.exit(2)
    assert isinstance(plain, dict)
    output = plain.setdefault("output", {})
    if output.get("resume", True):
        from eval.sweep import resume_status

        status = resume_status(out_dir, plain, invalidate_stale=True)  # type: ignore[arg-type]
        if status.skip:  # a repeated sweep runs only what is missing
            print(f"skipped: {out_dir} already holds a finished run of this config")
            return status.path_rmse
        if status.note:
            print(status.note, file=sys.stderr)
    if HydraConfig.get().mode == RunMode.MULTIRUN and output.get("progress", "auto") == "auto":
        output["progress"] = False  # one sweep-level bar (eval.sweep) instead of one per run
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

    args = sys.argv[1:]
    cli_guard(args)  # unknown options, keys, bad types: one line, exit 2 (not Hydra's 1)
    sys.argv[1:] = args
    try:
        main()
    except KeyboardInterrupt:  # Ctrl-C outside the run itself (start-up, composition)
        print("interrupted", file=sys.stderr)
        sys.exit(130)
