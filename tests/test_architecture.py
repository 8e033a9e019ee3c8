"""Dependencies point one way, and no plant is special-cased below the experiment layer."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "jaxmpc"
GENERIC = ["plant.py", "excitation.py", "costs.py", "features.py", "learning_set.py",
           "parameterisation.py", "controller.py", "closed_loop.py", "live.py",
           "persistence.py", "diagnostics.py", "surrogates/forest.py", "surrogates/mlp.py",
           "optimisers/torczon.py", "optimisers/gradient.py"]


def imported_modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)


@pytest.mark.parametrize("module", GENERIC)
def test_learning_control_and_loop_modules_know_no_example_plant(module):
    path = PACKAGE / module
    imports = list(imported_modules(path))
    assert not [m for m in imports if m.startswith("jaxmpc.plants")], imports
    assert not [m for m in imports if m.startswith(("jaxmpc.experiment", "jaxmpc.cli",
                                                    "jaxmpc.config", "jaxmpc.plots"))]
    # Identifiers and non-docstring constants: docstrings may mention the CSTR as an example.
    tree = ast.parse(path.read_text())
    docstrings = {id(node.value) for node in ast.walk(tree)
                  if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)}
    words = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            words.append(node.id)
        elif isinstance(node, ast.Attribute):
            words.append(node.attr)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            words.append(node.name)
        elif isinstance(node, ast.Constant) and id(node) not in docstrings:
            words.append(repr(node.value))
    text = " ".join(words).lower()
    for word in ("cstr", "chemostat", "bailey", "0.049", "0.449"):
        assert word not in text, (module, word)
