"""The README's test command with every program compiled as a user's run does, against the
default suite's compilation (most of XLA's optimization passes off, tests/conftest.py).

    python -m benchmarks.suite_compilation [--src CHECKOUT] [--rounds 2]

Both sides run the same tests of one checkout (a clone of it, so that editing this one does
not touch the run), alternated round by round, each a fresh ``python -m pytest -q`` with an
empty compilation cache; only ``JAX_DISABLE_MOST_OPTIMIZATIONS`` differs ("0": the suite as
it was, every test compiled with the optimizations; "1": the default). Writes
``benchmarks/suite_compilation.json``: each run's wall time and pytest's own count and time.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.seed import ROOT
from benchmarks.sides import machine_header

SIDES = {"every test optimized": "0", "default": "1"}
SUMMARY = re.compile(r"(\d+) passed.* in ([\d.]+)s")


def one_run(checkout: Path, flag: str) -> dict:
    """One ``python -m pytest -q`` of ``checkout``: wall seconds, pytest's seconds and count."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "JAX_DISABLE_MOST_OPTIMIZATIONS": flag, "PYTHONPATH": str(checkout),
               "JAX_COMPILATION_CACHE_DIR": cache}
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                              cwd=checkout, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
    last = done.stdout.strip().splitlines()[-1]
    found = SUMMARY.search(last)
    if done.returncode or not found or "failed" in last or "error" in last:
        raise RuntimeError(f"flag {flag}: {done.stdout[-3000:]}{done.stderr[-2000:]}")
    return {"wall_s": wall, "pytest_s": float(found.group(2)), "passed": int(found.group(1))}


def main(argv=None) -> dict:
    from jaxmpc.atomic import write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=ROOT)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "suite_compilation.json")
    args = parser.parse_args(argv)
    load_start = os.getloadavg()
    runs = {side: [] for side in SIDES}
    with tempfile.TemporaryDirectory() as work:
        checkout = Path(work) / "checkout"
        subprocess.run(["git", "clone", "-q", str(args.src.resolve()), str(checkout)], check=True)
        # The clone's commit: the runs are of what was committed, not of a working tree.
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=checkout, capture_output=True,
                                text=True, check=True).stdout.strip()
        for _ in range(args.rounds):
            for side, flag in SIDES.items():
                runs[side].append(one_run(checkout, flag))
                print(side, runs[side][-1], flush=True)
    counts = {run["passed"] for rows in runs.values() for run in rows}
    if len(counts) != 1:
        raise RuntimeError(f"the sides ran different tests: {counts}")
    bench = {**machine_header(), "commit": commit,
             "command": f"python -m benchmarks.suite_compilation --rounds {args.rounds}",
             "load_average": {"start": load_start, "end": os.getloadavg()},
             "passed": counts.pop(), "runs": runs,
             "median_wall_s": {s: statistics.median(r["wall_s"] for r in rows)
                               for s, rows in runs.items()},
             "range_wall_s": {s: [min(r["wall_s"] for r in rows), max(r["wall_s"] for r in rows)]
                              for s, rows in runs.items()}}
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
