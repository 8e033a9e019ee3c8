"""A study on 1 and on 2 local Dask worker processes, in one run: the wall time of each, the
per-seed figures bit for bit equal between the two, and those figures beside an earlier
study artifact of the same seeds (the setting before a change).

    python -m benchmarks.study_workers [--config beyond_steady] [--seeds 5 6 7 8]
        [--workers 1 2] [--before docs/results/beyond_steady_time_blocks_study.json]
        [--out benchmarks/study_workers.json]

Each study runs from an empty folder (nothing reused) through :func:`jaxmpc.study.study`,
as ``jaxmpc study CONFIG --data-seeds ... --workers K`` does.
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

from jaxmpc.persistence import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent


def seed_figures(summary: dict) -> dict:
    """``{variant: {seed: {"mean", "worst", "per_state"}}}`` at the summary's headline."""
    headline = summary["headline"]
    return {name: {str(row["data_seed"]): {"mean": row["mean"][headline],
                                           "worst": row["worst"][headline],
                                           "per_state": row["per_state"]}
                   for row in variant["seeds"]}
            for name, variant in summary["variants"].items()}


def compare_with(before: dict, after: dict) -> dict:
    """Per seed of the first variant of each: the change of the seed's mean and worst state,
    the largest change of one state, and over the seeds both have."""
    (b_name, b), (a_name, a) = next(iter(before.items())), next(iter(after.items()))
    seeds = [s for s in a if s in b]
    rows = {s: {"before_mean": b[s]["mean"], "after_mean": a[s]["mean"],
                "mean_change": a[s]["mean"] - b[s]["mean"],
                "worst_change": a[s]["worst"] - b[s]["worst"],
                "largest_state_change": float(np.max(np.abs(
                    np.subtract(a[s]["per_state"], b[s]["per_state"]))))}
            for s in seeds}
    means = {k: float(np.mean([r[k] for r in rows.values()]))
             for k in ("before_mean", "after_mean")}
    return {"before_variant": b_name, "after_variant": a_name, "seeds": rows,
            "over_seeds": {**means, "before_worst_seed": min(b[s]["mean"] for s in seeds),
                           "after_worst_seed": min(a[s]["mean"] for s in seeds),
                           "largest_seed_mean_change": max(abs(r["mean_change"])
                                                           for r in rows.values())}}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6, 7, 8])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--before", type=Path,
                        default=ROOT / "docs" / "results" / "beyond_steady_time_blocks_study.json")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "study_workers.json")
    args = parser.parse_args(argv)
    from jaxmpc.config import load_config
    from jaxmpc.study import study

    config = load_config(args.config)
    load_start = os.getloadavg()
    runs = {}
    with tempfile.TemporaryDirectory() as work:
        for workers in args.workers:
            start = time.perf_counter()
            summary = study(config, Path(work) / f"workers_{workers}", data_seeds=args.seeds,
                            workers=workers, plots=False, progress=False)
            wall = time.perf_counter() - start
            runs[workers] = {"wall_s": wall, "figures": seed_figures(summary)}
            print(f"{workers} worker(s): {wall:.0f} s", flush=True)
    first = runs[args.workers[0]]["figures"]
    bench = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
        "command": "python -m benchmarks.study_workers --config " + args.config + " --seeds "
                   + " ".join(map(str, args.seeds)) + " --workers "
                   + " ".join(map(str, args.workers)),
        "config": args.config, "seeds": args.seeds,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "wall_s": {str(w): r["wall_s"] for w, r in runs.items()},
        "runs": len(args.seeds) * len(first),
        "seconds_per_run": {str(w): r["wall_s"] / (len(args.seeds) * len(first))
                            for w, r in runs.items()},
        "bit_for_bit_equal": all(r["figures"] == first for r in runs.values()),
        "figures": first,
    }
    if args.before and args.before.exists():
        before = seed_figures(json.loads(args.before.read_text()))
        bench["before_artifact"] = str(args.before.relative_to(ROOT))
        bench["against_before"] = compare_with(before, first)
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
