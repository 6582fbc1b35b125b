"""Regenerate the bundled default dataset: ``python -m datasets.make_default``.

Writes ``datasets/data/sim_default.csv`` (and its sidecar YAML) from the seed-scenario simulator
with the lab's scripted run (``profile="fixed"``, the fixed layout) and seed 0. The file is
committed so that ``python -m eval`` runs on a fresh clone with no data to fetch; this script
documents exactly how it was made.
"""

from __future__ import annotations

from datasets import DEFAULT_DATASET
from datasets.csv_format import write_csv
from datasets.simulate import SimConfig, simulate_table


def main() -> None:
    data, scenario = simulate_table(SimConfig(profile="fixed"), seed=0)
    write_csv(DEFAULT_DATASET, data, scenario)
    print(f"wrote {DEFAULT_DATASET} ({len(data['t'])} rows)")


if __name__ == "__main__":
    main()
