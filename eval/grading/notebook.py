"""Notebook submissions: a Jupyter ``.ipynb`` file becomes the Python module that is graded.

Recommended import: ``from eval.grading.notebook import notebook_to_module``.

The notebook is read with :mod:`nbformat` (and validated against its schema); its code cells,
in order, are joined into one module. IPython syntax is not Python, so it is dropped, and each
dropped line is reported as a note in the student's results:

* cell magics (a cell whose first line starts with ``%%``): the whole cell;
* line magics (``%matplotlib inline``, ``%timeit f()``) and shell escapes (``!pip install x``,
  ``files = !ls``): the line;
* help requests (``obj?``, ``??obj``): the line.

``from __future__`` imports (allowed at the top of any cell) move to the top of the module.
Everything else runs exactly as written, top to bottom, when the module is imported, so a
notebook that calls its own filter at the end runs it at import time (and the import time
limit applies to it, as to any submission).
"""

from __future__ import annotations

import re
from pathlib import Path

from datasets.atomic import atomic_write_text
from eval.grading import GradingError

#: ``x = !ls`` / ``x = %time f()``: an assignment from IPython syntax.
_ASSIGN_MAGIC = re.compile(r"^[\w.,\s\[\]()]+=\s*[!%]")
_HELP = re.compile(r"^(\?\??[\w.]+|[\w.]+\?\??)$")


def _ipython_line(line: str) -> bool:
    s = line.strip()
    return s.startswith(("%", "!")) or bool(_ASSIGN_MAGIC.match(s)) or bool(_HELP.match(s))


def notebook_source(path: Path) -> tuple[str, list[str]]:
    """The Python source of a notebook's code cells and the notes on what was dropped.

    Raises :class:`~eval.grading.GradingError` (one line) when the file is not a readable,
    valid notebook."""
    import nbformat

    try:
        nb = nbformat.read(str(path), as_version=4)
        nbformat.validate(nb)
    except Exception as exc:  # nbformat raises JSON, schema and reader errors of many kinds
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GradingError(f"{path.name} is not a valid Jupyter notebook ({first[:200]})") from None
    parts: list[str] = []
    notes: list[str] = []
    future: list[str] = []
    number = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        number += 1
        lines = str(cell.source).splitlines()
        if lines and lines[0].lstrip().startswith("%%"):
            magic = lines[0].strip()[:80]
            notes.append(f"code cell {number}: cell magic {magic!r} dropped (the whole cell)")
            continue
        kept = []
        for i, line in enumerate(lines, start=1):
            if _ipython_line(line):
                notes.append(
                    f"code cell {number}, line {i}: IPython syntax {line.strip()[:80]!r} dropped"
                )
                # An indented line keeps its block valid (an ``if`` whose body was a magic).
                indent = line[: len(line) - len(line.lstrip())]
                kept.append(f"{indent}pass  # IPython syntax dropped" if indent else "")
            elif line.startswith("from __future__ import"):
                future.append(line)  # legal at the top of each cell, so at the module's top
                kept.append("")
            else:
                kept.append(line)
        parts.append(f"# --- code cell {number} ---\n" + "\n".join(kept))
    if number == 0:
        raise GradingError(f"{path.name}: the notebook has no code cells")
    head = "".join(f"{line}\n" for line in dict.fromkeys(future))
    return head + "\n\n".join(parts) + "\n", notes


def notebook_to_module(path: Path, dest_dir: Path) -> tuple[Path, list[str]]:
    """Write the notebook's code as ``dest_dir/submission.py``; return it and the notes."""
    source, notes = notebook_source(path)
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / "submission.py"
    head = f"# Code cells of {path.name}, in order (IPython syntax dropped)\n"
    atomic_write_text(target, head + source)
    return target, notes
