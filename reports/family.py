"""The plant family (docs/studies/plant-family.md): the chemostat's settings judged on members
nobody tuned them for."""

from __future__ import annotations

from jaxmpc.report import family_table
from reports.artifacts import load, note, reproduce

#: The family's study artifacts: the members that informed the settings, and those held out.
FAMILY_STUDIES = {
    "choosing": "docs/results/chemostat_family_choosing.json",
    "held-out": "docs/results/chemostat_family_held_out.json",
}


def family_study(which: str) -> str:
    """The per-member and over-the-family table of one plant-family study artifact."""
    artifact = FAMILY_STUDIES[which]
    return family_table(load(artifact)) + note(artifact)


SECTIONS = {
    "reproduce-plant-family": lambda: reproduce("docs/results/chemostat_family_choosing.json",
                                                "docs/results/chemostat_family_held_out.json",
                                                "docs/results/van_de_vusse_study.json"),
    "family-choosing": lambda: family_study("choosing"),
    "family-held-out": lambda: family_study("held-out"),
}
