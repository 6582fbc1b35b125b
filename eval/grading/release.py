"""Build the student kit: ``python -m eval.grading.release out=DIR [rubric=R]``.

The kit is what students get to write and check a submission locally, and nothing they must
not see:

* ``starter.py`` (``templates/starter.py``) and ``STUDENT.md`` (how to run and submit);
* ``public_rubric.yaml``: the rubric's **visible** tests only (hidden tests, their datasets,
  seeds and thresholds are not in it; nor is the rubric's description, which may tell of
  them), with the data files those tests read under ``data/``;
* ``pfcompare/``: the project to install (``pip install -e pfcompare``), whose
  ``configs/grading/`` holds only the public rubric (as ``default.yaml``, so
  ``python -m eval.grade submission=starter.py`` grades the public tests) and whose
  ``templates/`` holds only the starter: no reference solution;
* ``docs/``: the project's documentation pages (when the checkout has them).

Options: ``out=`` (a folder that does not exist yet or is empty; required), ``rubric=``
(default ``default``). Bad options: one line on stderr, exit code 2.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import yaml

from eval.grading import GradingError
from eval.grading.packaging import copy_project, parse_options, portable_rubric, run_main
from eval.grading.rubric import REPO_ROOT, load_rubric

STARTER = REPO_ROOT / "templates" / "starter.py"
PUBLIC_RUBRIC = "public_rubric.yaml"
#: Rubric keys a kit's public rubric leaves out (they need the reference solution).
KIT_DROPPED_KEYS = ("cpu_budget",)

STUDENT_MD = """# {name}: student kit

This kit has the starter submission, the public tests and the project to run them.

## Set up

```sh
python -m pip install -e pfcompare      # Python >= 3.11
```

## Grade your submission on the public tests

```sh
cd pfcompare
python -m eval.grade submission=../starter.py            # or your .py, .ipynb or folder
```

It prints one line per test (points, the metric value, or why the test failed) and writes
`results.json` and `summary.txt` under `outputs/grading/`. The same rubric is
`public_rubric.yaml` ({n_public} public tests, {public_points:g} of the {max_points:g}
points). The other tests are hidden: other runs of the lab, graded the same way after the
deadline. Every hidden run is new: its trajectory is drawn at grading time, so only your
filter's use of the measurements earns points there.

## What to submit

A `.py` file, a Jupyter notebook (`.ipynb`: its code cells run in order; IPython magics and
shell escapes such as `%matplotlib` or `!pip` are dropped, and the results list each dropped
line) or a folder with `__init__.py`, defining `make_estimator(context)`. `context` gives the
particle budget, the map (`landmarks`, `expected_path`), `dt`, `n_steps`, `mean_speed`
(eq. 2), the start kind and, for a known start only, `start_pose`. Start from `starter.py`;
the interface is documented in `pfcompare/eval/grading/context.py` and
`pfcompare/estimators/base.py`.
"""


def build_kit(rubric_name: str, out: Path) -> list[Path]:
    """Write the kit into ``out`` (created; must not hold anything yet). Returns its files."""
    rubric = load_rubric(rubric_name)
    public = rubric.visible_only()
    if not public.tests:
        raise GradingError(f"{rubric.path}: the rubric has no visible tests to give students")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise GradingError(f"{out}: exists and is not an empty folder; choose a new out=")
    grading = Path("configs") / "grading"

    def skip(rel: Path) -> bool:
        return rel.parent == grading or (rel.parts[0] == "templates" and rel.name != "starter.py")

    with tempfile.TemporaryDirectory(prefix="pfc-kit-") as tmp:
        stage = Path(tmp) / "kit"
        copy_project(stage / "pfcompare", skip=skip)
        # A CPU budget is a multiple of the reference solution's time, and the kit has no
        # reference: the public rubric leaves budgets out (a local run is advisory anyway).
        doc = portable_rubric(rubric, stage, tests=public.tests, drop_keys=KIT_DROPPED_KEYS)
        doc["name"] = f"{rubric.name}-public"
        doc["description"] = f"The public tests of rubric {rubric.name}."
        text = yaml.safe_dump(doc, sort_keys=False)
        (stage / PUBLIC_RUBRIC).write_text(text, encoding="utf-8")
        # The project's own default rubric is the public one, its data paths from there.
        in_project = dict(doc)
        in_project["tests"] = [
            {
                **t,
                "dataset": {
                    k: (f"../../../{v}" if k in ("path", "root") and isinstance(v, str) else v)
                    for k, v in t["dataset"].items()
                },
            }
            for t in doc["tests"]
        ]
        target = stage / "pfcompare" / grading / "default.yaml"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(yaml.safe_dump(in_project, sort_keys=False), encoding="utf-8")
        shutil.copy2(STARTER, stage / "starter.py")
        docs = REPO_ROOT / "docs"
        if docs.is_dir():
            shutil.copytree(docs, stage / "docs", ignore=shutil.ignore_patterns(".*"))
        (stage / "STUDENT.md").write_text(
            STUDENT_MD.format(
                name=rubric.name,
                n_public=len(public.tests),
                public_points=public.max_score,
                max_points=rubric.max_score,
            ),
            encoding="utf-8",
        )
        if out.exists():
            out.rmdir()
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(stage), str(out))
    return sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())


def main(argv: list[str]) -> int:
    opts = parse_options(argv, {"out": None, "rubric": "default"}, "eval.grading.release")
    out = Path(opts["out"]).expanduser().resolve()
    files = build_kit(opts["rubric"], out)
    print(f"wrote the student kit {out} ({len(files)} files; no reference, no hidden tests)")
    return 0


if __name__ == "__main__":
    run_main(main)
