"""How long the paper's RK4 plant takes to check where its single step is trustworthy
(`jaxmpc.plant.check_rk4_stability`, which every closed loop of an RK4 plant runs first):
each side a fresh process with no compilation cache, the check from the nine reference
states timed twice (the first call compiles), the checkouts before and after alternated,
medians and ranges; both sides must flag the same states.

    python -m benchmarks.rk4_check --before-src /tmp/old [--after-src .] [--rounds 3]
        [--out benchmarks/rk4_check.json]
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

ONE_SIDE = """
import json, time, warnings
import jax
jax.config.update("jax_enable_x64", True)
from jaxmpc.plant import check_rk4_stability
from jaxmpc.plants import CSTR_INITIAL_STATES, bailey_cstr
plant = bailey_cstr(integrator="rk4")
seconds, flagged = [], None
for _ in range(2):
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flagged = check_rk4_stability(plant, CSTR_INITIAL_STATES)
    seconds.append(time.perf_counter() - start)
print(json.dumps({"seconds": seconds, "flagged": flagged}))
"""


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, required=True)
    parser.add_argument("--after-src", type=Path, default=ROOT)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "rk4_check.json")
    args = parser.parse_args(argv)
    sides = {"before": args.before_src.resolve(), "after": args.after_src.resolve()}
    load_start = os.getloadavg()
    # No persistent cache: the first call pays its compilation, as a user's first run does.
    runs = alternate(sides, args.rounds, ONE_SIDE, lambda side: [],
                     env_of=lambda side, work: {"JAXMPC_COMPILATION_CACHE": "off",
                                                "JAX_COMPILATION_CACHE_DIR": ""},
                     show=lambda side, run: f"{side}: {run['seconds']}")
    flagged = {side: rows[0]["flagged"] for side, rows in runs.items()}
    if flagged["before"] != flagged["after"]:
        raise RuntimeError(f"the sides flag different states: {flagged}")
    calls = {side: {which: [run["seconds"][i] for run in rows]
                    for i, which in enumerate(("first call", "second call"))}
             for side, rows in runs.items()}
    bench = {
        **record_header("rk4_check", args.before_src, args.after_src, f"--rounds {args.rounds}"),
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "states": 9, "flagged": flagged["after"],
        "seconds": calls,
        "median_s": {side: {k: statistics.median(v) for k, v in rows.items()}
                     for side, rows in calls.items()},
        "range_s": {side: {k: [min(v), max(v)] for k, v in rows.items()}
                    for side, rows in calls.items()},
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
