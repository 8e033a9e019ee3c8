"""How long the command line takes to answer where nothing heavy has to run: ``--version``,
``--help``, ``list``, a run refused because its ``--out`` already holds files, a run refused
for an unknown config key or a value out of range (judged by the config's dataclasses) and a
study refused for an unknown variant; each a fresh process, the checkouts before and after
alternated, medians and ranges.

    python -m benchmarks.cli_startup --before-src /tmp/old [--after-src .] [--rounds 5]
        [--out benchmarks/cli_startup.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.seed import ROOT
from benchmarks.sides import medians_and_ranges, record_header
from jaxmpc.atomic import write_text_atomic

#: What is timed: a name and the command's arguments.
COMMANDS = {"--version": ["--version"], "--help": ["--help"], "list": ["list"],
            "run into a full --out": ["run", "paper_dof2", "--out", "full"],
            "run with an unknown --set key": ["run", "paper_dof2", "--set",
                                              "excitation.n_sample=3", "--out", "empty"],
            "run with a --set value out of range": ["run", "paper_dof2", "--set",
                                                    "excitation.n_samples=-3", "--out", "empty"],
            "study with an unknown --variants": ["study", "beyond_steady", "--variants", "nope",
                                                 "--out", "empty"]}


DEFAULT_OUT = ROOT / "benchmarks" / "cli_startup.json"


def _out_flag(out: Path) -> str:
    """``--out`` as the recorded command gives it: none for the default, else the path (from
    the checkout's root where it lies inside it)."""
    out = out.resolve()
    if out == DEFAULT_OUT:
        return ""
    return f" --out {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}"


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, required=True)
    parser.add_argument("--after-src", type=Path, default=ROOT)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    sides = {"before": args.before_src.resolve(), "after": args.after_src.resolve()}
    seconds = {side: {name: [] for name in COMMANDS} for side in sides}
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as work:
        (Path(work) / "full").mkdir()
        (Path(work) / "full" / "old.txt").write_text("a user's file")
        for _ in range(args.rounds):
            for name, command in COMMANDS.items():
                for side, source in sides.items():
                    env = {**os.environ, "PYTHONPATH": str(source)}
                    start = time.perf_counter()
                    done = subprocess.run([sys.executable, "-m", "jaxmpc.cli", *command],
                                          env=env, cwd=work, capture_output=True, text=True)
                    seconds[side][name].append(time.perf_counter() - start)
                    if done.returncode not in (0, 2):
                        raise RuntimeError(f"{side} {name}: {done.stderr[-2000:]}")
    bench = {
        **record_header("cli_startup", args.before_src, args.after_src,
                        f"--rounds {args.rounds}" + _out_flag(args.out)),
        "load_average": {"start": load_start, "end": os.getloadavg()},
        "seconds": seconds,
        **medians_and_ranges(seconds),
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench


if __name__ == "__main__":
    main()
