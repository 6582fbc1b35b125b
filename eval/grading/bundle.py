"""Build a Gradescope autograder bundle: ``python -m eval.grading.bundle rubric=R out=FILE.zip``.

The zip has what Gradescope's autograder specification asks for at its top level
(https://gradescope-autograders.readthedocs.io/en/latest/specs/):

* ``setup.sh``: run once when Gradescope builds the image (Ubuntu, as root): installs a
  Python >= 3.11 and bubblewrap with apt, makes a virtual environment ``/autograder/venv`` and
  installs the project into it (its dependencies from PyPI);
* ``run_autograder``: run for every submission: grades ``/autograder/submission`` (a ``.py``
  file, a ``.ipynb`` notebook or a package, as for ``python -m eval.grade``) on **every** test
  of the rubric (Gradescope shows each test when its ``visibility`` says) into
  ``/autograder/results/results.json``, with :mod:`eval.grading.autograder`;
* ``pfcompare/``: the project (code, configs, the bundled default dataset, the templates);
* ``rubric.yaml`` and ``data/``: the rubric, with each data file or folder a test reads copied
  under ``data/`` and its path made relative.

``PFCOMPARE_AUTOGRADER_ROOT`` replaces ``/autograder`` in both scripts (to try a bundle on a
simulated tree), ``PFCOMPARE_PYTHON`` the interpreter ``run_autograder`` uses. Options:
``rubric=`` (default ``default``), ``out=`` (the zip to write, required). Bad options: one line
on stderr, exit code 2. The zip's entries have fixed times, so the same project and rubric
give the same bytes.
"""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

import yaml

from eval.grading.packaging import copy_project, parse_options, portable_rubric, run_main
from eval.grading.rubric import load_rubric

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder image.
set -euo pipefail
ROOT="${PFCOMPARE_AUTOGRADER_ROOT:-/autograder}"
SRC="$ROOT/source"
export DEBIAN_FRONTEND=noninteractive
apt-get update
apt-get install -y --no-install-recommends bubblewrap ca-certificates
PY=""
for candidate in python3.13 python3.12 python3.11; do
    if command -v "$candidate" >/dev/null 2>&1; then PY="$candidate"; break; fi
done
if [ -z "$PY" ]; then
    apt-get install -y --no-install-recommends python3.11 python3.11-venv
    PY=python3.11
fi
"$PY" -m venv --help >/dev/null 2>&1 || apt-get install -y --no-install-recommends "$PY-venv"
"$PY" -m venv "$ROOT/venv"
"$ROOT/venv/bin/python" -m pip install --upgrade pip
"$ROOT/venv/bin/python" -m pip install "$SRC/pfcompare"
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission: /autograder/submission is graded into
# /autograder/results/results.json (written even when the submission is broken).
set -u
ROOT="${PFCOMPARE_AUTOGRADER_ROOT:-/autograder}"
SRC="$ROOT/source"
PY="${PFCOMPARE_PYTHON:-$ROOT/venv/bin/python}"
export PYTHONPATH="$SRC/pfcompare"
export MPLBACKEND=Agg
cd "$SRC/pfcompare" || exit 1
exec "$PY" -m eval.grading.autograder root="$ROOT" rubric="$SRC/rubric.yaml"
"""

#: A fixed time for every entry of the zip (reproducible bytes).
ZIP_TIME = (2020, 1, 1, 0, 0, 0)


def _add(zf: zipfile.ZipFile, name: str, data: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=ZIP_TIME)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = ((0o100755 if executable else 0o100644) & 0xFFFF) << 16
    zf.writestr(info, data)


def build_bundle(rubric_name: str, out: Path) -> list[str]:
    """Write the bundle zip to ``out``; returns its entry names."""
    rubric = load_rubric(rubric_name)
    with tempfile.TemporaryDirectory(prefix="pfc-bundle-") as tmp:
        stage = Path(tmp)
        copy_project(stage / "pfcompare")
        doc = portable_rubric(rubric, stage)
        (stage / "rubric.yaml").write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        files = sorted(p for p in stage.rglob("*") if p.is_file())
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w") as zf:
            _add(zf, "setup.sh", SETUP_SH.encode(), executable=True)
            _add(zf, "run_autograder", RUN_AUTOGRADER.encode(), executable=True)
            for f in files:
                _add(zf, f.relative_to(stage).as_posix(), f.read_bytes())
            names = zf.namelist()
        partial.replace(out)
    return names


def main(argv: list[str]) -> int:
    opts = parse_options(argv, {"rubric": "default", "out": None}, "eval.grading.bundle")
    out = Path(opts["out"]).expanduser()
    if out.suffix != ".zip":
        from eval.grading import GradingError

        raise GradingError(f"eval.grading.bundle: out= must name a .zip file, got {out}")
    names = build_bundle(opts["rubric"], out)
    print(f"wrote {out} ({len(names)} files): upload it as the Gradescope autograder")
    return 0


if __name__ == "__main__":
    run_main(main)
