"""Scale: sharding over devices, chunks, scenario grids / draws / seeds, parameter sweeps."""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from jaxmpc.config import config_from_dict
from jaxmpc.experiment import run_sweep
from jaxmpc.pipeline import build_scenarios, prepare, run_closed_loop

from test_experiment import TINY

SHARDED_RUN = textwrap.dedent("""
    import sys, jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    from jaxmpc import (ControllerSettings, InputProfile, MomentFeatures, Search,
                        batched_closed_loop, economic_cost, make_controller, simulate)
    from jaxmpc.excitation import random_piecewise_constant
    from jaxmpc.learning_set import build_learning_set
    from jaxmpc.plants import bailey_cstr
    from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
    plant = bailey_cstr(integrator="tsit5")
    u = random_piecewise_constant(jax.random.PRNGKey(0), 2000, plant.u_lo, plant.u_hi, 1, 20)
    _, y, _ = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.array([0.1, 0.1, 0.15]), u)
    ls = build_learning_set(y, u, 20, economic_cost())
    if sys.argv[2] == "forest":
        params = forest_to_jax(fit_forest(ls.features, ls.labels, n_estimators=4,
                                          max_leaf_nodes=100, n_jobs=1), 1.0)
        predict, search = forest_predict, Search(n_starts=2, n_iterations=6)
    else:  # the MLP path: float32 matmuls, Torczon then gradient steps
        from jaxmpc.surrogates import MLPTrainSettings, fit_mlp, mlp_predict
        params = fit_mlp(ls.features, ls.labels, MLPTrainSettings(widths=(16, 16),
                         max_epochs=3, n_members=2), progress=False).params
        predict, search = mlp_predict, Search("torczon+gradient", n_starts=4, n_iterations=6,
                                              gradient_steps=5)
    settings = ControllerSettings(MomentFeatures(20), InputProfile(20, (0, 4)), search)
    controller = make_controller(settings, predict, plant.u_lo, plant.u_hi, 1)
    x0s = jnp.asarray(np.random.default_rng(0).uniform([0, 0, 0.05], [0.5, 0.3, 0.4], (7, 3)))
    keys = jax.random.split(jax.random.PRNGKey(1), 7)
    warm = jnp.full((7, 20, 1), 0.2)
    run = batched_closed_loop(plant, controller, 50, cost=economic_cost())
    result = run(params, x0s, warm, keys)
    assert run.n_devices == jax.device_count()
    np.savez(sys.argv[1], y=result.y, u=result.u, cost=result.predicted_cost,
             devices=jax.device_count())
""")


def run_with_devices(tmp_path, n_devices, surrogate="forest"):
    script = tmp_path / "sharded.py"
    script.write_text(SHARDED_RUN)
    out = tmp_path / f"run_{surrogate}_{n_devices}.npz"
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n_devices}")
    subprocess.run([sys.executable, str(script), str(out), surrogate], check=True, env=env,
                   timeout=600)
    return np.load(out)


# Both in the slow suite (each starts two processes that compile), to keep the default one
# under 10 minutes; CI runs them.
@pytest.mark.slow
@pytest.mark.parametrize("surrogate", ["forest", "mlp"])
def test_one_and_two_devices_give_the_same_closed_loops_bit_for_bit(tmp_path, surrogate):
    # The same waves (default_device_batch: one per core, whatever the device count) run on
    # one device in turn or on two side by side: every number is the same, to the last bit,
    # on the forest path and on the MLP path (float32 matmuls, gradient steps) alike.
    one, two = run_with_devices(tmp_path, 1, surrogate), run_with_devices(tmp_path, 2, surrogate)
    assert int(one["devices"]) == 1 and int(two["devices"]) == 2
    assert two["y"].shape == one["y"].shape == (7, 50, 1)
    for name in ("u", "y", "cost"):
        np.testing.assert_array_equal(two[name], one[name])


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_four_devices_give_the_same_closed_loops_as_one(tmp_path):
    one, four = run_with_devices(tmp_path, 1), run_with_devices(tmp_path, 4)
    assert int(one["devices"]) == 1 and int(four["devices"]) == 4
    for name in ("u", "y", "cost"):
        np.testing.assert_array_equal(four[name], one[name])


def test_a_batch_in_chunks_or_in_one_call_gives_the_same_closed_loops():
    # run_in_chunks splits a batch; with the wave size fixed the chunks change nothing.
    import jax.numpy as jnp

    from helpers import forest_problem
    from jaxmpc.closed_loop import batched_closed_loop, run_in_chunks

    p = forest_problem(horizon=20, n_starts=2, n_iterations=8)
    plant, controller, params = p.plant, p.controller, p.params
    x0s = jnp.asarray(np.random.default_rng(3).uniform([0, 0, 0.05], [0.5, 0.3, 0.4], (6, 3)))
    keys = jax.random.split(jax.random.PRNGKey(5), 6)
    warm = jnp.full((6, 20, 1), 0.2)
    run = batched_closed_loop(plant, controller, 30, device_batch=2)
    whole = run(params, x0s, warm, keys)
    chunked = run_in_chunks(run, params, x0s, warm, keys, chunk_size=4)
    for name in ("u", "y", "predicted_cost"):
        np.testing.assert_array_equal(np.asarray(getattr(whole, name)), getattr(chunked, name))
    with pytest.raises(ValueError, match="device_batch must be an integer >= 1"):
        batched_closed_loop(plant, controller, 30, device_batch=0)
    assert jnp.asarray(whole.u).shape[0] == 6


def test_scenario_grid_random_draws_and_seeds():
    cl = {"t_final": 1.2, "initial_states": [[0.05, 0.05, 0.1]], "state_grid": [2, 1, 3],
          "state_lo": [0.0, 0.1, 0.05], "state_hi": [0.4, 0.1, 0.35], "n_random_states": 4,
          "seeds": [3, 4]}
    config = config_from_dict(dict(TINY, closed_loop=cl))
    setup = prepare(config)
    states = config.closed_loop.scenario_states(setup.spec)
    assert states.shape == (1 + 6 + 4, 3)
    np.testing.assert_allclose(states[1:7, 2], [0.05, 0.2, 0.35, 0.05, 0.2, 0.35])
    assert np.all((states[7:] >= [0, 0.1, 0.05]) & (states[7:] <= [0.4, 0.1, 0.35]))
    jax.config.update("jax_enable_x64", True)
    scenarios = build_scenarios(setup)
    assert scenarios.x0s.shape == (22, 3) and list(np.unique(scenarios.seeds)) == [3, 4]
    # Two seeds: the same states, other warm-up inputs and search keys.
    np.testing.assert_array_equal(scenarios.x0s[:11], scenarios.x0s[11:])
    assert not np.array_equal(scenarios.warmup[:11], scenarios.warmup[11:])
    # No box in the config: the plant spec's (the CSTR's reference box).
    drawn = config_from_dict(dict(TINY, closed_loop={"n_random_states": 3}))
    box = drawn.closed_loop.scenario_states(setup.spec)
    assert box.shape == (3, 3) and np.all((box >= [0, 0, 0.05]) & (box <= [0.5, 0.3, 0.4]))
    with pytest.raises(ValueError, match="state_lo / state_hi must be a box"):
        prepare(config_from_dict(dict(TINY, closed_loop={"n_random_states": 3,
                                                         "state_lo": [0.0, 0.0]})))
    with pytest.raises(ValueError, match="one count per state"):
        prepare(config_from_dict(dict(TINY, closed_loop={**cl, "state_grid": [2, 2]})))


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_sweep_in_chunks_writes_per_scenario_metrics_and_a_table(tmp_path):
    config = config_from_dict(dict(
        TINY,
        closed_loop=dict(TINY["closed_loop"], n_random_states=3, state_lo=[0.0, 0.0, 0.05],
                         state_hi=[0.4, 0.2, 0.35], chunk_size=2),
        sweep={"parameter": "controller.profile.knots", "values": [[0, 4], [0, 2, 6]]}))
    results = run_sweep(config, tmp_path, progress=False, plots=False)
    assert [list(r["config"]["controller"]["profile"]["knots"]) for r in results] == [
        [0, 4], [0, 2, 6]]
    assert all(r["n_scenarios"] == 5 and len(r["per_state"]) == 5 for r in results)
    assert json.loads((tmp_path / "sweep.json").read_text())[1]["value"] == [0, 2, 6]
    assert "controller.profile.knots" in (tmp_path / "sweep.md").read_text()
    # Chunks of 2 (one compilation, the last chunk padded) give the all-at-once numbers.
    whole = config_from_dict(dict(config.sweep_configs()[0].to_dict(),
                                  closed_loop=dict(config.to_dict()["closed_loop"],
                                                   chunk_size=0)))
    from jaxmpc.experiment import run_experiment
    at_once = run_experiment(whole, tmp_path / "whole", progress=False, plots=False)
    for a, b in zip(at_once["per_state"], results[0]["per_state"]):
        assert a.keys() == b.keys()
        for k in a:  # equal up to the last bit of float64 rounding (batch-size codegen)
            assert a[k] == (pytest.approx(b[k], rel=1e-12) if isinstance(b[k], float) else b[k])
    # Run again, the sweep is replaced whole: only with force, and no earlier sub-run stays.
    with pytest.raises(ValueError, match=r"already holds files; replace it \(force\)"):
        run_sweep(config, tmp_path, progress=False, plots=False)
    (tmp_path / "stale_run").mkdir()
    one = config.with_value("sweep.values", [[0, 4]])
    run_sweep(one, tmp_path, progress=False, plots=False, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.json", "sweep.md",
                                                          "tiny_knots=0-4"]
    with pytest.raises(ValueError, match="sweep needs both"):
        config_from_dict(dict(TINY, sweep={"parameter": "cost.options.alpha"}))
    with pytest.raises(ValueError, match="features.*horizon"):
        config_from_dict(dict(TINY, sweep={"parameter": "features.horizon",
                                           "values": [0]})).sweep_configs()


def test_a_chunk_for_memory_holds_a_wave_per_device_and_the_default_wave_is_bounded(monkeypatch):
    """A chunk smaller than one wave per device would leave a core idle (a chunk of 100 of
    1,000 states was one wave of 500 on one device): it is rounded up to a whole round of
    waves instead, and the default CPU wave is bounded so that such a round stays small."""
    import importlib

    from jaxmpc.closed_loop import MAX_CPU_WAVE, chunk_of_waves, default_device_batch

    # The module (the package's name `closed_loop` is the function of the same name).
    monkeypatch.setattr(importlib.import_module("jaxmpc.closed_loop"), "cores", lambda: 2)
    cpu = jax.devices("cpu")[:1]
    assert default_device_batch(1000, cpu) == MAX_CPU_WAVE == 128
    assert default_device_batch(29, cpu) == 15  # small batches: one wave per core, as before
    assert chunk_of_waves(100, 1000, 128, 2) == 256  # two waves, one on each core
    assert chunk_of_waves(300, 1000, 128, 2) == 512
    assert chunk_of_waves(0, 1000, 128, 2) == 1024  # all at once, in whole waves
    assert chunk_of_waves(5000, 1000, 128, 2) == 1024
    assert chunk_of_waves(1, 7, 2, 1) == 2


def test_the_closed_loop_of_a_setup_decides_the_same_in_chunks_and_at_once():
    """The decisions depend on the wave, never on the chunks (the chunk is rounded up to a
    round of waves, and the wave comes from the whole batch)."""
    cl = {"t_final": 2.5, "n_random_states": 5, "device_batch": 2}
    setup = prepare(config_from_dict(dict(TINY, closed_loop=cl)))
    from jaxmpc.pipeline import train
    trained = train(setup.config)
    runs = {chunk: run_closed_loop(trained.setup, trained.controller, trained.params,
                                   scenario_config=dataclasses.replace(
                                       setup.config.closed_loop, chunk_size=chunk))[0]
            for chunk in (0, 1, 3)}
    for chunk in (1, 3):
        for name in ("u", "y", "predicted_cost"):
            np.testing.assert_array_equal(getattr(runs[chunk], name), getattr(runs[0], name))
