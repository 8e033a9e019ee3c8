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


def record_header(module: str, before: Path, after: Path, options: str) -> dict:
    """What every before-and-after artifact opens with: the date, the machine, both sides'
    commits and the command (``python -m benchmarks.<module> --before-src <checkout of ...>``
    and ``options``)."""
    from benchmarks.seed import commit_of

    return {"date": time.strftime("%Y-%m-%d"),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores",
            "before_commit": commit_of(before), "after_commit": commit_of(after),
            "command": f"python -m benchmarks.{module} --before-src <checkout of "
                       f"{commit_of(before)[:7]}> {options}"}
