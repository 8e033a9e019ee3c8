"""Dependencies point one way, and no plant is special-cased below the experiment layer."""

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "jaxmpc"
#: The modules that may name a plant: the plants themselves, the registry that resolves a
#: plant's name, the front door that exports them, and the template a user starts a plant from.
NAMES_PLANTS = ("plants", "registry.py", "__init__.py", "templates")
#: Every other module: the floors of pyproject.toml's import contract (tests/test_layers.py).
PLANT_FREE = sorted(str(path.relative_to(PACKAGE)) for path in PACKAGE.rglob("*.py")
                    if str(path.relative_to(PACKAGE)).split("/")[0] not in NAMES_PLANTS)
ROOT = PACKAGE.parent
#: Where benchmarks and examples come in: the public pipeline and the layer's public modules.
PIPELINE_INTERNALS = ("jaxmpc.pipeline_steps", "jaxmpc.check_runs", "jaxmpc.iterate",
                      "jaxmpc.scenarios", "jaxmpc.scenario_runs", "jaxmpc.records")
#: NamedTuple's public API (its names start with an underscore so as not to clash).
NAMEDTUPLE_API = {"_replace", "_asdict", "_fields", "_make", "_field_defaults"}


def imported_modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)


def code_words(path) -> str:
    """Identifiers and non-docstring constants of a module, lower-cased."""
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
    return " ".join(words).lower()


PLANT_WORDS = ("cstr", "chemostat", "bailey", "0.049", "0.449", "0.0846", "0.097")


@pytest.mark.parametrize("module", PLANT_FREE)
def test_no_module_but_the_plants_and_their_registry_names_a_plant(module):
    """Plants come from the config, by name or factory: below the registry no module imports
    an example plant or holds one of its constants (docstrings may cite the CSTR)."""
    path = PACKAGE / module
    imports = list(imported_modules(path))
    assert not [m for m in imports if m.startswith("jaxmpc.plants")], imports
    text = code_words(path)
    for word in PLANT_WORDS:
        assert word not in text, (module, word)


def test_no_plant_constant_outside_its_plant_module():
    for path in PACKAGE.rglob("*.py"):
        if path.parent.name == "plants":
            continue
        text = code_words(path)
        for word in ("0.084638", "0.097", "(0.1, 0.1, 0.15)", "0.05, 0.4"):
            assert word not in text, (path.name, word)


def python_files(*folders):
    for folder in folders:
        yield from sorted((ROOT / folder).rglob("*.py"))


def private_crossings(path: Path) -> list[str]:
    """``x._name`` on anything but ``self`` / ``cls``, and ``from m import _name`` from
    another module: a private name used outside its class or module."""
    tree = ast.parse(path.read_text())
    defined = {node.name for node in ast.walk(tree)
               if isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module != "__future__":
            found += [f"from {node.module} import {a.name}" for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]
        elif isinstance(node, ast.Attribute):
            name = node.attr
            if (name.startswith("_") and not name.startswith("__")
                    and name not in NAMEDTUPLE_API
                    and not (isinstance(node.value, ast.Name)
                             and node.value.id in ("self", "cls"))
                    and name not in defined):
                found.append(f"{ast.unparse(node)} (line {node.lineno})")
    return found


def test_no_private_name_is_used_outside_its_class_or_module():
    crossings = {str(path.relative_to(ROOT)): private_crossings(path)
                 for path in python_files("jaxmpc", "benchmarks", "examples", "reports")}
    assert {k: v for k, v in crossings.items() if v} == {}


def test_the_private_crossing_check_finds_one(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from jaxmpc.closed_loop import _gathered\nrun._place(1)\nself._ok()\n"
                   "t._replace(a=1)\n")
    assert private_crossings(bad) == ["from jaxmpc.closed_loop import _gathered",
                                      "run._place (line 2)"]


def registered_names() -> set[str]:
    from jaxmpc.optimisers import SOLVERS
    from jaxmpc.surrogates import SURROGATES

    return set(SOLVERS) | set(SURROGATES)


def name_comparisons(path: Path, names: set[str]) -> list[str]:
    """Comparisons (``==``, ``!=``, ``in``, ``not in``) of anything with a registered solver
    or surrogate name, or a part of one (``"gradient" in solver``)."""
    parts = names | {part for name in names for part in name.split("+")}
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if any(isinstance(o, ast.Constant) and o.value in parts for o in operands):
                found.append(f"{ast.unparse(node)} (line {node.lineno})")
    return found


def test_no_solver_or_surrogate_name_is_compared_outside_the_registries():
    names = registered_names()
    registries = {PACKAGE / "surrogates", PACKAGE / "optimisers"}
    found = {str(path.relative_to(ROOT)): name_comparisons(path, names)
             for path in python_files("jaxmpc", "benchmarks", "examples", "reports")
             if path.parent not in registries}
    assert {k: v for k, v in found.items() if v} == {}


def test_the_name_comparison_check_finds_one(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('a = kind == "forest"\nb = "gradient" in solver\nc = x == "other"\n')
    assert name_comparisons(bad, {"forest", "torczon+gradient"}) == [
        "kind == 'forest' (line 1)", "'gradient' in solver (line 2)"]


def internal_imports(path: Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module in PIPELINE_INTERNALS:
            found.append(f"from {node.module} import ...")
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name in PIPELINE_INTERNALS]
    return found


def test_benchmarks_and_examples_use_the_public_pipeline():
    found = {str(path.relative_to(ROOT)): internal_imports(path)
             for path in python_files("benchmarks", "examples")}
    assert {k: v for k, v in found.items() if v} == {}


def test_the_internal_import_check_finds_one(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from jaxmpc.pipeline_steps import prepare\nimport jaxmpc.iterate\n"
                   "from jaxmpc.pipeline import train\n")
    assert internal_imports(bad) == ["from jaxmpc.pipeline_steps import ...", "jaxmpc.iterate"]


def flag_mentions(path: Path) -> list[str]:
    """Non-docstring string constants of a module that name a command-line flag."""
    tree = ast.parse(path.read_text())
    docstrings = {id(node.value) for node in ast.walk(tree)
                  if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)}
    return [node.value for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and id(node) not in docstrings and re.search(r"(^|\s)--[a-z]", node.value)]


def test_only_the_command_line_speaks_of_flags():
    """The library's errors name its arguments; the command line says them as its flags."""
    found = {str(path.relative_to(ROOT)): flag_mentions(path)
             for path in python_files("jaxmpc") if path.name not in ("cli.py", "__main__.py")}
    assert {k: v for k, v in found.items() if v} == {}


def test_the_flag_check_finds_one(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('"""Run with --out."""\nraise ValueError("pass --force to replace it")\n')
    assert flag_mentions(bad) == ["pass --force to replace it"]


def test_the_front_door_is_small_and_every_name_resolves():
    """``jaxmpc`` exports the front door (at most 40 names); the rest lives in namespaces."""
    import jaxmpc

    assert len(jaxmpc.__all__) <= 40
    for name in jaxmpc.__all__:
        assert getattr(jaxmpc, name) is not None, name
    for namespace in ("plants", "search", "surrogates", "controllers"):
        assert getattr(jaxmpc, namespace).__name__ == f"jaxmpc.{namespace}"
