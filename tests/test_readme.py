"""The README is a front page, and the documentation's code snippets run as written."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxmpc.report import MARKER

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: The pages whose Python snippets run in order, as a reader would run them.
SNIPPET_PAGES = ("docs/getting-started.md", "docs/tutorials/own-plant.md",
                 "docs/tutorials/live.md")


#: Runs the snippets of blocks.json in order in one namespace, in this folder, and writes what
#: each printed to printed.json.
RUN_BLOCKS = """\
import contextlib, io, json
namespace, printed = {}, []
for block in json.load(open("blocks.json")):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(block, "docs", "exec"), namespace)
    printed.append(out.getvalue())
json.dump(printed, open("printed.json", "w"))
"""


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
def test_library_examples_run_in_order_and_print_what_they_say(tmp_path):
    # In a fresh Python process, as a reader runs them: the figures of a learned controller
    # follow every bit of its fit, and a test process's state (the devices an earlier test
    # split the CPU into, the compiler flags of the suite) moves them. Later snippets build
    # on earlier ones: one namespace for all, each block's output apart.
    blocks = python_blocks()
    assert blocks
    (tmp_path / "blocks.json").write_text(json.dumps(blocks))
    (tmp_path / "run_blocks.py").write_text(RUN_BLOCKS)
    env = {k: v for k, v in os.environ.items()
           if k not in ("XLA_FLAGS", "JAX_DISABLE_MOST_OPTIMIZATIONS")
           and not k.startswith("JAXMPC_TESTS_")}
    done = subprocess.run([sys.executable, "run_blocks.py"], cwd=tmp_path, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-4000:]
    outputs = json.loads((tmp_path / "printed.json").read_text())
    checked = 0
    for block, printed in zip(blocks, outputs, strict=True):
        # Every print of a snippet says what it prints after "# ->" (rounded).
        said = [c.split("# ->", 1)[1] for c in block.splitlines() if "# ->" in c]
        if not said:
            continue
        want = [float(v) for text in said for v in NUMBER.findall(text)]
        got = [float(v) for v in NUMBER.findall(printed)]
        assert len(got) == len(want), (printed, said)
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=6e-5)
        checked += 1
    assert checked == 4
