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
    assert (tmp_path / "site" / "reference" / "config" / "index.html").is_file()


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
