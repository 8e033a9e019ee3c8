"""The import graph of ``jaxmpc/`` is a stack of floors, declared once, in ``pyproject.toml``
(``[tool.importlinter]``) and checked by import-linter: every module has a floor, a module
imports only its own floor's modules or those of floors below it, and no modules of one
package import each other in a circle. Every import counts: at the top of a module, inside a
function (the command line's lazy ones) and under ``TYPE_CHECKING``. The check is shown to
fail on a copy of the package with an import that climbs a floor and with a module that has
no floor."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from reports.layout import floors

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = ROOT / "pyproject.toml"


def lint_imports(checkout: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the package under ``checkout`` (found first on the path)."""
    return subprocess.run([sys.executable, "-c", "from importlinter.cli import lint_imports_command;"
                           "lint_imports_command()", "--config", str(checkout / "pyproject.toml"),
                           "--no-cache"],
                          cwd=checkout, capture_output=True, text=True,
                          env={"PYTHONPATH": str(checkout), "PATH": "/usr/bin:/bin"})


def test_the_floors_are_kept():
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


def test_every_module_has_one_floor():
    declared = [name for floor in floors() for name in floor]
    assert len(declared) == len(set(declared))
    tops = {p.stem if p.is_file() else p.name for p in (ROOT / "jaxmpc").iterdir()
            if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").exists()}
    assert tops - {"templates"} == set(declared)


@pytest.fixture
def copy_of_the_package(tmp_path):
    shutil.copytree(ROOT / "jaxmpc", tmp_path / "jaxmpc",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(PYPROJECT, tmp_path / "pyproject.toml")
    return tmp_path


def test_an_import_that_climbs_a_floor_under_type_checking_breaks_it(copy_of_the_package):
    plant = copy_of_the_package / "jaxmpc" / "plant.py"
    plant.write_text(plant.read_text() + "\nfrom typing import TYPE_CHECKING\n"
                     "if TYPE_CHECKING:\n    from jaxmpc.config import ExperimentConfig\n")
    result = lint_imports(copy_of_the_package)
    assert result.returncode == 1
    assert "jaxmpc.plant -> jaxmpc.config" in result.stdout, result.stdout


def test_a_module_with_no_floor_breaks_it(copy_of_the_package):
    (copy_of_the_package / "jaxmpc" / "helpers.py").write_text("VALUE = 1\n")
    result = lint_imports(copy_of_the_package)
    assert result.returncode == 1
    assert "jaxmpc.helpers" in result.stdout, result.stdout
