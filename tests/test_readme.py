"""The README's code snippets run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_first_lines_are_the_two_commands():
    block = re.search(r"```bash\n(.*?)```", README.read_text(), flags=re.S).group(1)
    lines = [line for line in block.strip().splitlines() if line.strip()]
    assert len(lines) == 2 and "jaxmpc run" in lines[0] and "pytest" in lines[1]


def test_library_examples_run_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the snippets write files
    blocks = python_blocks()
    assert blocks
    namespace = {}  # later snippets build on earlier ones, as a reader would run them
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
