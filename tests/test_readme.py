"""The README is a front page, and the documentation's code snippets run as written."""

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

from jaxmpc.report import MARKER

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: The pages whose Python snippets run in order, as a reader would run them.
SNIPPET_PAGES = ("docs/getting-started.md", "docs/tutorials/own-plant.md",
                 "docs/tutorials/live.md")


def python_blocks():
    return [block for page in SNIPPET_PAGES
            for block in re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), flags=re.S)]


def test_readme_first_lines_are_the_two_commands():
    block = re.search(r"```bash\n(.*?)```", README.read_text(), flags=re.S).group(1)
    lines = [line for line in block.strip().splitlines() if line.strip()]
    assert len(lines) == 2 and "jaxmpc run" in lines[0] and "pytest" in lines[1]


def test_readme_is_a_front_page():
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) <= 250
    top = "\n".join(lines[:40])
    assert "```bash" in top and "pytest" in top and "jaxmpc run" in top
    assert "**jaxmpc** is a JAX library" in top
    assert not re.search(r"20\d\d-\d\d-\d\d", text), "no dates on the front page"


def prose(text: str) -> str:
    """``text`` without its rendered sections, code blocks, inline code and link targets."""
    text = MARKER.sub("", text)
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`]*`", "", text)
    return re.sub(r"\]\([^)]*\)", "]", text)


def test_every_number_in_the_readme_is_rendered_from_an_artifact():
    stray = re.findall(r"(?<![\w.-])\d[\d.,]*", prose(README.read_text()))
    assert stray == [], f"numbers typed into the README, not rendered: {stray}"
    assert prose("a 3 `b 4` <!-- report:x -->\n5\n<!-- /report:x -->").split() == ["a", "3"]


NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_library_examples_run_in_order_and_print_what_they_say(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the snippets write files
    blocks = python_blocks()
    assert blocks
    namespace = {}  # later snippets build on earlier ones, as a reader would run them
    checked = 0
    for block in blocks:
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(block, "docs", "exec"), namespace)
        # Every print of a snippet says what it prints after "# ->" (rounded).
        said = [c.split("# ->", 1)[1] for c in block.splitlines() if "# ->" in c]
        if not said:
            continue
        want = [float(v) for text in said for v in NUMBER.findall(text)]
        got = [float(v) for v in NUMBER.findall(printed.getvalue())]
        assert len(got) == len(want), (printed.getvalue(), said)
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=6e-5)
        checked += 1
    assert checked == 4
