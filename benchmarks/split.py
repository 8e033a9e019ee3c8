"""How much the shuffled split of overlapping windows flatters the test scores: per data
seed, the same record fitted and scored under each split.

    python -m benchmarks.split [--config beyond_steady] [--seeds 5 6 7 8 9 10]
        [--out benchmarks/split.json]

For each data seed (``jaxmpc.study.seeded_config``: the excitation's, the split's and the
surrogate's seeds) the record is simulated once; the first surrogate of the config is then
fitted on each split's training rows and scored on its test rows (``learning.split =
"shuffled_windows"``, the paper's, and ``"time_blocks"``, contiguous test blocks with a gap of
``N`` samples to every training window). A shuffled test window shares all but one sample
with its neighbours, two in three of which are training windows, so its score is close to a
training score; the time-block score is the honest one.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from jaxmpc.config import load_config
from jaxmpc.persistence import write_text_atomic
from jaxmpc.pipeline import collect_data, learning_data, prepare, train
from jaxmpc.study import seeded_config

ROOT = Path(__file__).resolve().parent.parent
SPLITS = ("shuffled_windows", "time_blocks")


def measure(config, seed: int) -> dict:
    """The record of data seed ``seed`` fitted under each split: test MAE, R2, rows."""
    seeded = seeded_config(config, seed).with_value("iterate.rounds", 0)
    record = collect_data(prepare(seeded), progress=False)
    row = {"data_seed": seed}
    for split in SPLITS:
        setup = prepare(seeded.with_value("learning.split", split))
        trained = train(setup, data=learning_data(setup, record.y, record.u))
        row[split] = {"test_mae": float(trained.fitted.metrics["mae"]),
                      "test_r2": float(trained.fitted.metrics["r2"]),
                      "n_train": int(trained.data.split.train.size),
                      "n_test": int(trained.data.split.test.size),
                      "fit_s": trained.fitted.fit_s}
    row["mae_ratio"] = row["time_blocks"]["test_mae"] / row["shuffled_windows"]["test_mae"]
    return row


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6, 7, 8, 9, 10])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "split.json")
    args = parser.parse_args(argv)
    config = load_config(args.config)
    load_start, rows = os.getloadavg(), []
    for seed in args.seeds:
        rows.append(measure(config, seed))
        print(json.dumps(rows[-1]), flush=True)
    ratios = [r["mae_ratio"] for r in rows]
    bench = {"date": time.strftime("%Y-%m-%d"),
             "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
             "command": f"python -m benchmarks.split --config {args.config} --seeds "
                        + " ".join(map(str, args.seeds)),
             "load_average": {"start": list(load_start), "end": list(os.getloadavg())},
             "config": args.config, "rows": rows,
             "mae_ratio": {"mean": float(np.mean(ratios)), "min": float(np.min(ratios)),
                           "max": float(np.max(ratios))}}
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
