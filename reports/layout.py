"""The code's own facts on the docs' pages: the floors of jaxmpc, top to bottom, as declared in
``pyproject.toml``'s import contract, each module with the first sentence of its docstring
(docs/layout.md), and what each file of a run folder is (docs/getting-started.md)."""

from __future__ import annotations

import ast
import re
import tomllib

from reports.artifacts import ROOT
from reports.reference import markdown_cell


def floors() -> list[list[str]]:
    """The contract's floors, top to bottom, each a list of module names under ``jaxmpc``."""
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"][
        "contracts"]
    (layers,) = [c for c in contracts if c["type"] == "layers"]
    return [[name.strip() for name in floor.split(":")] for floor in layers["layers"]]


def summary_of(module: str) -> str:
    """The first sentence of a module's (or package's) docstring."""
    path = ROOT / "jaxmpc" / f"{module}.py"
    if not path.exists():
        path = ROOT / "jaxmpc" / module / "__init__.py"
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    first = " ".join(doc.split("\n\n")[0].split())
    # The first sentence: up to a full stop before a capital ("paper eq. 3" is no end).
    sentence = re.split(r"(?<!eq)(?<!Fig)\.\s+(?=[A-Z])", first)[0].rstrip(".")
    return markdown_cell(sentence)


def floors_table() -> str:
    lines = ["| floor (top first) | module | what it is |", "|---|---|---|"]
    for number, floor in enumerate(floors()):
        for i, module in enumerate(floor):
            shown = f"`{module}/`" if (ROOT / "jaxmpc" / module).is_dir() else f"`{module}.py`"
            lines.append(f"| {len(floors()) - number if i == 0 else ''} | {shown} | "
                         f"{summary_of(module)}. |")
    return "\n".join(lines) + (
        "\n\n(From `pyproject.toml` (`[tool.importlinter]`) and the modules' docstrings; "
        "`lint-imports` checks it.)\n")


def run_files() -> str:
    """What each file of a run folder is: the run's own ``README.txt``
    (:data:`jaxmpc.records.RUN_FILES`)."""
    from jaxmpc.records import RUN_FILES

    lines = ["| file | what it is |", "|---|---|"]
    lines += [f"| `{name}` | {markdown_cell(text)} |" for name, text in RUN_FILES.items()]
    return "\n".join(lines) + ("\n\n(From `jaxmpc.records.RUN_FILES`; each run folder's "
                               "`README.txt` lists the same.)\n")


SECTIONS = {"floors": floors_table, "run-files": run_files}
