"""Every bad input of the round-2 probe (issue "numbers that defend themselves") is a clear
``ValueError`` naming the argument, at the Python edge, before anything is traced or run;
at the CLI it is one line with exit status 2 before any data are generated."""

import json
from pathlib import Path
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc import (
    batched_closed_loop,
    check_cost,
    closed_loop,
    economic_cost,
    make_controller,
    vector_field_plant,
)
from jaxmpc.features import moment_features
from jaxmpc.parameterisation import interpolation_matrix, piecewise_linear_profile
from jaxmpc.plant import step_plant
from jaxmpc.search import multistart_torczon, torczon
from jaxmpc.surrogates import forest_predict
from jaxmpc.cli import main
from jaxmpc.optimisers import Search, multistart
from jaxmpc.persistence import load_controller, save_controller
from jaxmpc.plants import bailey_cstr
from jaxmpc.surrogates import fit_forest, forest_to_jax
from helpers import flat_settings

N = 10


@pytest.fixture(scope="module")
def problem():
    plant = bailey_cstr("tsit5")
    rng = np.random.default_rng(0)
    features = rng.uniform(0, 0.4, (400, 9))
    params = forest_to_jax(fit_forest(features, features.sum(1), n_estimators=3,
                                      max_leaf_nodes=30))
    controller = make_controller(flat_settings(horizon=N, knots=(0, 4), n_iterations=3),
                                 forest_predict, plant.u_lo, plant.u_hi, 1)
    return plant, controller, params


def quadratic(x, args):
    return jnp.sum((x - args) ** 2)


def loop_call(problem, x0s=None, warmup=None, keys=None):
    plant, controller, params = problem
    x0s = jnp.full((2, 3), 0.1) if x0s is None else x0s
    warmup = jnp.full((2, N, 1), 0.2) if warmup is None else warmup
    keys = jax.random.split(jax.random.PRNGKey(0), 2) if keys is None else keys
    return batched_closed_loop(plant, controller, 2 * N)(params, x0s, warmup, keys)


LIBRARY_CASES = {
    "warm-up of the wrong length": (
        lambda p: loop_call(p, warmup=jnp.full((2, 7, 1), 0.2)), "warmup"),
    "warm-up outside the input box": (
        lambda p: loop_call(p, warmup=jnp.full((2, N, 1), 0.9)), "warmup"),
    "initial states of the wrong length": (
        lambda p: loop_call(p, x0s=jnp.full((2, 2), 0.1)), "x0"),
    "initial state with NaN": (
        lambda p: loop_call(p, x0s=jnp.array([[0.1, np.nan, 0.1], [0.1, 0.1, 0.1]])), "x0"),
    "one key where B keys are needed": (
        lambda p: loop_call(p, keys=jax.random.PRNGKey(0)), "keys"),
    "closed_loop with a surrogate of the wrong width": (
        lambda p: closed_loop(p[0], p[1], forest_to_jax(fit_forest(
            np.random.default_rng(0).uniform(size=(200, 4)), np.ones(200), n_estimators=2,
            max_leaf_nodes=10)), jnp.full(3, 0.1), jnp.full((N, 1), 0.2),
            jax.random.PRNGKey(0), 2 * N), "features"),
    "forest_predict with a row of the wrong width": (
        lambda p: forest_predict(p[2], jnp.zeros(5)), "features"),
    "economic_cost output_index past n_y": (
        lambda p: check_cost(economic_cost(output_index=3), N, 1, 1), "output_index"),
    "step_plant whose step returns the wrong shape": (
        lambda p: step_plant(lambda x, u: jnp.zeros(5), lambda x: x[:1], 0.0, 1.0, 0.1, 2, 1),
        "step"),
    "vector_field_plant whose field returns the wrong shape": (
        lambda p: vector_field_plant(lambda x, u: jnp.zeros(3), lambda x: x[:1], 0.0, 1.0,
                                     0.1, 2, 1), "vector_field"),
    "reversed knots": (lambda p: interpolation_matrix((0, 6, 3), N), "knots"),
    "knots past the horizon": (lambda p: interpolation_matrix((0, 12), N), "knots"),
    "empty knots": (lambda p: interpolation_matrix((), N), "knots"),
    "profile with reversed knots": (
        lambda p: piecewise_linear_profile(jnp.zeros(2), (4, 0), N), "knots"),
    "moment_features with m = 0": (lambda p: moment_features(jnp.zeros((N, 1)), 0),
                                   "n_moments"),
    "multistart_torczon with n_starts = 0": (
        lambda p: multistart_torczon(quadratic, jax.random.PRNGKey(0), jnp.zeros(2),
                                     jnp.zeros(2), -jnp.ones(2), jnp.ones(2), 0, 5), "n_starts"),
    "a search with a negative switch margin": (lambda p: Search(switch_margin=-0.01),
                                               "switch_margin"),
    "multistart with a NaN switch margin": (
        lambda p: multistart(lambda x: None, jax.random.PRNGKey(0), jnp.zeros(2), -jnp.ones(2),
                             jnp.ones(2), 2, switch_margin=float("nan")), "switch_margin"),
    "torczon with n_iterations = -1": (
        lambda p: torczon(quadratic, jnp.zeros(2), jnp.zeros(2), -jnp.ones(2), jnp.ones(2), -1),
        "n_iterations"),
}


@pytest.mark.parametrize("case", sorted(LIBRARY_CASES))
def test_library_bad_input_is_a_value_error_naming_it(case, problem):
    call, name = LIBRARY_CASES[case]
    with pytest.raises(ValueError, match=name):
        call(problem)


@pytest.mark.parametrize("change", ["drop kind", "kind not a string", "settings not a table",
                                    "header a list", "unknown kind", "bad format version"])
def test_load_controller_gives_a_value_error_for_every_malformed_header(change, problem,
                                                                        tmp_path):
    _, controller, params = problem
    save_controller(tmp_path / "c.npz", controller, params)
    arrays = dict(np.load(tmp_path / "c.npz"))
    header = json.loads(bytes(arrays["__header__"]).decode())
    if change == "drop kind":
        del header["surrogate"]
    elif change == "kind not a string":
        header["surrogate"] = 3
    elif change == "settings not a table":
        header["settings"] = "nope"
    elif change == "header a list":
        header = [header]
    elif change == "unknown kind":
        header["surrogate"] = "gaussian_process"
    elif change == "bad format version":
        header["format_version"] = 99
    arrays["__header__"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError):
        load_controller(tmp_path / "bad.npz")


CLI_TINY = """name = "tiny"
[plant]
name = "cstr"
[excitation]
n_samples = 2500
[features]
horizon = 20
[surrogate.forest]
n_estimators = 2
"""
CLI_CASES = {
    "closed_loop.initial_states of the wrong length":
        ("[closed_loop]\ninitial_states = [[0.1, 0.1]]\n", "closed_loop.initial_states"),
    "closed_loop.t_final shorter than the horizon":
        ("[closed_loop]\nt_final = 0.3\n", "t_final"),
    "guard.fallback outside the box": ("[guard]\nfallback = [5.0]\n", "fallback"),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_bad_closed_loop_and_guard_sections_fail_before_any_data(case, tmp_path, capsys,
                                                                     monkeypatch):
    extra, name = CLI_CASES[case]
    path = tmp_path / "c.toml"
    path.write_text(CLI_TINY + extra)
    import jaxmpc.pipeline_steps as steps

    monkeypatch.setattr(steps, "simulate_excitation",
                        lambda *a, **k: pytest.fail("data generated before the check"))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert name in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_cli_short_excitation_and_bad_out_folders_fail_first(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(CLI_TINY.replace("n_samples = 2500", "n_samples = 30"))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "n_samples" in capsys.readouterr().err
    path.write_text(CLI_TINY)
    (tmp_path / "file").write_text("x")
    assert main(["run", str(path), "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "old.txt").write_text("x")
    assert main(["run", str(path), "--out", str(tmp_path / "full")]) == 2
    assert "--force" in capsys.readouterr().err
    # A folder that cannot be created (its parent is a file): refused before the run.
    assert main(["run", str(path), "--out", str(tmp_path / "file" / "sub" / "out")]) == 2
    assert "cannot create" in capsys.readouterr().err


#: Inputs that once gave a traceback, a message naming no field, or were accepted silently:
#: each is now a ValueError naming the field, before any data are generated.
UNSAFE_INPUTS = {
    "closed_loop.t_final = inf": ("[closed_loop]\nt_final = inf\n",
                                  r"closed_loop.t_final must be finite"),
    "iterate.t_final = inf": ("[iterate]\nt_final = inf\n", r"iterate.t_final must be finite"),
    "study.t_final = inf": ("[study]\nt_final = inf\n", r"study.t_final must be finite"),
    "iterate.check.t_final = inf": ("[iterate.check]\nt_final = inf\n",
                                    r"iterate.check.t_final must be finite"),
    "closed_loop.state_hi with inf": (
        "[closed_loop]\nn_random_states = 3\nstate_lo = [0.0, 0.0, 0.0]\n"
        "state_hi = [inf, 1.0, 1.0]\n", r"closed_loop.state_hi\[0\] must be finite"),
    "closed_loop.seed = -1": ("[closed_loop]\nseed = -1\n", r"\[closed_loop\] seed must be"),
    "closed_loop.seeds with -1": ("[closed_loop]\nseeds = [1, -1]\n",
                                  r"\[closed_loop\] seeds\[1\] must be"),
    "iterate.check.seed = -1": ("[iterate.check]\nseed = -1\n", r"\[iterate.check\] seed must be"),
    "iterate.seed = -1": ("[iterate]\nseed = -1\n", r"\[iterate\] seed must be"),
    "study with no states": ("[study]\nspec_states = false\nn_random_states = 0\n",
                             r"\[study\] spec_states = false and n_random_states = 0"),
    "name = /abs": ('name = "/abs"\n', r"name must be a plain folder name"),
    "name = ../x": ('name = "../x"\n', r"name must be a plain folder name"),
    "excitation.n_samples = 10**12": ("[excitation]\nn_samples = 1000000000000\n",
                                      r"\[excitation\] n_samples = 1000000000000 is more than"),
}


@pytest.mark.parametrize("case", sorted(UNSAFE_INPUTS))
def test_unsafe_inputs_are_errors_naming_the_field_before_any_data(case, tmp_path, capsys,
                                                                   monkeypatch):
    extra, message = UNSAFE_INPUTS[case]
    text = CLI_TINY
    if extra.startswith("name"):
        text = text.replace('name = "tiny"\n', "")
    elif extra.startswith("[excitation]"):
        text = text.replace("[excitation]\nn_samples = 2500\n", "")
    path = tmp_path / "c.toml"
    path.write_text(extra + text if extra.startswith("name") else text + extra)
    import jaxmpc.pipeline_steps as steps

    monkeypatch.setattr(steps, "simulate_excitation",
                        lambda *a, **k: pytest.fail("data generated before the check"))
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "runs").exists() and not list(tmp_path.glob(".*"))


def test_recordings_with_a_doubled_or_a_text_column_are_errors(tmp_path):
    from jaxmpc.live import load_recording

    csv = tmp_path / "r.csv"
    csv.write_text("y,u,y\n1,2,3\n")
    with pytest.raises(ValueError, match=r"r.csv: column name\(s\) \['y'\] appear more than once"):
        load_recording(csv, ["y"], ["u"])
    npz = tmp_path / "r.npz"
    np.savez(npz, y=np.array(["a", "b"]), u=np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match=r"r.npz: column 'y' is not numeric"):
        load_recording(npz, ["y"], ["u"])


def test_run_experiment_does_not_replace_a_folder_unless_forced(tmp_path, monkeypatch):
    from jaxmpc.config import config_from_dict
    from jaxmpc.experiment import run_experiment

    import jaxmpc.pipeline as pipeline

    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("keep me")
    monkeypatch.setattr(pipeline, "collect_data",
                        lambda *a, **k: pytest.fail("work started before the check"))
    config = config_from_dict({"name": "t", "plant": {"name": "cstr"},
                               "excitation": {"n_samples": 2500}, "features": {"horizon": 20}})
    with pytest.raises(ValueError, match=r"already holds files; replace it \(force\)"):
        run_experiment(config, tmp_path / "out", progress=False)
    assert (tmp_path / "out" / "mine.txt").read_text() == "keep me"


def test_regimes_runs_no_results_folders_factory_unless_asked(tmp_path):
    import importlib.util

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("regimes", root / "examples" / "regimes.py")
    regimes = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regimes)
    run = tmp_path / "run"
    run.mkdir()
    (tmp_path / "evil.py").write_text("raise SystemExit('ran the factory')\n")
    config = {"name": "old", "plant": {"factory": "../evil.py:plant"}}
    (run / "metrics.json").write_text(json.dumps({"config": config, "initial_states": []}))
    np.savez(run / "closed_loop.npz", y=np.zeros((0, 1, 1)), u=np.zeros((0, 1, 1)),
             predicted_cost=np.zeros((0, 1)), realised_cost=np.zeros((0, 1)))
    with pytest.raises(ValueError, match="pass --trust-factories"):
        regimes.read_regimes(run, (0.0, 1.0))
