"""A command line that answers at once: ``--version``, ``--help``, ``list`` and ``new``
import no numerical library, and a run into an ``--out`` that already holds files, or with a
config that does not hold, is refused before JAX is imported. Checked through
``sys.modules`` in a fresh process, not timed."""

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


#: What a refusal must not have imported.
NUMERICAL = {"jax", "jaxlib", "sklearn", "flax", "optax", "diffrax"}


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
    assert not NUMERICAL & set(result["loaded"]), result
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


@pytest.mark.parametrize("argv, message", [
    (["run", "paper_dof2", "--set", "excitation.n_sample=3"], "unknown key(s) ['n_sample']"),
    (["run", "beyond_steady", "--set", "surrogate.mlp.widths=[0]"], "widths"),
    (["run", "paper_dof2", "--set", "excitation.n_samples=-3"], "n_samples"),
    (["run", "paper_dof2", "--set", "closed_loop.t_final=nan"], "t_final"),
    (["study", "beyond_steady", "--set", "iterate.check.n_states=0"], "n_states"),
    (["study", "beyond_steady", "--variants", "nope"], "no such variant(s) in [study]: ['nope']"),
    (["study", "beyond_steady", "--data-seeds", "-1"], "--data-seeds"),
])
def test_a_config_error_is_refused_before_jax_is_imported(argv, message, tmp_path):
    # The config's sections are the library's dataclasses, declared beside the JAX code that
    # uses them; those modules import JAX, flax, optax and diffrax at first use
    # (jaxmpc._lazy), so reading and refusing a config loads none of them.
    result = probe([*argv, "--out", "out"], tmp_path)
    assert result["code"] == 2 and message in result["err"], result
    assert not NUMERICAL & set(result["loaded"]), result
    assert not (tmp_path / "out").exists()


def test_a_config_is_read_checked_and_changed_without_jax():
    # The library's edge as the command line's: a config read, changed and checked in a
    # fresh process imports no numerical library but numpy.
    code = """
import json, sys
from jaxmpc.config import load_config
config = load_config("beyond_steady").with_values({"iterate.rounds": 2})
try:
    config.with_values({"features.horizon": 0})
    refused = False
except ValueError:
    refused = True
print(json.dumps({"rounds": config.iterate.rounds, "refused": refused,
                  "loaded": sorted(m for m in sys.modules if m.split(".")[0] in %r)}))
""" % sorted(NUMERICAL)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert json.loads(done.stdout) == {"rounds": 2, "refused": True, "loaded": []}
