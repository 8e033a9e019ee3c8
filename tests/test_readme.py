"""The README's code snippets run as written."""

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_first_lines_are_the_two_commands():
    block = re.search(r"```bash\n(.*?)```", README.read_text(), flags=re.S).group(1)
    lines = [line for line in block.strip().splitlines() if line.strip()]
    assert len(lines) == 2 and "jaxmpc run" in lines[0] and "pytest" in lines[1]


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
            exec(compile(block, str(README), "exec"), namespace)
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
