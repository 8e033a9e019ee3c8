"""The docs' generated parts, rendered from the committed artifacts.

Every table of results in the README and the docs sits between two markers
(:data:`jaxmpc.report.MARKER`) and is rendered by the section of that name, from committed
JSON only (under ``benchmarks/`` or ``docs/results/``), each citing the command its
artifact records. One module per topic declares its sections; :data:`SECTIONS` gathers them.

    python -m reports            # rewrite every document's sections
    python -m reports --check    # exit 1 (naming the sections) where a document differs

benchmarks/ measures and writes artifacts; it renders nothing.
"""

from __future__ import annotations

from reports import (
    beyond_steady,
    family,
    headline,
    honest_fit,
    layout,
    peers,
    reference,
    rematch,
    results,
    speed,
    timings,
)
from reports.artifacts import ROOT

TOPICS = (headline, reference, results, beyond_steady, honest_fit, family, peers, rematch,
          speed, timings, layout)


def _gathered() -> dict:
    sections = {}
    for topic in TOPICS:
        clash = set(sections) & set(topic.SECTIONS)
        if clash:
            raise ValueError(f"{topic.__name__} declares sections already declared: {clash}")
        sections.update(topic.SECTIONS)
    return sections


#: Every section's renderer, by the name its markers carry.
SECTIONS = _gathered()

#: The files whose marked sections are rendered: the README, every page of the docs, and
#: benchmarks/results.md.
DOCUMENTS = (ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
             ROOT / "benchmarks" / "results.md")
