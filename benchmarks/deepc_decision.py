"""One DeePC decision on the CSTR, before and after: the same controller (the rematch's first
DeePC variant on the CSTR, every column of a 50,000-sample record, the condensed QP) built
on the same record, deciding from the same windows, each side a fresh process on its own
checkout and with its own QP solver (``--before-solver``, ``--after-solver``), alternated.
It records the seconds a decision and the largest difference of the plans between the sides
(the same decisions, or not).

    python -m benchmarks.deepc_decision --before-src /tmp/old [--after-src .]
        [--before-solver CLARABEL] [--after-solver BVLS] [--decisions 100] [--rounds 3]
        [--out benchmarks/deepc_decision.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from pathlib import Path

from benchmarks.seed import ROOT
from benchmarks.sides import alternate, record_header
from jaxmpc.atomic import write_text_atomic

#: One side (argv: study file, decisions, solver): build the controller on validation seed 1000
#: without rounds, decide from windows of the record (one untimed decision first), and print
#: the seconds of each decision and the plans as JSON on stdout.
ONE_SIDE = """
import json, sys, time
import numpy as np
from jaxmpc.config import load_config
from jaxmpc.pipeline import prepare, train
from jaxmpc.study import seeded_config
path, n, solver = sys.argv[1], int(sys.argv[2]), sys.argv[3]
config = load_config(path)
name, overrides = next(iter(config.study.variants.items()))
config = seeded_config(config.with_values({**overrides, "iterate.rounds": 0,
                                           "controller.deepc.solver": solver}), 1000)
trained = train(prepare(config))
deepc, horizon = trained.params, config.features.horizon
y, u = np.asarray(trained.data.y), np.asarray(trained.data.u)
starts = np.random.default_rng(0).integers(horizon, y.shape[0] - horizon, n + 1)
warm = np.full((deepc.matrices.shape[2], u.shape[1]), 0.5)
seconds, plans = [], []
for i, k in enumerate(starts):
    _, p, ok, spent = deepc.decide(y[k - horizon:k], u[k - horizon:k], warm,
                                   i % deepc.matrices.shape[0])
    if i:
        seconds.append(spent)
        plans.append(np.asarray(p).tolist())
print(json.dumps({"variant": name, "seconds": seconds, "plans": plans,
                  "record_samples": int(y.shape[0])}))
"""


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, required=True)
    parser.add_argument("--after-src", type=Path, default=ROOT)
    parser.add_argument("--before-solver", default="CLARABEL")
    parser.add_argument("--after-solver", default="BVLS")
    parser.add_argument("--decisions", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "deepc_decision.json")
    args = parser.parse_args(argv)
    if args.decisions < 1 or args.rounds < 1:
        parser.error(f"--decisions and --rounds must be >= 1; got {args.decisions}, "
                     f"{args.rounds}")
    study = Path("studies") / "rematch" / "rematch_cstr_validation_deepc.toml"  # each side's
    sides = {"before": args.before_src.resolve(), "after": args.after_src.resolve()}
    solvers = {"before": args.before_solver, "after": args.after_solver}
    load_start = os.getloadavg()
    runs = alternate(sides, args.rounds, ONE_SIDE,
                     lambda side: [str(study), str(args.decisions), solvers[side]],
                     cwd_of=lambda side: sides[side],
                     show=lambda side, run: f"{statistics.median(run['seconds']) * 1e3:.2f} ms")
    ms = {side: [s * 1e3 for run in rows for s in run["seconds"]] for side, rows in runs.items()}
    plans = {side: [p for run in rows[:1] for p in run["plans"]] for side, rows in runs.items()}
    difference = max(abs(a - b) for pa, pb in zip(plans["before"], plans["after"])
                     for ra, rb in zip(pa, pb) for a, b in zip(ra, rb))
    bench = {
        **record_header("deepc_decision", args.before_src, args.after_src,
                        f"--before-solver {args.before_solver} --after-solver "
                        f"{args.after_solver} --decisions {args.decisions} "
                        f"--rounds {args.rounds}"),
        "solvers": solvers,
        "variant": runs["after"][0]["variant"],
        "record_samples": runs["after"][0]["record_samples"],
        "decisions_per_round": args.decisions, "rounds": args.rounds,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "median_ms": {side: statistics.median(v) for side, v in ms.items()},
        "min_ms": {side: min(v) for side, v in ms.items()},
        "max_ms": {side: max(v) for side, v in ms.items()},
        "max_plan_difference": difference,
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
