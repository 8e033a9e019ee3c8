"""A study on 1 and on 2 local Dask workers, in one run: its wall time each way, whether the
two give the same numbers, and each seed against a committed study artifact of the same
setting (the largest change of a state's long-run mean y, per seed).

    python -m benchmarks.study_workers [--config beyond_steady] [--seeds 5 6 7 8]
        [--workers 1 2] [--artifact docs/results/beyond_steady_switch_margin_study.json]
        [--out benchmarks/study_workers.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jaxmpc.persistence import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent


def numbers(summary: dict) -> dict:
    variant = next(iter(summary["variants"].values()))
    return {s["data_seed"]: s["per_state"] for s in variant["seeds"]}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6, 7, 8])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--artifact", type=Path,
                        default=ROOT / "docs" / "results" / "beyond_steady_switch_margin_study.json")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "study_workers.json")
    args = parser.parse_args(argv)
    load_start = os.getloadavg()
    rows, per_seed = [], {}
    with tempfile.TemporaryDirectory() as work:
        for n in args.workers:
            out = Path(work) / f"workers_{n}"
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "jaxmpc.cli", "study", args.config,
                                   "--data-seeds", *map(str, args.seeds), "--workers", str(n),
                                   "--out", str(out), "--no-plots", "--fresh"],
                                  capture_output=True, text=True)
            wall = time.perf_counter() - start
            if done.returncode:
                raise RuntimeError(done.stderr[-3000:])
            summary = json.loads((out / "study.json").read_text())
            per_seed[n] = numbers(summary)
            variant = next(iter(summary["variants"].values()))
            rows.append({"workers": n, "wall_s": wall,
                         "per_seed_mean": {s["data_seed"]: s["mean"][summary["headline"]]
                                           for s in variant["seeds"]},
                         "worst_scenario": variant["worst_scenario"],
                         "n_collapsed": variant["n_collapsed"],
                         "max_plant_samples": variant["max_plant_samples"]})
            print(rows[-1], flush=True)
    earlier = numbers(json.loads(args.artifact.read_text()))
    first = per_seed[args.workers[0]]
    bench = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
        "command": "python -m benchmarks.study_workers --seeds "
                   + " ".join(map(str, args.seeds)),
        "config": args.config, "seeds": args.seeds,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "rows": rows,
        "same_numbers_every_worker_count": all(per_seed[n] == first for n in args.workers),
        "artifact": str(args.artifact.relative_to(ROOT)),
        "against_artifact": {
            str(seed): {"largest_change_of_a_state": float(np.max(np.abs(
                np.asarray(first[seed]) - np.asarray(earlier[seed])))),
                        "change_of_the_seed_mean": float(np.mean(first[seed])
                                                         - np.mean(earlier[seed]))}
            for seed in args.seeds if seed in earlier},
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
