"""The shipped ``mlp_dof2`` setting over many random initial states, timed with the old
defaults (one JAX device, one program over the whole batch) and with the new ones (one CPU
device per core, waves of one shape), alternated in one run, each a fresh ``jaxmpc run``
process as a user runs it. The old defaults run from a checkout of an earlier commit.

    python -m benchmarks.defaults --old-src /tmp/old [--new-src .] [--states 1000]
        [--rounds 2] [--out benchmarks/defaults.json]

Writes, per round and side: the closed loop's wall time (``metrics.json``'s
``closed_loop_s``, without compilation), its compile time, the whole process's wall time,
the device count and the average and per-state mean y over [6, 10]; and, per side, whether
its rounds reproduced each other.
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


def config_text(source: Path, states: int, old: bool) -> str:
    """``mlp_dof2.toml`` from ``source`` with ``states`` random initial states; the old side
    keeps its ``cpu_devices = 1``, the new side the default."""
    text = (source / "configs" / "mlp_dof2.toml").read_text()
    lines = [line for line in text.splitlines() if not line.startswith("cpu_devices")]
    if old:
        lines.append("cpu_devices = 1")
    return "\n".join(lines) + f"\nn_random_states = {states}\n"


def one_run(source: Path, states: int, old: bool, work: Path, tag: str) -> dict:
    config = work / f"{tag}.toml"
    config.write_text(config_text(source, states, old))
    out = work / tag
    env = {**os.environ, "PYTHONPATH": str(source)}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "jaxmpc.cli", "run", str(config), "--out",
                           str(out), "--no-plots", "--force"], env=env, capture_output=True,
                          text=True)
    wall = time.perf_counter() - start
    if done.returncode:
        raise RuntimeError(f"{tag}: {done.stderr[-2000:]}")
    metrics = json.loads((out / "metrics.json").read_text())
    late = list(metrics["average"])[-1]
    return {"closed_loop_s": metrics["timing"]["closed_loop_s"],
            "compile_s": metrics["timing"]["compile_s"], "process_s": wall,
            "average": metrics["average"][late],
            "per_state": [row[late] for row in metrics["per_state"]],
            "devices_line": next((line for line in done.stdout.splitlines()
                                  if "device(s)" in line), "")}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old-src", type=Path, required=True,
                        help="a checkout of the commit with the old defaults")
    parser.add_argument("--new-src", type=Path, default=ROOT,
                        help="a checkout with the new defaults (default: this one)")
    parser.add_argument("--states", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "defaults.json")
    args = parser.parse_args(argv)
    sides = {"old": args.old_src.resolve(), "new": args.new_src.resolve()}
    runs = {"old": [], "new": []}
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as work:
        for r in range(args.rounds):
            for side, source in sides.items():  # alternated: old, new, old, new, ...
                runs[side].append(one_run(source, args.states, side == "old", Path(work),
                                          f"{side}_{r}"))
                print(side, r, {k: v for k, v in runs[side][-1].items() if k != "per_state"},
                      flush=True)
    summary = {}
    for side, rows in runs.items():
        per_state = np.asarray([row["per_state"] for row in rows])
        summary[side] = {
            "closed_loop_s": [row["closed_loop_s"] for row in rows],
            "compile_s": [row["compile_s"] for row in rows],
            "process_s": [row["process_s"] for row in rows],
            "average_mean_y_6_10": rows[0]["average"],
            "devices_line": rows[0]["devices_line"],
            "rounds_reproduce": bool(np.all(per_state == per_state[0])),
        }
    old, new = (np.asarray(runs[s][0]["per_state"]) for s in ("old", "new"))
    bench = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
        "command": f"python -m benchmarks.defaults --old-src <checkout of 704adef> "
                   f"--states {args.states} --rounds {args.rounds}",
        "states": args.states, "rounds": args.rounds,
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "old": summary["old"], "new": summary["new"],
        "speedup_closed_loop_median": float(np.median(summary["old"]["closed_loop_s"])
                                            / np.median(summary["new"]["closed_loop_s"])),
        "largest_change_of_a_state_mean_y_6_10": float(np.max(np.abs(new - old))),
        "states_changed": int(np.sum(new != old)),
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
