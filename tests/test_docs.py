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


def _bad_values(default):
    """Values a validated field of this default's type refuses: a negative or huge count, a
    NaN or negative number, a name nobody registers."""
    if isinstance(default, bool):
        return []
    if isinstance(default, int):
        return [-1, 10**12]
    if isinstance(default, float):
        return [float("nan"), -1.0]
    if isinstance(default, str):
        return ["\0no such name"]
    return []


def undeclared_but_validated() -> list[str]:
    """``section.key`` of every config field without a declared constraint that refuses a
    bad value anyway (its constraint would then be missing from the reference)."""
    from jaxmpc._checks import constraint_of

    found = []
    for table, cls in reference_docs._sections():
        try:
            base = cls()
        except ValueError:  # a section without defaults (a plant family names its kind)
            continue
        for field in reference_docs._fields(cls):
            if constraint_of(field) is not None:
                continue
            for value in _bad_values(getattr(base, field.name)):
                try:
                    dataclasses.replace(base, **{field.name: value})
                except ValueError:
                    found.append(f"{table}.{field.name}")
                    break
    return found


def test_every_validated_field_shows_its_constraint():
    """A field its dataclass validates declares that constraint, so the reference shows it
    (before, every [controller.search] key and move_penalty showed "-")."""
    assert undeclared_but_validated() == []
    text = reference_docs.config_reference()
    assert "| `n_starts` | integer | `1` | >= 1. |" in text
    assert "| `initial_step` | number | `0.25` | in (0, 1]. |" in text


def test_a_validated_field_without_its_constraint_is_found(monkeypatch):
    @dataclasses.dataclass(frozen=True)
    class Hidden:
        """A section.

        Attributes:
            count: checked by hand.
        """

        count: int = 1

        def __post_init__(self):
            if self.count < 1:
                raise ValueError(f"count must be >= 1; got {self.count}")

    monkeypatch.setattr(reference_docs, "_sections", lambda: [("hidden", Hidden)])
    assert undeclared_but_validated() == ["hidden.count"]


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
    # Every Markdown table rendered as a table: no pipe row left as a paragraph (a separator
    # unlike its header), and no source line swallowed as a row.
    pages = {str(page.relative_to(site)): page.read_text() for page in site.rglob("*.html")}
    unrendered = {page: re.findall(r"<p>\|[^<]*\|\s*-{3,}", html) for page, html in pages.items()}
    assert {page: found for page, found in unrendered.items() if found} == {}
    swallowed = {page: re.findall(r"<td>\(From ", html) for page, html in pages.items()}
    assert {page: found for page, found in swallowed.items() if found} == {}
    assert not (site / "screenshots").exists()
    if shutil.which("chromium"):  # a real browser renders the pages it is given
        from reports import screenshots
        shots = screenshots.shoot(site, tmp_path / "shots", {"index.html": "home.png"})
        assert shots[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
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
    # The site's own screenshots (reports.screenshots) are left out of the site: not figures.
    figures = sorted(p for p in (ROOT / "docs").rglob("*.png")
                     if "screenshots" not in p.relative_to(ROOT / "docs").parts)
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


#: The pages that report a measurement: the studies, the results, the benchmarks.
REPORT_PAGES = [*sorted((ROOT / "docs" / "studies").glob("*.md")), ROOT / "docs" / "results.md",
                ROOT / "docs" / "benchmarks.md"]
#: A report's sections, in this order; a "History" may follow them, and nothing else may.
REPORT_SECTIONS = ("Question", "Protocol", "Result", "Who wins where", "Reproduce")
DATE_OR_HASH = re.compile(r"\b20\d\d-\d\d-\d\d\b|\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b"
                          r"(?![^`]*`)")


def _report_parts(text: str) -> tuple[list[str], str, str]:
    """A report page's top-level section titles, its text before the History and the
    History itself (``""`` when it has none)."""
    before, _, history = text.partition("\n## History")
    titles = re.findall(r"^## (.+)$", before, flags=re.M)
    return titles, before, history


@pytest.mark.parametrize("page", REPORT_PAGES, ids=lambda p: p.name)
def test_every_study_and_benchmark_page_reads_as_a_report(page):
    """The question, the protocol, the result with a captioned figure, who wins where and a
    Reproduce block, in that order; dates, hashes and superseded runs only in a collapsed
    History at the page's end."""
    titles, before, history = _report_parts(page.read_text())
    assert tuple(titles) == REPORT_SECTIONS, titles
    result = before[before.index("\n## Result"):before.index("\n## Who wins where")]
    assert re.search(r"<figcaption>[^<]{20,}</figcaption>", result), "no captioned figure"
    reproduce = before[before.index("\n## Reproduce"):]
    assert "```bash" in reproduce
    assert DATE_OR_HASH.findall(before) == []
    if history:
        assert history.split("\n", 1)[1].lstrip().startswith("<details")
        assert "\n## " not in history.split("</details>")[-1]


def test_a_page_with_a_date_outside_its_history_or_a_missing_section_is_no_report():
    text = (ROOT / "docs" / "studies" / "honest-fit.md").read_text()
    titles, before, _ = _report_parts(text.replace("## Protocol", "## Setup"))
    assert tuple(titles) != REPORT_SECTIONS
    _, before, _ = _report_parts(text.replace("## Result", "## Result\n\nRun on 2026-12-18."))
    assert DATE_OR_HASH.findall(before) == ["2026-12-18"]
    assert DATE_OR_HASH.findall("the seed 0003062 and `git show 87a1b0e`") == []
    assert DATE_OR_HASH.findall("as committed at 6a77978") == ["6a77978"]
