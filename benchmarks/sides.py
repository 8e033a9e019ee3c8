"""Before-and-after benchmarks: one script run on each side's checkout, in a fresh process,
the sides alternated round by round."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable


def alternate(sides: dict[str, Path], rounds: int, script: str,
              argv_of: Callable[[str], list[str]], env_of: Callable[[str, Path], dict] | None
              = None, cwd_of: Callable[[str], Path | None] | None = None,
              show: Callable[[str, dict], str] | None = None) -> dict[str, list[dict]]:
    """Run ``script`` (Python source that prints one JSON line last) ``rounds`` times per side,
    alternated, each a fresh process with ``PYTHONPATH`` at the side's checkout.

    ``argv_of(side)``: its arguments; ``env_of(side, work)``: extra environment (``work``: a
    temporary folder for the whole benchmark); ``cwd_of(side)``: its working directory;
    ``show(side, result)``: a line printed after each run. Returns ``{side: [the JSON of each
    round]}``; a failed run raises ``RuntimeError`` with its stderr's end."""
    runs = {side: [] for side in sides}
    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / "one_side.py"
        path.write_text(script)
        for _ in range(rounds):
            for side, source in sides.items():
                env = {**os.environ, "PYTHONPATH": str(source),
                       **(env_of(side, Path(work)) if env_of else {})}
                done = subprocess.run([sys.executable, str(path), *argv_of(side)], env=env,
                                      capture_output=True, text=True,
                                      cwd=cwd_of(side) if cwd_of else None)
                if done.returncode:
                    raise RuntimeError(f"{side}: {done.stderr[-3000:]}")
                runs[side].append(json.loads(done.stdout.splitlines()[-1]))
                if show:
                    print(side, show(side, runs[side][-1]), flush=True)
    return runs


def machine_header() -> dict:
    """What every timing artifact opens with: the date and the machine."""
    return {"date": time.strftime("%Y-%m-%d"),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores"}


def record_header(module: str, before: Path, after: Path, options: str) -> dict:
    """What every before-and-after artifact opens with: the date, the machine, both sides'
    commits and the command (``python -m benchmarks.<module> --before-src <checkout of ...>``
    and ``options``)."""
    from benchmarks.seed import commit_of

    return {**machine_header(),
            "before_commit": commit_of(before), "after_commit": commit_of(after),
            "command": f"python -m benchmarks.{module} --before-src <checkout of "
                       f"{commit_of(before)[:7]}> {options}"}


def medians_and_ranges(seconds: dict[str, dict[str, list[float]]]) -> dict:
    """``{"median_s", "range_s"}`` of ``seconds`` (``{side: {what: [s, ...]}}``): per side and
    timed thing, the median and ``[min, max]`` of its runs."""
    import statistics

    return {"median_s": {side: {k: statistics.median(v) for k, v in rows.items()}
                         for side, rows in seconds.items()},
            "range_s": {side: {k: [min(v), max(v)] for k, v in rows.items()}
                        for side, rows in seconds.items()}}


def timed_calls(module: str, script: str, calls: tuple[str, ...], argv, description: str,
                agreed: Callable[[dict[str, list[dict]]], dict]) -> dict:
    """A before-and-after benchmark of ``script`` (whose last JSON line holds ``"seconds"``,
    one per name of ``calls``), each side a fresh process without a compilation cache, the
    sides alternated: parses ``--before-src``, ``--after-src``, ``--rounds`` and ``--out``
    from ``argv``, writes and returns the record (seconds, medians and ranges per side and
    call). ``agreed(runs)``: what both sides must agree on, as the record's extra fields
    (``RuntimeError`` where they do not)."""
    import argparse

    from benchmarks.seed import ROOT
    from jaxmpc.atomic import write_text_atomic

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--before-src", type=Path, required=True)
    parser.add_argument("--after-src", type=Path, default=ROOT)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / f"{module}.json")
    args = parser.parse_args(argv)
    sides = {"before": args.before_src.resolve(), "after": args.after_src.resolve()}
    load_start = os.getloadavg()
    # No persistent cache: the first call pays its compilation, as a user's first run does.
    runs = alternate(sides, args.rounds, script, lambda side: [],
                     env_of=lambda side, work: {"JAXMPC_COMPILATION_CACHE": "off",
                                                "JAX_COMPILATION_CACHE_DIR": ""},
                     show=lambda side, run: f"{side}: {run['seconds']}")
    extra = agreed(runs)
    seconds = {side: {call: [run["seconds"][i] for run in rows] for i, call in enumerate(calls)}
               for side, rows in runs.items()}
    bench = {
        **record_header(module, args.before_src, args.after_src, f"--rounds {args.rounds}"),
        "load_average": {"start": load_start, "end": os.getloadavg()},
        **extra,
        "seconds": seconds,
        **medians_and_ranges(seconds),
    }
    write_text_atomic(args.out, json.dumps(bench, indent=2))
    return bench
