"""The README's test command as it compiles by default (most of XLA's optimization passes
off and XLA's older CPU emitters, tests/conftest.py), against the same tests compiled another
way.

    python -m benchmarks.suite_compilation [--src CHECKOUT] [--rounds 2] [--sides NAME ...]

Every side runs the same tests of one checkout (a clone of it, so that editing this one does
not touch the run), alternated round by round, each a fresh ``python -m pytest -q`` with an
empty compilation cache; only the environment of ``SIDES`` differs:

* ``every test optimized``: every test compiled as a user's run is;
* ``fusion emitters``: most optimization passes off, XLA's default CPU emitters (the suite
  before the older emitters);
* ``default``: the README's command as it is.

Writes ``benchmarks/suite_compilation.json``: each run's wall time and pytest's own count and
time.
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

SIDES = {
    "every test optimized": {"JAX_DISABLE_MOST_OPTIMIZATIONS": "0",
                             "JAXMPC_TESTS_CPU_EMITTERS": "fusion"},
    "fusion emitters": {"JAX_DISABLE_MOST_OPTIMIZATIONS": "1",
                        "JAXMPC_TESTS_CPU_EMITTERS": "fusion"},
    "default": {},
}
#: The side the others are compared with.
DEFAULT = "default"
SUMMARY = re.compile(r"(\d+) passed(?:, (\d+) skipped)?.* in ([\d.]+)s")


def one_run(checkout: Path, side: str) -> dict:
    """One ``python -m pytest -q`` of ``checkout``: wall seconds, pytest's seconds and count."""
    with tempfile.TemporaryDirectory() as cache:
        # None of the suite's own choices carries over from a shell that ran it (its
        # JAXMPC_TESTS_* variables, and the XLA_FLAGS it started with).
        env = {name: value for name, value in os.environ.items()
               if name != "JAX_DISABLE_MOST_OPTIMIZATIONS" and not name.startswith("JAXMPC_TESTS_")}
        if "JAXMPC_TESTS_USERS_XLA_FLAGS" in os.environ:
            env["XLA_FLAGS"] = os.environ["JAXMPC_TESTS_USERS_XLA_FLAGS"]
        env.update(SIDES[side], PYTHONPATH=str(checkout), JAX_COMPILATION_CACHE_DIR=cache)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                              cwd=checkout, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
    last = done.stdout.strip().splitlines()[-1]
    found = SUMMARY.search(last)
    if done.returncode or not found or "failed" in last or "error" in last:
        raise RuntimeError(f"{side}: {done.stdout[-3000:]}{done.stderr[-2000:]}")
    # A test may skip on one side only (the check of the older emitters' child run, where
    # the side keeps the fusion emitters): the sides are compared on the tests they ran.
    return {"wall_s": wall, "pytest_s": float(found.group(3)), "passed": int(found.group(1)),
            "skipped": int(found.group(2) or 0)}


def main(argv=None) -> dict:
    from jaxmpc.atomic import write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=ROOT)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--sides", nargs="+", choices=list(SIDES),
                        default=["fusion emitters", DEFAULT])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "suite_compilation.json")
    args = parser.parse_args(argv)
    if DEFAULT not in args.sides:
        raise ValueError(f"--sides must include {DEFAULT!r}; got {args.sides}")
    load_start = os.getloadavg()
    runs = {side: [] for side in args.sides}
    with tempfile.TemporaryDirectory() as work:
        checkout = Path(work) / "checkout"
        subprocess.run(["git", "clone", "-q", str(args.src.resolve()), str(checkout)], check=True)
        # The clone's commit: the runs are of what was committed, not of a working tree.
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=checkout, capture_output=True,
                                text=True, check=True).stdout.strip()
        for _ in range(args.rounds):
            for side in args.sides:
                runs[side].append(one_run(checkout, side))
                print(side, runs[side][-1], flush=True)
    counts = {run["passed"] + run["skipped"] for rows in runs.values() for run in rows}
    if len(counts) != 1:
        raise RuntimeError(f"the sides ran different tests: {counts}")
    bench = {**machine_header(), "commit": commit,
             "command": f"python -m benchmarks.suite_compilation --rounds {args.rounds} "
                        f"--sides {' '.join(repr(s) if ' ' in s else s for s in args.sides)}",
             "environments": {side: SIDES[side] for side in args.sides},
             "load_average": {"start": load_start, "end": os.getloadavg()},
             "tests": counts.pop(), "runs": runs,
             "median_wall_s": {s: statistics.median(r["wall_s"] for r in rows)
                               for s, rows in runs.items()},
             "range_wall_s": {s: [min(r["wall_s"] for r in rows), max(r["wall_s"] for r in rows)]
                              for s, rows in runs.items()}}
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
