"""The edge of the project: configs, wiring, outputs, reports, benchmarks and grading.

``python -m eval estimator=pf particles=1000`` runs one evaluation (see ``eval/__main__.py``).
Import submodules explicitly (``from eval import metrics``); ``import eval`` would shadow the
builtin ``eval`` in the importing module.
"""

import datasets as _datasets

if not getattr(_datasets, "IS_PFCOMPARE_DATASETS", False):  # pragma: no cover - environment guard
    raise ImportError(
        "the 'datasets' package on sys.path is not this project's (is HuggingFace 'datasets' "
        f"installed and shadowing it? found {getattr(_datasets, '__file__', '?')}); "
        "run from the repository root or reinstall with `pip install -e .`"
    )

#: The distribution's version (``pyproject.toml``), e.g. for citing a result.
from eval.version import __version__

__all__ = ["__version__"]
