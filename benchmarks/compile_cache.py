"""One data seed of a setting with the persistent compilation cache off, cold (an empty cache
folder) and warm (the folder the cold run filled), alternated round by round, each a fresh
process on this checkout, with the seed's study figures of each (its states' long-run mean
over the study's window), which a cached program must leave unchanged to the last bit.

    python -m benchmarks.compile_cache [--config beyond_steady] [--seed 7] [--rounds 2]
        [--out benchmarks/compile_cache.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.seed import ROOT, commit_of, figures, run_side
from jaxmpc.atomic import write_text_atomic
from jaxmpc.compile_cache import ENVIRONMENT

#: The sides of a round, in their order: the cache off, then an empty one, then the same
#: folder again.
SIDES = ("off", "cold", "warm")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "compile_cache.json")
    args = parser.parse_args(argv)
    runs = {side: [] for side in SIDES}
    entries = []
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as work:
        for r in range(args.rounds):
            cache = Path(work) / f"cache_{r}"
            for side in SIDES:
                # A folder set for JAX itself would win over ours: none is set.
                environment = {ENVIRONMENT: "off" if side == "off" else str(cache),
                               "JAX_COMPILATION_CACHE_DIR": ""}
                metrics = run_side(ROOT, args.config, args.seed, {}, Path(work),
                                   f"{side}_{r}", environment)
                runs[side].append(metrics)
                print(side, r, metrics["clock"], figures(metrics)["mean"], flush=True)
            entries.append(len(list(cache.iterdir())))
    whole = {side: [m["clock"]["whole_process_s"] for m in rows] for side, rows in runs.items()}
    states = {side: np.asarray([figures(m)["per_state"] for m in rows])
              for side, rows in runs.items()}
    reference = states["off"][0]
    bench = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
        "commit": commit_of(ROOT),
        "command": f"python -m benchmarks.compile_cache --config {args.config} "
                   f"--seed {args.seed} --rounds {args.rounds}",
        "config": args.config, "seed": args.seed,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "phases": {side: [m["clock"] for m in rows] for side, rows in runs.items()},
        "whole_process_s": {side: {"median": float(np.median(v)), "min": float(min(v)),
                                   "max": float(max(v))} for side, v in whole.items()},
        "cache_entries_per_round": entries,
        "figures": figures(runs["off"][0]),
        "largest_change_of_a_state": float(max(np.max(np.abs(s - reference))
                                               for s in states.values())),
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
