"""The wheel's long description (``README.pypi.md``): the README with no link or figure that
only resolves inside the checkout. A relative link keeps its text and names its file; a
relative figure becomes a line naming it. ``python -m reports`` writes it and ``--check``
compares it, so it never drifts from the README."""

from __future__ import annotations

import re

from reports.artifacts import ROOT

#: The file ``pyproject.toml``'s ``readme`` names.
LONG_DESCRIPTION = ROOT / "README.pypi.md"

_RELATIVE = r"(?!https?://|#|mailto:)([^)\s]+)"


def long_description(readme: str) -> str:
    """``readme`` with its relative figures and links made plain text."""
    text = re.sub(r"!\[([^\]]*)\]\(" + _RELATIVE + r"\)",
                  lambda m: f"*(Figure: {m[1]}; `{m[2]}` in the source distribution.)*", readme)
    return re.sub(r"(?<!!)\[([^\]]+)\]\(" + _RELATIVE + r"\)",
                  lambda m: f"{m[1]} (`{m[2]}`)", text)


def render_long_description() -> str:
    return long_description((ROOT / "README.md").read_text())
