"""The docs: every config field documented, the reference pages generated, the site built
in strict mode (CI runs ``mkdocs build --strict``; here when MkDocs is installed)."""

import dataclasses
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from reports import reference as reference_docs

ROOT = Path(__file__).resolve().parent.parent


def test_every_config_field_is_documented():
    assert reference_docs.undocumented() == []
    text = reference_docs.config_reference()
    for table in ("plant", "excitation", "surrogate.mlp", "controller.search", "study"):
        assert f"### `[{table}]`" in text
    assert "| `switch_margin` | number | `0.0` |" in text


def test_an_undocumented_field_fails(monkeypatch):
    from jaxmpc._checks import at_least, setting

    @dataclasses.dataclass(frozen=True)
    class Extra:
        """A section.

        Attributes:
            documented: it is.
        """

        documented: int = setting(1, at_least(1))
        forgotten: int = 2

    monkeypatch.setitem(reference_docs.CONFIG_SECTIONS, "extra", Extra)
    assert reference_docs.undocumented() == ["extra.forgotten"]
    # The constraint column is the field's declared constraint.
    assert "| `documented` | integer | `1` | >= 1. | it is. |" in reference_docs.config_reference()


def test_constraints_are_declared_in_field_metadata_not_in_docstrings():
    """A constraint is declared once, where the field is, and checked from there."""
    for path in sorted((ROOT / "jaxmpc").rglob("*.py")):
        assert not re.search(r"^\s+(\w+:.*)?Constraint: ", path.read_text(), re.M), path.name


def test_every_page_is_in_the_navigation():
    nav = (ROOT / "mkdocs.yml").read_text()
    pages = [p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")]
    assert pages and all(page in nav for page in pages), pages


@pytest.mark.skipif(shutil.which("mkdocs") is None, reason="MkDocs not installed (.[docs])")
def test_the_site_builds_in_strict_mode(tmp_path):
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
                          timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    site = tmp_path / "site"
    assert (site / "reference" / "config" / "index.html").is_file()
    # Docstrings cross-reference in Markdown ([`name`][jaxmpc.module.name], which the strict
    # build resolves): no Sphinx role reaches a page as raw text.
    raw = {str(page.relative_to(site)): re.findall(r":(?:class|func|data|mod|meth|attr):",
                                                   page.read_text())
           for page in site.rglob("*.html")}
    assert {page: found for page, found in raw.items() if found} == {}
    api = (site / "reference" / "api" / "controllers" / "index.html").read_text()
    assert 'class="autorefs' in api or "autorefs-internal" in api  # links, not text


def test_no_page_config_or_module_cites_a_file_outside_the_repository():
    root = Path(__file__).resolve().parent.parent
    cited = []
    for pattern in ("docs/**/*.md", "configs/*.toml", "studies/**/*.toml", "jaxmpc/**/*.py",
                    "README.md"):
        for path in root.glob(pattern):
            if "shared/reference" in path.read_text():
                cited.append(str(path.relative_to(root)))
    assert cited == []


def test_every_table_has_a_separator_like_its_header_and_no_line_glued_under_it():
    root = Path(__file__).resolve().parent.parent
    bad = []
    for path in [*root.glob("docs/**/*.md"), root / "README.md"]:
        lines = path.read_text().splitlines()
        for i, line in enumerate(lines[1:], start=1):
            above = lines[i - 1]
            if re.match(r"^\|\s*:?-{3,}", line) and above.startswith("|"):
                if above.strip().strip("|").count("|") != line.strip().strip("|").count("|"):
                    bad.append(f"{path.name}:{i + 1}: header and separator differ")
            if above.startswith("|") and line and not line.startswith(("|", "<!--")):
                bad.append(f"{path.name}:{i + 1}: a line glued under a table: {line[:40]}")
    assert bad == []


def test_every_figure_under_docs_is_shown_by_a_page_with_a_caption_or_alt_text():
    pages = "\n".join(p.read_text() for p in [*(ROOT / "docs").rglob("*.md"), ROOT / "README.md"])
    shown = set(re.findall(r"!\[[^\]]+\]\(([^)]+\.png)\)", pages))
    figures = sorted(p for p in (ROOT / "docs").rglob("*.png"))
    assert figures
    unshown = [str(f.relative_to(ROOT)) for f in figures
               if not any(s.endswith(f.name) for s in shown)]
    assert unshown == []


def test_no_reference_tutorial_or_first_steps_page_holds_a_date_or_a_commit_hash():
    """History belongs to the studies' pages and to git: the pages a user works from hold
    what is true now."""
    pages = [*(ROOT / "docs" / "reference").rglob("*.md"), *(ROOT / "docs" / "tutorials").glob("*.md"),
             ROOT / "docs" / "getting-started.md", ROOT / "docs" / "index.md"]
    found = {str(p.relative_to(ROOT)): re.findall(r"\b20\d\d-\d\d-\d\d\b|\b[0-9a-f]{7,40}\b(?![^`]*`)",
                                                  p.read_text()) for p in pages}
    assert {page: hits for page, hits in found.items() if hits} == {}


def test_every_attribute_or_argument_has_an_entry_of_its_own():
    """``u_lo, u_hi: ...`` parses as one attribute named ``u_lo,`` of type ``u_hi``: each
    name gets its own line."""
    grouped = [f"{path.name}:{i + 1}" for path in sorted((ROOT / "jaxmpc").rglob("*.py"))
               for i, line in enumerate(path.read_text().splitlines())
               if re.match(r"^ {8}[a-z_]\w*(, [a-z_]\w*)+: ", line)]
    assert grouped == []
