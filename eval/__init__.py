"""The edge of the project: configs, wiring, outputs, reports, benchmarks and grading.

``python -m eval estimator=pf particles=1000`` runs one evaluation (see ``eval/__main__.py``).
Import submodules explicitly (``from eval import metrics``); ``import eval`` would shadow the
builtin ``eval`` in the importing module.
"""

from importlib import metadata as _metadata

import datasets as _datasets

try:
    #: The installed distribution's version (``pyproject.toml``), e.g. for citing a result.
    __version__ = _metadata.version("pfcompare")
except _metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

if not getattr(_datasets, "IS_PFCOMPARE_DATASETS", False):  # pragma: no cover - environment guard
    raise ImportError(
        "the 'datasets' package on sys.path is not this project's (is HuggingFace 'datasets' "
        f"installed and shadowing it? found {getattr(_datasets, '__file__', '?')}); "
        "run from the repository root or reinstall with `pip install -e .`"
    )
