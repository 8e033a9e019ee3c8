"""``python -m reports [--check] [--readme FILE]``: render the documents' marked sections."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jaxmpc.atomic import write_text_atomic
from jaxmpc.report import differing_sections, render
from reports import DOCUMENTS, SECTIONS


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reports",
                                     description="Render the documents' tables from the "
                                                 "committed artifacts.")
    parser.add_argument("--readme", default=None,
                        help="render this file only (default: README.md, docs/**/*.md and "
                             "benchmarks/results.md)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a document differs from the rendered tables")
    args = parser.parse_args(argv)
    paths = [Path(args.readme)] if args.readme else list(DOCUMENTS)
    status = 0
    for path in paths:
        text = path.read_text()
        if args.check:
            stale = differing_sections(text, SECTIONS)
            if stale:
                print(f"{path.name}: sections differ from their artifacts: {stale}; run "
                      f"python -m reports", file=sys.stderr)
                status = 1
        else:
            write_text_atomic(path, render(text, SECTIONS))
    return status


if __name__ == "__main__":
    raise SystemExit(main())
