"""One data seed of the beyond-steady setting, profiled by phase, before and after: the
excitation, the first fit, each round's refit and check runs, the final closed loop; each
side a fresh process on its own checkout, alternated, with the study figures of the seed
(its 29 states' long-run mean y over [10, 30]) and its compiled programs (by name, with the
persistent-cache hits). Each side has its own compilation cache, empty before its first
round: round 0 is a cold seed, the later rounds warm ones, as every seed of a study after
the first.

    python -m benchmarks.seed --before-src /tmp/old [--after-src .] [--seed 7] [--rounds 1]
        [--set KEY=VALUE ...] [--out benchmarks/seed.json]

``--set`` changes a key of the after side only (the lever being measured).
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

from jaxmpc.compile_cache import ENVIRONMENT
from jaxmpc.persistence import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent

#: Runs in the side's own checkout (one with jaxmpc.pipeline): one seed of the beyond-steady
#: study through jaxmpc.run_experiment, its metrics (with the phases' clock) to argv[2].
ONE_SEED = """
import collections, json, sys, time
start = time.perf_counter()
import jax.monitoring
# The compiled-program counter: every backend compilation (a persistent-cache hit too) by
# program name, and the hits.
programs, cache_hits = collections.Counter(), [0]
def on_duration(event, seconds, fun_name=None, **_):
    if event == "/jax/core/compile/backend_compile_duration":
        programs[fun_name] += 1
def on_event(event, **_):
    if event == "/jax/compilation_cache/cache_hits":
        cache_hits[0] += 1
jax.monitoring.register_event_duration_secs_listener(on_duration)
jax.monitoring.register_event_listener(on_event)
from jaxmpc.closed_loop import use_cpu_cores
from jaxmpc.config import load_config
from jaxmpc.study import seeded_config
config = load_config(sys.argv[3])
changes = json.loads(sys.argv[5])
if changes:
    config = config.with_values(changes)
use_cpu_cores(config.closed_loop.cpu_devices or None)
from jaxmpc.experiment import run_experiment
# A plain dict of the run's metrics (a RunMetrics record today, a dict in earlier code).
metrics = dict(run_experiment(seeded_config(config, int(sys.argv[4])), sys.argv[1],
                              progress=False, plots=False))
t = metrics["timing"]
metrics["clock"] = {"excitation_s": t["simulate_s"] + t["features_s"],
                    "first_fit_s": t["first_fit_s"], "refits_s": t["refits_s"],
                    "check_runs_s": t["check_runs_s"] + t["collection_s"],
                    "final_closed_loop_s": t["compile_s"] + t["closed_loop_s"],
                    "whole_process_s": time.perf_counter() - start}
metrics["programs"] = {"compiled": sum(programs.values()), "cache_hits": cache_hits[0],
                       "by_name": dict(programs.most_common())}
open(sys.argv[2], "w").write(json.dumps(metrics))
"""


def run_side(source: Path, config: str, seed: int, changes: dict, work: Path, tag: str,
             environment: dict | None = None):
    """One seed in a fresh process on the checkout ``source`` (``environment``: variables
    set for it); its metrics, with the phases' clock."""
    script = work / "one_seed.py"
    script.write_text(ONE_SEED)
    out_json = work / f"{tag}.json"
    env = {**os.environ, "PYTHONPATH": str(source), **(environment or {})}
    done = subprocess.run([sys.executable, str(script), str(work / tag), str(out_json),
                           config, str(seed), json.dumps(changes)], env=env,
                          capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"{tag}: {done.stderr[-3000:]}")
    return json.loads(out_json.read_text())


def figures(metrics: dict) -> dict:
    key = list(metrics["average"])[-1]
    values = [row[key] for row in metrics["per_state"]]
    return {"window": key, "mean": float(np.mean(values)), "worst": float(np.min(values)),
            "per_state": values, "plant_samples": metrics["data"]["plant_samples"],
            "rounds_kept": [r["kept"] for r in metrics["data"]["iterate_rounds"]]}


def commit_of(source: Path) -> str:
    """The commit a checkout is at (``"unknown"`` outside git), with ``+`` when it has
    uncommitted changes."""
    def git(*args):
        return subprocess.run(["git", "-C", str(source), *args], capture_output=True,
                              text=True).stdout.strip()
    commit = git("rev-parse", "HEAD") or "unknown"
    return commit + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, required=True)
    parser.add_argument("--after-src", type=Path, default=ROOT)
    parser.add_argument("--config", default="beyond_steady")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "seed.json")
    args = parser.parse_args(argv)
    from jaxmpc.cli import parse_changes

    changes = parse_changes(args.set)
    sides = {"before": (args.before_src.resolve(), {}),
             "after": (args.after_src.resolve(), changes)}
    runs = {side: [] for side in sides}
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as work:
        for r in range(args.rounds):
            for side, (source, side_changes) in sides.items():
                # Each side its own compilation cache, empty at its first round: round 0
                # is the cold figure, the later rounds the warm one.
                cache = {ENVIRONMENT: str(Path(work) / f"xla_cache_{side}")}
                metrics = run_side(source, args.config, args.seed, side_changes, Path(work),
                                   f"{side}_{r}", cache)
                runs[side].append(metrics)
                print(side, r, metrics["clock"], figures(metrics)["mean"], flush=True)
    result = {side: {"phases": [m["clock"] for m in rows], "figures": figures(rows[0]),
                     "programs": [m["programs"] for m in rows],
                     "cold_s": rows[0]["clock"]["whole_process_s"],
                     "warm_s": [m["clock"]["whole_process_s"] for m in rows[1:]]}
              for side, rows in runs.items()}
    before, after = (np.asarray(result[s]["figures"]["per_state"]) for s in ("before", "after"))
    bench = {"date": time.strftime("%Y-%m-%d"),
             "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
             "before_commit": commit_of(args.before_src), "after_commit": commit_of(args.after_src),
             "command": f"python -m benchmarks.seed --before-src <checkout of "
                        f"{commit_of(args.before_src)[:7]}> "
                        + " ".join(f"--set {c}" for c in args.set)
                        + f" --seed {args.seed} --rounds {args.rounds}",
             "config": args.config, "seed": args.seed, "after_changes": changes,
             "load_average": {"start": load_start, "end": os.getloadavg()},
             **result,
             "speedup_median": float(
                 np.median([p["whole_process_s"] for p in result["before"]["phases"]])
                 / np.median([p["whole_process_s"] for p in result["after"]["phases"]])),
             "largest_change_of_a_state": float(np.max(np.abs(after - before))),
             "change_of_the_seed_mean": float(after.mean() - before.mean())}
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
