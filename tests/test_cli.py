"""The command line behaves like a tool: a version, help with examples, built-in settings,
a new-plant template that runs as written, one-line failures with exit status 2."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from jaxmpc import __version__
from jaxmpc.cli import main
from jaxmpc.config import builtin_settings

ROOT = Path(__file__).resolve().parent.parent


def test_version_and_help_with_an_example_per_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.strip() == f"jaxmpc {__version__}"
    for command in ("run", "study", "list", "new"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert f"example: jaxmpc {command}" in capsys.readouterr().out


def test_list_shows_every_built_in_setting_with_one_line(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(builtin_settings())
    assert all(len(line.split()) > 3 for line in lines)


@pytest.mark.parametrize("argv, message", [
    (["run", "paper_dof3"], "config file not found: 'paper_dof3', and no built-in setting"),
    (["run", "paper_dof2", "--set", "excitation.n_sample=3"], r"unknown key\(s\) \['n_sample'\]"),
    (["run", "paper_dof2", "--set", "nonsense"], "--set 'nonsense': expected section.key=value"),
    (["run", "paper_dof2", "--cpu-devices", "-1"], "--cpu-devices must be an integer >= 0"),
    (["study", "beyond_steady", "--data-seeds", "3", "3"], "--data-seeds: .*must be distinct"),
    (["study", "beyond_steady", "--data-seeds", "-1"], r"--data-seeds: .*data_seeds\[i\]"),
    (["study", "beyond_steady", "--variants", "nope"], r"--variants: no such variant"),
    (["study", "beyond_steady", "--keep-from", "missing.json"], "--keep-from file not found: .missing.json."),
    (["new", "a b"], "NAME must be letters"),
])
def test_every_failure_is_one_line_and_exit_status_2(tmp_path, capsys, monkeypatch, argv,
                                                     message):
    monkeypatch.chdir(tmp_path)
    assert main(argv + ["--out", "out"] if argv[0] in ("run", "study") else argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("jaxmpc: error: ")
    assert re.search(message, err), err
    assert not (tmp_path / "out").exists()


def test_an_unexpected_exception_is_one_line_and_debug_shows_the_traceback(
        tmp_path, capsys, monkeypatch):
    import jaxmpc.cli as cli

    def broken(args):
        raise RuntimeError("the disk caught fire")

    monkeypatch.setitem(cli.COMMANDS, "list", broken)
    assert main(["list"]) == 2
    assert capsys.readouterr().err.strip() == (
        "jaxmpc: error: RuntimeError: the disk caught fire (--debug shows the traceback)")
    with pytest.raises(RuntimeError, match="caught fire"):
        main(["--debug", "list"])


@pytest.mark.slow  # writes a plant and runs it end to end: keeps the default suite under 10 min
def test_new_writes_a_plant_that_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["new", "demo"]) == 0
    assert sorted(p.name for p in (tmp_path / "demo").iterdir()) == ["config.toml", "plant.py"]
    assert main(["new", "demo"]) == 2  # never over an existing folder
    # As a user would run it: a fresh process, the file's own settings.
    done = subprocess.run([sys.executable, "-m", "jaxmpc.cli", "run", "demo/config.toml",
                           "--no-plots"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    metrics = json.loads((tmp_path / "runs" / "demo" / "metrics.json").read_text())
    assert metrics["name"] == "demo" and metrics["plant"] == "heated_tank"
    assert not metrics["failed_scenarios"]


def test_set_overrides_keys_with_toml_values(tmp_path, monkeypatch):
    from jaxmpc.cli import parse_changes

    assert parse_changes(["a.b=3", "a.c=[0, 10]", "a.d=true", "a.e=tsit5", "a.f=0.5"]) == {
        "a.b": 3, "a.c": [0, 10], "a.d": True, "a.e": "tsit5", "a.f": 0.5}
