"""A command line that answers at once: ``--version``, ``--help``, ``list`` and ``new``
import no numerical library, and a run into an ``--out`` that already holds files is refused
before JAX is imported. Checked through ``sys.modules`` in a fresh process, not timed."""

import json
import subprocess
import sys

import pytest

PROBE = """
import contextlib, io, json, sys
from jaxmpc.cli import main
out, err = io.StringIO(), io.StringIO()
try:
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(sys.argv[1:])
except SystemExit as stop:
    code = stop.code
loaded = [m for m in ("jax", "jaxlib", "sklearn", "flax", "optax", "diffrax", "numpy",
                      "matplotlib", "scipy") if m in sys.modules]
print(json.dumps({"code": code, "loaded": loaded, "out": out.getvalue(),
                  "err": err.getvalue()}))
"""


def probe(argv, cwd) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=cwd, capture_output=True,
                          text=True, check=True)
    return json.loads(done.stdout)


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["list"], ["run", "--help"],
                                  ["new", "my_plant"]])
def test_the_quick_commands_import_no_numerical_library(argv, tmp_path):
    result = probe(argv, tmp_path)
    assert result["code"] in (0, None), result
    assert result["loaded"] == [], result
    if argv == ["list"]:
        assert "paper_dof2" in result["out"]
    if argv == ["new", "my_plant"]:
        assert (tmp_path / "my_plant" / "config.toml").read_text().endswith("\n")


def test_a_full_out_folder_is_refused_before_jax_is_imported(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "old.txt").write_text("keep")
    result = probe(["run", "paper_dof2", "--out", "out"], tmp_path)
    assert result["code"] == 2 and "already holds files; pass --force" in result["err"]
    assert not {"jax", "sklearn", "flax"} & set(result["loaded"]), result
    assert (tmp_path / "out" / "old.txt").read_text() == "keep"


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["study", "--help"]])
def test_help_prints_no_markup_and_ends_with_examples(argv, tmp_path):
    out = probe(argv, tmp_path)["out"]
    assert "``" not in out and ":class:" not in out and ":func:" not in out
    if argv != ["--help"]:
        assert "example: jaxmpc " in out


def test_run_name_help_gives_that_settings_summary(tmp_path):
    out = probe(["run", "paper_dof2", "--help"], tmp_path)["out"]
    assert "paper_dof2: The paper's setting A (Fig. 6): knots {0, 10}" in out


def test_a_config_error_is_refused_before_scikit_learn_is_imported(tmp_path):
    # The config's sections are the library's dataclasses, so judging a key loads jax; the
    # forest's scikit-learn (about 2 s) is imported by a fit alone.
    result = probe(["run", "paper_dof2", "--set", "excitation.n_sample=3", "--out", "out"],
                   tmp_path)
    assert result["code"] == 2 and "unknown key(s) ['n_sample']" in result["err"], result
    assert "sklearn" not in result["loaded"], result
    assert not (tmp_path / "out").exists()
