"""Reading, validating and simulating data (this project's ``datasets``, not HuggingFace's).

Recommended imports::

    from datasets.types import Episode, Scenario, DatasetError
    from datasets.csv_format import load_csv
    from datasets.simulate import simulate_episode, SimConfig

The name ``datasets`` clashes with the well-known HuggingFace package. The marker below lets
:mod:`eval` check at import time that it got this package, and fail with one clear line if
another ``datasets`` shadows it (see ``eval/__init__.py``).
"""

from pathlib import Path

#: Marker checked by eval/__init__.py to detect a foreign ``datasets`` package on sys.path.
IS_PFCOMPARE_DATASETS = True

#: Folder of the bundled default dataset (simulated by ``python -m datasets.make_default``).
DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_DATASET = DATA_DIR / "sim_default.csv"

__all__ = ["DATA_DIR", "DEFAULT_DATASET", "IS_PFCOMPARE_DATASETS"]
