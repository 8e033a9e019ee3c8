"""Screenshots of the built docs site in a real headless browser, as a reader sees them.

    python -m reports.screenshots                  # build the site, shoot, write docs/screenshots/
    python -m reports.screenshots --site site/     # shoot an already built site

Chromium (Debian's ``chromium``) renders each page at 1,400 px wide. The screenshots are
the site's own record, not figures of a page: ``mkdocs.yml`` leaves the folder out of the
site.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from reports.artifacts import ROOT

#: The pages shot, by their path in the built site, and the file each screenshot is.
PAGES = {"index.html": "home.png",
         "getting-started/index.html": "getting-started.png",
         "reference/config/index.html": "config-reference.png",
         "studies/beyond-steady/index.html": "study-beyond-steady.png"}
WIDTH, HEIGHT = 1400, 2000
OUT = ROOT / "docs" / "screenshots"
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def browser() -> str:
    """The headless browser's executable; ``FileNotFoundError`` naming those tried."""
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    raise FileNotFoundError(f"no headless browser found (tried {', '.join(BROWSERS)}); "
                            f"on Debian: apt-get install chromium")


def build_site(folder: Path) -> Path:
    """The docs built by MkDocs in strict mode into ``folder``."""
    subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(folder)],
                   cwd=ROOT, check=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    return folder


def shoot(site: Path, out: Path = OUT, pages: dict = PAGES) -> list[Path]:
    """One screenshot per page of ``site`` into ``out`` (each written whole or not at all)."""
    executable = browser()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for page, name in pages.items():
        source = site / page
        if not source.is_file():
            raise ValueError(f"page {page!r} is not in the built site {site}")
        partial = out / f".{name}.partial.png"
        subprocess.run([executable, "--headless", "--no-sandbox", "--disable-gpu",
                        "--hide-scrollbars", f"--window-size={WIDTH},{HEIGHT}",
                        f"--screenshot={partial}", source.resolve().as_uri()],
                       check=True, capture_output=True, timeout=120)
        os.replace(partial, out / name)
        written.append(out / name)
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--site", type=Path, help="a built site (default: build one)")
    parser.add_argument("--out", type=Path, default=OUT, help="where the screenshots go")
    args = parser.parse_args(argv)
    if args.site:
        paths = shoot(args.site, args.out)
    else:
        with tempfile.TemporaryDirectory() as folder:
            paths = shoot(build_site(Path(folder) / "site"), args.out)
    for path in paths:
        print(path)


if __name__ == "__main__":
    main()
