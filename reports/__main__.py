"""``python -m reports [--check] [--readme FILE]``: render the documents' marked sections."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jaxmpc.atomic import write_text_atomic
from jaxmpc.report import differing_sections, render
from reports import DOCUMENTS, SECTIONS
from reports.long_description import LONG_DESCRIPTION, render_long_description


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
    if not args.readme:  # the wheel's long description follows the README as rendered
        if args.check:
            if not LONG_DESCRIPTION.exists() or \
                    LONG_DESCRIPTION.read_text() != render_long_description():
                print(f"{LONG_DESCRIPTION.name} differs from the README; run python -m "
                      f"reports", file=sys.stderr)
                status = 1
        else:
            write_text_atomic(LONG_DESCRIPTION, render_long_description())
    return status


if __name__ == "__main__":
    raise SystemExit(main())
