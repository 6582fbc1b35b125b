"""``python -m eval.report SWEEP_DIR``: one comparison report for any set of saved runs.

Recommended import: ``from eval.report import collect_runs, comparison_table, write_report``.

It reads saved results only (``metrics.json`` with the full resolved config, ``steps.csv``,
``belief.npz``; see :mod:`eval.results`), never re-running a filter, and writes into SWEEP_DIR:

* ``results.csv``: one row per finished run (every scalar metric, the flattened config as
  ``config.<key>`` columns, the run's Hydra overrides, its variant and dataset ids);
* ``report.md`` (figures in ``report_figures/``) and ``report.html`` (self-contained: figures
  embedded as base64 PNG, no network needed).

Rows of the comparison table are *variants*: runs whose configs are equal except for ``seed``
and ``output.*`` (for estimators without particles, also the particle settings they ignore).
Each metric is shown as the mean over the variant's seeds with a 95% Student-t interval.

The building blocks (:func:`collect_runs`, :func:`comparison_table`, :func:`fig6_curves`,
:func:`rerun_command`, the figures in :mod:`eval.report_figures`, the :class:`Doc` renderer)
are importable for other reports (e.g. the grading harness's class report).

Exit codes: 0 report written; 2 bad SWEEP_DIR (missing, or no finished run in it).
"""

from __future__ import annotations

import argparse
import base64
import datetime as _dt
import hashlib
import html
import json
import math
import os
import shlex
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from datasets.atomic import atomic_write_text
from eval import metrics
from eval import report_figures as rf
from eval.cliargs import ArgumentParser
from eval.results import (
    FAILED_FILE,
    METRICS_FILE,
    STEPS_FILE,
    finished_metrics,
    load_failure,
    load_run,
)
from eval.stats import ci_table, comparison_rows, format_ci, ranking, verdict
from models.errors import EstimationError

RESULTS_CSV = "results.csv"
REPORT_MD = "report.md"
REPORT_HTML = "report.html"
FIGURES_DIR = "report_figures"

#: The comparison table's metrics: (column, heading, decimals).
TABLE_METRICS: tuple[tuple[str, str, int], ...] = (
    ("path_rmse", "path RMSE [m]", 3),
    ("ate_rmse", "ATE RMSE [m]", 3),
    ("rpe_dist_trans_rmse", "RPE per window [m]", 3),
    ("nees_in_bounds", "NEES in 95% bounds", 2),
    ("runtime_s", "filter time [s]", 3),
)
#: Columns that describe a variant in the table (from metrics.json).
DESCRIBE = ("estimator", "resampler", "extractor", "models", "particles", "start")
#: Config keys that do not change a run's numbers, or that define a table rather than a row.
_NOT_VARIANT = ("seed", "output", "dataset")
#: What an estimator without particles ignores (metrics.json has particles = null for it).
_PARTICLE_KEYS = ("particles", "resampler", "extractor", "resample_threshold")


class ReportError(EstimationError):
    """A report cannot be made (no such directory, no finished run in it); exit code 2."""


# -- collecting -------------------------------------------------------------------------------


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}, "c": [1, 2]}`` -> ``{"a.b": 1, "c": "[1, 2]"}`` (lists as JSON)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, list | tuple):
            out[key] = json.dumps(v)
        else:
            out[key] = v
    return out


def _short_id(obj: Any) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:10]


def variant_config(metrics: dict[str, Any]) -> dict[str, Any]:
    """The config that defines a run's variant (table row): all but seed, output, dataset;
    for estimators that use no particles, also without the particle settings."""
    cfg = {k: v for k, v in metrics.get("config", {}).items() if k not in _NOT_VARIANT}
    if metrics.get("particles") is None:
        cfg = {k: v for k, v in cfg.items() if k not in _PARTICLE_KEYS}
    return cfg


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's, where installed


def _read_overrides(run_dir: Path) -> list[str] | None:
    path = run_dir / ".hydra" / "overrides.yaml"
    try:
        data = yaml.load(path.read_text(), Loader=_YAML_LOADER)
    except (OSError, yaml.YAMLError):
        return None
    return [str(x) for x in data] if isinstance(data, list) else None


@dataclass(frozen=True)
class Collected:
    """Finished runs (one row each) and the run directories without a finished run."""

    runs: pd.DataFrame
    unfinished: list[str] = field(default_factory=list)


def iter_run_dirs(root: Path) -> Iterator[tuple[Path, dict[str, Any] | None]]:
    """Every run directory under ``root``, sorted, with its finished run's ``metrics.json``
    (None if it holds no finished run): one walk of the tree, each file read once.

    A run directory holds ``metrics.json``, ``failed.json`` or ``.hydra/overrides.yaml``.
    Hidden folders (``.batches``: the jobs of a batched sweep; ``.submitit``) hold no runs.
    """
    for dirpath, dirnames, filenames in os.walk(root):
        job = ".hydra" in dirnames and os.path.isfile(
            os.path.join(dirpath, ".hydra", "overrides.yaml")
        )
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        if METRICS_FILE in filenames:
            yield Path(dirpath), finished_metrics(dirpath)
        elif job or FAILED_FILE in filenames:
            yield Path(dirpath), None


def find_runs(root: Path) -> tuple[list[Path], list[Path]]:
    """Finished run directories under ``root`` and run directories without one."""
    finished: list[Path] = []
    unfinished: list[Path] = []
    for d, m in iter_run_dirs(root):
        (finished if m is not None else unfinished).append(d)
    return finished, unfinished


def collect_runs(root: str | Path) -> Collected:
    """Every finished run under ``root`` as one table row; raises :class:`ReportError` if
    ``root`` is missing or holds none.

    It streams over the run directories: each run keeps its own values (metrics, seed,
    ``output.*``, overrides: a few hundred bytes), and the rest of its flattened config is
    kept once per distinct config and joined into the ``config.*`` columns at the end, so the
    memory grows with the tables' rows and the runs' values, not with the configs' size.
    """
    base = Path(root)
    if not base.is_dir():
        raise ReportError(f"no such sweep directory: {base}")
    rows: list[dict[str, Any]] = []
    shared: dict[str, dict[str, Any]] = {}  # flattened config (seed, output aside) by its id
    ids: dict[str, str] = {}  # its JSON text -> id
    order: dict[str, None] = {}  # config columns in the order they first appear
    unfinished: list[str] = []
    for d, m in iter_run_dirs(base):
        rel = d.relative_to(base).as_posix() or "."
        if m is None:
            unfinished.append(rel)
            continue
        row: dict[str, Any] = {"run_dir": rel}
        row.update({k: v for k, v in m.items() if k not in ("config", "complete") and _scalar(v)})
        row["models"] = f"{m.get('motion', '?')} / {m.get('measurement', '?')}"
        cfg = m.get("config", {})
        row["variant"] = _short_id(variant_config(m))
        row["dataset_id"] = _short_id(cfg.get("dataset"))
        overrides = _read_overrides(d)
        row["overrides"] = json.dumps(overrides) if overrides is not None else None
        flat = flatten(cfg)
        rest = {}
        for k, v in flat.items():
            order.setdefault(k)
            if k == "seed" or k.startswith("output."):
                row[f"config.{k}"] = v
            else:
                rest[k] = v
        text = json.dumps(rest, sort_keys=True, default=str)
        cid = ids.get(text)
        if cid is None:
            cid = ids[text] = str(len(ids))
            shared[cid] = rest
        row["_config_id"] = cid
        rows.append(row)
    if not rows:
        raise ReportError(f"no finished runs (a complete {METRICS_FILE}) under {base}")
    df = pd.DataFrame(rows)
    configs = pd.DataFrame.from_dict(shared, orient="index")
    configs.columns = [f"config.{c}" for c in configs.columns]
    df = df.join(configs, on="_config_id").drop(columns="_config_id")
    first = [c for c in df.columns if not c.startswith("config.")]
    df = df[first + [f"config.{k}" for k in order if f"config.{k}" in df.columns]]
    if "particles" in df:
        df["particles"] = df["particles"].astype("Int64")
    return Collected(runs=df, unfinished=unfinished)


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, str | int | float | bool)


# -- the comparison table ---------------------------------------------------------------------


def _varying_unexplained(df: pd.DataFrame, describe: Sequence[str]) -> list[str]:
    """Config columns that differ between variants of ``df`` and are not implied by the
    ``describe`` columns (e.g. ``config.resample_threshold`` swept beside particles)."""
    cols = [
        c
        for c in df.columns
        if c.startswith("config.") and not c.startswith(tuple(f"config.{k}" for k in _NOT_VARIANT))
    ]
    out = []
    by_variant = df.drop_duplicates("variant")
    desc = by_variant[list(describe)].apply(lambda r: "|".join(map(_text, r)), axis=1)
    for c in cols:
        col = by_variant[c].map(_text)
        if col.nunique(dropna=False) <= 1:
            continue
        if any(col[desc == key].nunique(dropna=False) > 1 for key in desc.unique()):
            out.append(c)
    return out


def _variant_other(row: pd.Series, keys: Sequence[str]) -> str:
    parts = []
    for c in keys:
        v = row.get(c)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        parts.append(f"{c.removeprefix('config.')}={v}")
    return ", ".join(parts)


def dedupe_seeds(df: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """One run per (variant, dataset, seed): duplicates arise when an estimator ignores a swept
    key (an EKF run at particles=10 and at 100 is the same run). Returns the kept rows and how
    many duplicates were dropped, so a CI never counts one run twice."""
    keep = df.drop_duplicates(["dataset_id", "variant", "seed"], keep="first")
    return keep, len(df) - len(keep)


def comparison_table(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per variant of one dataset's runs: the describing columns, ``other`` (unexplained config
    differences), ``seeds`` and mean/lo/hi/n of every :data:`TABLE_METRICS` metric."""
    d = df.copy()
    for c in DESCRIBE:
        if c not in d:
            d[c] = None
    other_keys = _varying_unexplained(d, DESCRIBE)
    d["other"] = d.apply(lambda r: _variant_other(r, other_keys), axis=1)
    metrics = [m for m, _, _ in TABLE_METRICS]
    for m in metrics:
        if m not in d:
            d[m] = np.nan
        d[m] = pd.to_numeric(d[m], errors="coerce")
    table = ci_table(d, [*DESCRIBE, "other", "variant"], metrics, confidence)
    groups = dict(list(d.groupby("variant", sort=False)))
    table["seeds"] = [sorted(int(x) for x in groups[v]["seed"]) for v in table["variant"]]
    table["identical_seeds"] = [_identical_results(groups[v]) for v in table["variant"]]
    order = ["estimator", "resampler", "extractor", "models", "other", "start", "particles"]
    return table.sort_values(order, na_position="last", kind="stable").reset_index(drop=True)


#: Metrics that are results of the estimate (not timings): equal over seeds = deterministic.
RESULT_METRICS = ("path_rmse", "ate_rmse", "rpe_dist_trans_rmse", "nees_in_bounds")


def _identical_results(runs: pd.DataFrame) -> bool:
    """Whether several seeds gave exactly the same results (a deterministic estimator, such
    as a Kalman filter: its "seeds" repeat one run, and an interval over them means nothing)."""
    if len(runs) < 2:
        return False
    cols = [runs[m].dropna() for m in RESULT_METRICS if m in runs]
    return all(c.nunique() <= 1 for c in cols) and any(len(c) for c in cols)


def format_table(table: pd.DataFrame) -> pd.DataFrame:
    """The comparison table as strings: ``mean [lo, hi]`` cells, ``—`` where not applicable;
    rows whose seeds gave identical results show the value once (``all N seeds equal``)."""
    out = pd.DataFrame({"#": range(1, len(table) + 1)})
    for c in DESCRIBE:
        out[c] = [("—" if _missing(v) else str(v)) for v in table[c]]
    if table["other"].astype(bool).any():
        out["other settings"] = table["other"].tolist()
    out["seeds"] = table["runs"].tolist()
    same = table["identical_seeds"] if "identical_seeds" in table else [False] * len(table)
    for m, heading, digits in TABLE_METRICS:
        cells = []
        for a, b, c, n, eq in zip(
            table[f"{m}_mean"],
            table[f"{m}_lo"],
            table[f"{m}_hi"],
            table[f"{m}_n"],
            same,
            strict=True,
        ):
            if eq and m in RESULT_METRICS and math.isfinite(a):
                cells.append(f"{a:.{digits}f} (all {n} seeds equal)")
            else:
                cells.append(format_ci(a, b, c, digits, n=int(n)))
        out[heading] = cells
    return out


def _missing(v: Any) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def _text(v: Any) -> str:
    """A value as text for comparisons; every kind of missing value is the same text."""
    return "∅" if _missing(v) else str(v)


# -- rerun commands ---------------------------------------------------------------------------


def _sweep_value(values: list[str]) -> str:
    ints = []
    for v in values:
        try:
            ints.append(int(v))
        except ValueError:
            return ",".join(values)
    ints = sorted(set(ints))
    if len(ints) > 2 and ints == list(range(ints[0], ints[-1] + 1)):
        return f"range({ints[0]},{ints[-1] + 1})" if ints[0] else f"range({ints[-1] + 1})"
    return ",".join(str(i) for i in ints)


def rerun_command(
    override_lists: Sequence[Sequence[str] | None], drop: Sequence[str] = ()
) -> str | None:
    """One command that reruns a set of runs from their Hydra overrides: a single run, or a
    multirun (``-m``) over the keys whose values differ (usually ``seed``). Overrides of the
    keys in ``drop`` (and their subkeys) are left out."""
    if not override_lists or any(o is None for o in override_lists):
        return None
    values: dict[str, list[str]] = {}
    for ovs in override_lists:
        assert ovs is not None
        for ov in ovs:
            key, sep, val = ov.partition("=")
            bare = key.lstrip("+~")
            if not sep or any(bare == k or bare.startswith(f"{k}.") for k in drop):
                continue
            values.setdefault(key, [])
            if val not in values[key]:
                values[key].append(val)
    multi = any(len(v) > 1 for v in values.values())
    args = []
    for key, vals in values.items():
        val = _sweep_value(vals) if len(vals) > 1 else vals[0]
        args.append(shlex.quote(f"{key}={val}"))
    return " ".join(["python", "-m", "eval", *(["-m"] if multi else []), *args])


# -- figures ----------------------------------------------------------------------------------


def _family_label(row: pd.Series, parts: Sequence[str]) -> str:
    bits = [str(row[p]) for p in parts if not _missing(row[p])]
    if row.get("other"):
        bits.append(str(row["other"]))
    return ", ".join(bits)


def fig6_curves(
    table: pd.DataFrame, metric: str = "path_rmse"
) -> tuple[list[rf.Curve], list[rf.Reference]]:
    """Fig. 6 from a :func:`comparison_table`: one curve per particle-filter family and start
    (particles on x), and horizontal references for estimators without particles."""
    pf = table[table["particles"].notna()]
    fam_parts = ["estimator", "resampler", "extractor", "models"]
    families = pf.apply(lambda r: _family_label(r, fam_parts), axis=1) if len(pf) else pd.Series()
    fam_names = list(dict.fromkeys(families))
    curves = []
    for i, fam in enumerate(fam_names):
        for start in sorted(pf["start"].dropna().unique()):
            sel = pf[(families == fam) & (pf["start"] == start)].sort_values("particles")
            if len(sel) < 2:
                continue
            single = len(fam_names) == 1
            curves.append(
                rf.Curve(
                    label=(
                        f"{sel['estimator'].iloc[0]}, {start} start"
                        if single
                        else f"{fam}, {start} start"
                    ),
                    x=sel["particles"].to_numpy(dtype=float),
                    mean=sel[f"{metric}_mean"].to_numpy(dtype=float),
                    lo=sel[f"{metric}_lo"].to_numpy(dtype=float),
                    hi=sel[f"{metric}_hi"].to_numpy(dtype=float),
                    color=rf.START_COLORS.get(start) if single else rf.color_for("", i),
                    style=rf.START_STYLES.get(start, "-"),
                )
            )
    refs: list[rf.Reference] = []
    for _, r in table[table["particles"].isna()].iterrows():
        label = f"{r['estimator']}, {r['start']} start" + (f", {r['other']}" if r["other"] else "")
        refs.append(
            rf.Reference(
                label=label,
                mean=float(r[f"{metric}_mean"]),
                lo=float(r[f"{metric}_lo"]),
                hi=float(r[f"{metric}_hi"]),
                color=rf.color_for(str(r["estimator"]), len(refs) + 5),
                style=rf.REF_STYLES.get(str(r["start"]), ":"),
            )
        )
    return curves, refs


def _describe_run(r: pd.Series) -> str:
    bits = [str(r["estimator"])]
    if not _missing(r.get("particles")):
        bits.append(f"{r['particles']} particles")
    bits += [f"{r['start']} start", f"seed {r['seed']}"]
    return ", ".join(bits)


#: The error a dataset's figures rank and plot by: (metrics key, steps.csv error column, name).
PRIMARY = (
    ("path_rmse", "path_error", "path RMSE"),
    ("ate_rmse", "ate_error", "ATE RMSE"),
)


def primary_metric(runs: pd.DataFrame) -> tuple[str, str, str] | None:
    """Path RMSE where the dataset has an expected path, else ATE RMSE (ground truth), else
    None (a dataset with neither: no error figures)."""
    for key, col, name in PRIMARY:
        if key in runs and pd.to_numeric(runs[key], errors="coerce").notna().any():
            return key, col, name
    return None


def median_runs(runs: pd.DataFrame, table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """For each estimator, the median-seed run (by ``metric``) of its best variant: the run a
    reader should expect, not the luckiest seed. With an even number of seeds, the lower of
    the two middle runs; ties go to the lower seed."""
    best = best_variants(table, metric).drop_duplicates("estimator", keep="first")
    picked = []
    for variant in best["variant"]:
        sel = runs[runs["variant"] == variant].assign(
            _v=lambda d: pd.to_numeric(d[metric], errors="coerce")
        )
        sel = sel[sel["_v"].notna()].sort_values(["_v", "seed"], kind="stable")
        if len(sel):
            picked.append(sel.iloc[(len(sel) - 1) // 2])
    if not picked:
        return runs.iloc[:0]
    return pd.DataFrame(picked).drop(columns="_v").sort_values("estimator", kind="stable")


# -- the document -----------------------------------------------------------------------------


@dataclass
class Doc:
    """A report as a list of blocks, rendered to Markdown and to self-contained HTML."""

    title: str
    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(("h", (level, text)))

    def para(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, df: pd.DataFrame) -> None:
        self.blocks.append(("table", df))

    def code(self, text: str, lang: str = "") -> None:
        self.blocks.append(("code", (lang, text)))

    def figure(self, rel_path: str, png: bytes, caption: str) -> None:
        self.blocks.append(("fig", (rel_path, png, caption)))

    def to_markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for kind, val in self.blocks:
            if kind == "h":
                out += ["#" * val[0] + " " + val[1], ""]
            elif kind == "p":
                out += [val, ""]
            elif kind == "code":
                out += [f"```{val[0]}", val[1].rstrip("\n"), "```", ""]
            elif kind == "fig":
                out += [f"![{val[2]}]({val[0]})", "", f"*{val[2]}*", ""]
            elif kind == "table":
                out += [_md_table(val), ""]
        return "\n".join(out)

    def to_html(self) -> str:
        body = [f"<h1>{html.escape(self.title)}</h1>"]
        for kind, val in self.blocks:
            if kind == "h":
                body.append(f"<h{val[0]}>{html.escape(val[1])}</h{val[0]}>")
            elif kind == "p":
                body.append(f"<p>{_inline_html(val)}</p>")
            elif kind == "code":
                body.append(f"<pre><code>{html.escape(val[1])}</code></pre>")
            elif kind == "fig":
                b64 = base64.b64encode(val[1]).decode("ascii")
                body.append(
                    f'<figure><img src="data:image/png;base64,{b64}" alt="{html.escape(val[2])}">'
                    f"<figcaption>{html.escape(val[2])}</figcaption></figure>"
                )
            elif kind == "table":
                body.append(val.to_html(index=False, escape=True, border=0, classes="results"))
        return _HTML_PAGE.format(title=html.escape(self.title), body="\n".join(body))


def _md_cell(v: Any) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def _md_table(df: pd.DataFrame) -> str:
    head = "| " + " | ".join(_md_cell(c) for c in df.columns) + " |"
    sep = "| " + " | ".join("---" for _ in df.columns) + " |"
    rows = ["| " + " | ".join(_md_cell(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join([head, sep, *rows])


def _inline_html(text: str) -> str:
    parts = text.split("`")
    return "".join(
        f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p) for i, p in enumerate(parts)
    )


_HTML_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }}
table.results {{ border-collapse: collapse; font-size: 0.85em; margin: 1em 0; }}
table.results th, table.results td {{ border-bottom: 1px solid #ddd; padding: 0.3em 0.6em;
       text-align: left; white-space: nowrap; }}
table.results th {{ background: #f4f4f4; }}
pre {{ background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }}
code {{ background: #f6f6f6; padding: 0 0.2em; }}
figure {{ margin: 1.5em 0; }} figure img {{ max-width: 100%; width: 900px; }}
figcaption {{ font-size: 0.9em; color: #555; }}
</style></head><body>
{body}
</body></html>
"""


# -- the report -------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReportPaths:
    csv: Path
    markdown: Path
    html: Path
    n_runs: int


def _dataset_title(runs: pd.DataFrame, all_runs: pd.DataFrame) -> str:
    name = str(runs["dataset"].iloc[0]) if "dataset" in runs else "dataset"
    same_name = all_runs[all_runs["dataset"] == name]["dataset_id"].nunique() > 1
    if not same_name:
        return name
    cols = [c for c in runs.columns if c.startswith("config.dataset.")]
    varying = [c for c in cols if all_runs[c].map(_text).nunique() > 1]
    desc = ", ".join(f"{c.removeprefix('config.')}={runs[c].iloc[0]}" for c in varying)
    return f"{name} ({desc})"


def _common_config(runs: pd.DataFrame) -> dict[str, Any]:
    out = {}
    for c in runs.columns:
        if not c.startswith("config.") or c.startswith(("config.seed", "config.output")):
            continue
        vals = runs[c].map(_text).unique()
        if len(vals) == 1 and runs[c].notna().all():
            out[c.removeprefix("config.")] = runs[c].iloc[0]
    return out


def _to_builtin(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, str) and v[:1] == "[":
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


def build_report(
    sweep_dir: str | Path, *, figures_dir: Path | None = None
) -> tuple[Doc, Collected]:
    """The report of every finished run under ``sweep_dir`` (figures written to
    ``figures_dir``, default ``SWEEP_DIR/report_figures``)."""
    base = Path(sweep_dir)
    col = collect_runs(base)
    fig_dir = figures_dir or base / FIGURES_DIR
    runs_all, n_dupes = dedupe_seeds(col.runs)
    doc = Doc(title=f"Comparison report: {base.resolve().name}")
    when = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    doc.para(
        f"{len(col.runs)} finished runs under `{base}` (written {when}); every number below is "
        f"read from their saved results (`results.csv` has one row per run)."
    )
    failures = {u: load_failure(base / u) for u in col.unfinished}
    failed = {u: f for u, f in failures.items() if f is not None}
    other = [u for u in col.unfinished if u not in failed]
    if other:
        shown = ", ".join(f"`{u}`" for u in other[:10])
        more = f" and {len(other) - 10} more" if len(other) > 10 else ""
        doc.para(
            f"{len(other)} run directories hold no finished run and are left out "
            f"(interrupted; rerun the sweep to complete them): {shown}{more}."
        )
    if failed:
        doc.heading("Failed runs")
        doc.para(
            f"{len(failed)} runs failed and are left out of every table and figure; each "
            f"directory's `{FAILED_FILE}` holds the error (and the traceback of an exception). "
            "Repeating the sweep's command retries only these (and any unfinished ones)."
        )
        doc.table(
            pd.DataFrame(
                {
                    "run": list(failed),
                    "kind": [str(f.get("kind", "")) for f in failed.values()],
                    "error": [str(f.get("error", "")) for f in failed.values()],
                }
            )
        )
    if n_dupes:
        doc.para(
            f"{n_dupes} runs repeat another run's config and seed (an estimator without "
            "particles run at several particle counts, or the same run in two directories) "
            "and are counted once."
        )
    doc.para(
        "Cells are the mean over seeds with its 95% confidence interval `[lo, hi]`, made to fit "
        "the metric: errors and times (nonnegative, skewed) get a BCa bootstrap of the mean, "
        "which never leaves the range of the values (at least 3 seeds; `(n=2)`: too few for an "
        "interval); fractions (NEES in bounds) get a Wilson score interval at the effective "
        "number of steps (Kish's, from the spread between seeds), which never leaves [0, 1]; "
        "`(n=1)`: a single seed, no interval. "
        "Path RMSE: distance to the expected path; ATE RMSE: distance to ground truth "
        "(— without it); RPE per window: the translation error of the relative motion over "
        "each window of `evaluation.rpe_distance` metres along the truth (drift, blind to an "
        "offset carried from the past); NEES in 95% bounds: the fraction of steps whose "
        "position NEES lies inside the two-sided 95% chi-square(2) bounds [0.051, 7.38] (0.95 "
        "for a consistent filter); filter time: estimator time per run, excluding I/O. The "
        "intervals cover the estimators' own randomness (their seeds) on each fixed dataset, "
        "not variation between datasets. `(all N seeds equal)`: the seeds gave identical "
        "results (a deterministic estimator such as a Kalman filter), so the value is that of "
        "one run and no interval is given. Filter times are measured as the runs ran, in "
        "parallel with each other and whatever else the machine did: compare them within one "
        "sweep only (speed is measured by the benchmarks). The definitions and equations are "
        "in docs/explanation/statistics.md."
    )
    for ds_i, (_ds_id, runs) in enumerate(runs_all.groupby("dataset_id", sort=False)):
        _dataset_section(doc, runs, runs_all, fig_dir, ds_i, base)
    return doc, col


def _dataset_section(
    doc: Doc, runs: pd.DataFrame, all_runs: pd.DataFrame, fig_dir: Path, ds_i: int, base: Path
) -> None:
    title = _dataset_title(runs, all_runs)
    doc.heading(f"Dataset: {title}")
    table = comparison_table(runs)
    doc.heading("Comparison", 3)
    doc.table(format_table(table))
    tag = f"ds{ds_i + 1}"
    primary = primary_metric(runs)
    if primary is None:
        doc.para("This dataset has neither an expected path nor ground truth: no error figures.")
    else:
        _paired_comparisons(doc, runs, table, primary)
        _error_figures(doc, runs, table, base, fig_dir, tag, title, primary)
    _configurations(doc, runs, table)


def _error_figures(
    doc: Doc,
    runs: pd.DataFrame,
    table: pd.DataFrame,
    base: Path,
    fig_dir: Path,
    tag: str,
    title: str,
    primary: tuple[str, str, str],
) -> None:
    metric, err_col, name = primary
    curves, refs = fig6_curves(table, metric)
    if curves:
        fig, ax = rf.new_figure(8.0, 4.8)
        rf.plot_particles_vs_rmse(ax, curves, refs, ylabel=f"{name} [m]")
        ax.set_title(f"Particles vs {name} on {title} (mean and 95% CI over seeds)", fontsize=10)
        rel = f"{FIGURES_DIR}/{tag}_particles_vs_rmse.png"
        png = rf.save_png(fig, fig_dir / Path(rel).name)
        doc.heading(f"Particles against {name} (the report's Fig. 6)", 3)
        doc.figure(rel, png, f"Number of particles against {name}, mean over seeds with 95% CI")

    median = median_runs(runs, table, metric)
    if len(median):
        tracks, first = [], None
        for i, (_, r) in enumerate(median.iterrows()):
            res = load_run(base / r["run_dir"])
            first = first or res
            n_seeds = int((runs["variant"] == r["variant"]).sum())
            tracks.append(
                rf.Track(
                    label=(
                        f"{_describe_run(r)} (median of {n_seeds}): {name} {float(r[metric]):.3f} m"
                    ),
                    xy=res.arrays["means"][:, :2],
                    color=rf.color_for(str(r["estimator"]), i),
                    lw=max(2.8 - 0.7 * i, 1.0),  # earlier, wider: overlapping tracks stay visible
                )
            )
        assert first is not None
        a = first.arrays
        fig, ax = rf.new_figure(7.5, 8.0)
        rf.plot_tracks(
            ax,
            tracks,
            expected_path=a.get("expected_path"),
            gps=a.get("gps"),
            truth=a.get("truth"),
            landmarks=a.get("landmarks"),
        )
        ax.set_title(f"Median-seed run of each estimator on {title}", fontsize=10)
        rel = f"{FIGURES_DIR}/{tag}_median_trajectories.png"
        png = rf.save_png(fig, fig_dir / Path(rel).name)
        doc.heading("Trajectories of the median seed of each estimator", 3)
        doc.figure(
            rel,
            png,
            f"Median-seed run (by {name}) of each estimator's best variant, over the "
            "references it has",
        )
        _median_diagnostics(doc, median, base, fig_dir, tag)

    curves_t = _running_curves(runs, table, base, metric, err_col)
    if curves_t:
        fig, ax = rf.new_figure(8.0, 4.5)
        rf.plot_running(ax, curves_t, ylabel=f"running {name} [m]")
        ax.set_title(f"Running {name} (eq. 6) on {title}", fontsize=10)
        rel = f"{FIGURES_DIR}/{tag}_running_rmse.png"
        png = rf.save_png(fig, fig_dir / Path(rel).name)
        doc.heading("Running RMSE over time", 3)
        caption = (
            f"Running {name} of the best variant (lowest mean {name}) of each estimator "
            "and start: mean over seeds with 95% CI"
        )
        doc.figure(rel, png, caption)


#: Metrics the paired comparisons test (lower is better): (key, name, unit).
PAIRED_METRICS: tuple[tuple[str, str, str], ...] = (
    ("heading_rmse", "heading RMSE", "rad"),
    ("rpe_dist_trans_rmse", "RPE per window (translation)", "m"),
)


def best_variants(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """The row of each estimator and start with the lowest mean ``metric`` in a
    :func:`comparison_table`."""
    col = f"{metric}_mean"
    ok = table[pd.to_numeric(table[col], errors="coerce").notna()]
    if not len(ok):
        return ok
    ok = ok.sort_values(col, kind="stable")
    return ok.drop_duplicates(["estimator", "start"], keep="first")


def _paired_comparisons(
    doc: Doc, runs: pd.DataFrame, table: pd.DataFrame, primary: tuple[str, str, str]
) -> None:
    """Which estimator is better on which metric, over the same seeds (Wilcoxon signed-rank)."""
    metric, _col, name = primary
    best = best_variants(table, metric)
    lines: list[str] = []
    cells: list[dict[str, Any]] = []
    for start, rows in best.groupby("start", sort=True):
        if rows["estimator"].nunique() < 2:
            continue
        label = {v: str(e) for v, e in zip(rows["variant"], rows["estimator"], strict=True)}
        sub = runs[runs["variant"].isin(label)].copy()
        sub["_group"] = sub["variant"].map(label)
        for key, mname, unit in ((metric, name, "m"), *PAIRED_METRICS):
            if key not in sub or pd.to_numeric(sub[key], errors="coerce").notna().sum() == 0:
                continue
            sentence, cmp = ranking(sub, "_group", key, mname)
            lines.append(f"{start} start. {sentence}")
            lines += [verdict(r, mname, unit) for _, r in cmp.iterrows()]
            cells += [{"start": start, **c} for c in comparison_rows(cmp, mname, unit)]
    if not lines:
        return
    doc.heading("Which estimator is better (paired over seeds)", 3)
    doc.para(
        "Each estimator's best variant (lowest mean "
        f"{name}) against the others over the runs they share (same dataset, same seed): the "
        "median of the paired differences with its distribution-free interval (order "
        "statistics; its actual coverage in brackets) and the two-sided Wilcoxon signed-rank "
        "test, Holm-adjusted over the pairs of a metric. Lower is better on every metric here. "
        "A deterministic filter's repeated seeds count once."
    )
    doc.table(pd.DataFrame(cells))
    for line in lines:
        doc.para(line)


def _median_diagnostics(
    doc: Doc, median: pd.DataFrame, base: Path, fig_dir: Path, tag: str
) -> None:
    """The diagnostics figure (eval/diagnostics.py) of each estimator's median-seed run."""
    from eval.diagnostics import diagnostics_figure

    doc.heading("Diagnostics of the median seed of each estimator", 3)
    for _, r in median.iterrows():
        fig = diagnostics_figure(load_run(base / r["run_dir"]))
        rel = f"{FIGURES_DIR}/{tag}_diagnostics_{r['estimator']}.png"
        png = rf.save_png(fig, fig_dir / Path(rel).name)
        doc.figure(
            rel,
            png,
            f"{_describe_run(r)}: errors with ±2σ bands, NEES and NIS against their 95% "
            "bounds, ESS and resampling",
        )


def _configurations(doc: Doc, runs: pd.DataFrame, table: pd.DataFrame) -> None:
    doc.heading("Configurations and rerun commands", 3)
    common = _common_config(runs)
    doc.para(
        "Settings shared by every row of this table (the full config of each run is in its "
        "`metrics.json` and in `results.csv`):"
    )
    doc.code(yaml.safe_dump({k: _to_builtin(v) for k, v in common.items()}, sort_keys=True), "yaml")
    lines = []
    ignored = tuple(f"config.{k}" for k in _PARTICLE_KEYS)
    for i, (_, row) in enumerate(table.iterrows()):
        sel = runs[runs["variant"] == row["variant"]]
        diffs = {
            c.removeprefix("config."): _to_builtin(sel[c].iloc[0])
            for c in sel.columns
            if c.startswith("config.")
            and c.removeprefix("config.") not in common
            and not c.startswith(("config.seed", "config.output"))
            and not _missing(sel[c].iloc[0])
            and not (_missing(row["particles"]) and c.startswith(ignored))
        }
        cmd = rerun_command(
            [json.loads(o) if isinstance(o, str) else None for o in sel["overrides"]],
            drop=_PARTICLE_KEYS if _missing(row["particles"]) else (),
        )
        seeds = ",".join(str(s) for s in row["seeds"])
        what = ", ".join(f"{k}={v}" for k, v in diffs.items()) or "(the shared settings)"
        lines.append(f"# row {i + 1}: {what}; seeds {seeds}")
        missing = f"{sel['run_dir'].iloc[0]}/metrics.json"
        lines.append(cmd or f"# (no .hydra/overrides.yaml saved: its config is in {missing})")
    doc.code("\n".join(lines), "sh")


def _running_curves(
    runs: pd.DataFrame,
    table: pd.DataFrame,
    base: Path,
    metric: str = "path_rmse",
    err_col: str = "path_error",
) -> list[rf.Curve]:
    curves = []
    for i, (est, sub) in enumerate(table.groupby("estimator", sort=True)):
        for start, sub2 in sub.groupby("start", sort=True):
            if sub2[f"{metric}_mean"].notna().sum() == 0:
                continue
            best = sub2.sort_values(f"{metric}_mean").iloc[0]
            sel = runs[runs["variant"] == best["variant"]]
            series, t = [], None
            for d in sel["run_dir"]:
                steps = pd.read_csv(base / d / STEPS_FILE, usecols=["t", err_col])
                series.append(metrics.running_rmse(steps[err_col].to_numpy()))
                t = steps["t"].to_numpy() if t is None or len(steps) < len(t) else t
            if not series or t is None:
                continue
            mean, lo, hi = rf.band_over_runs(series)
            n = len(mean)
            what = str(est)
            if not _missing(best["particles"]):
                what += f" ({best['particles']} particles)"
            curves.append(
                rf.Curve(
                    label=f"{what}, {start} start, {len(series)} seeds",
                    x=t[:n] - t[0],
                    mean=mean,
                    lo=lo,
                    hi=hi,
                    color=rf.color_for(str(est), i),
                    style=rf.START_STYLES.get(str(start), "-"),
                    lw=max(2.8 - 0.7 * i, 1.0),
                )
            )
    return curves


def write_report(sweep_dir: str | Path) -> ReportPaths:
    """Write ``results.csv``, ``report.md`` (+ ``report_figures/``) and ``report.html``."""
    base = Path(sweep_dir)
    doc, col = build_report(base)
    csv_path, md_path, html_path = base / RESULTS_CSV, base / REPORT_MD, base / REPORT_HTML
    atomic_write_text(csv_path, col.runs.to_csv(index=False))
    atomic_write_text(md_path, doc.to_markdown())
    atomic_write_text(html_path, doc.to_html())
    return ReportPaths(csv=csv_path, markdown=md_path, html=html_path, n_runs=len(col.runs))


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(
        prog="python -m eval.report",
        description="Comparison report (results.csv, report.md, report.html) of saved runs.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  python -m eval.report outputs/sweeps/fig6     # a sweep (written after it anyway)\n"
        "  python -m eval.report outputs/runs            # every single run so far\n"
        "\nIt reads saved results only and never re-runs a filter.\n"
        "exit codes: 0 report written, 2 bad directory (missing, or no finished run in it)",
    )
    parser.add_argument("sweep_dir", type=Path, help="a sweep directory (or any tree of runs)")
    args = parser.parse_args(argv)
    try:
        paths = write_report(args.sweep_dir)
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    runs = "run" if paths.n_runs == 1 else "runs"
    print(f"report of {paths.n_runs} {runs}: {paths.html}\n  {paths.markdown}\n  {paths.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
