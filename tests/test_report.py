"""The README's results tables are what the committed JSON artifacts render."""

import re
from pathlib import Path

import pytest

from benchmarks.report import MARKER, SECTIONS, differing_sections, render

README = Path(__file__).resolve().parent.parent / "README.md"


def test_every_table_section_is_in_the_readme_and_rendered_from_its_artifacts():
    text = README.read_text()
    assert sorted(m["name"] for m in MARKER.finditer(text)) == sorted(SECTIONS)
    assert differing_sections(text) == [], "run python -m benchmarks.report"
    assert render(text) == text


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_a_number_edited_by_hand_is_caught(name):
    text = README.read_text()
    match = next(m for m in MARKER.finditer(text) if m["name"] == name)
    body = match["body"]
    rows = body.index("|---")  # the first digit of the table's first data row
    digit = re.compile(r"\d").search(body, body.index("\n", rows))
    position = match.start("body") + digit.start()
    edited = text[:position] + str((int(text[position]) + 1) % 10) + text[position + 1:]
    assert differing_sections(edited) == [name]


def test_the_side_by_side_table_of_benchmarks_results_md_is_rendered_too():
    results = README.parent / "benchmarks" / "results.md"
    text = results.read_text()
    assert "<!-- report:speed-baseline -->" in text
    assert differing_sections(text) == []


def test_an_unknown_section_is_an_error():
    with pytest.raises(ValueError, match="no renderer"):
        render("<!-- report:nope -->\n<!-- /report:nope -->")
