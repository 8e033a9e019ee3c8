"""Every method a controller of the library: one protocol, chosen in the config, trained by
the one pipeline, run by `jaxmpc run`, saved and served live with the same decisions."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.config import config_from_dict
from jaxmpc.experiment import run_experiment
from jaxmpc.learned_dynamics import (
    NarxSettings,
    multi_step_fit,
    narx_learning_set,
    narx_rollout,
    rollout_windows,
)
from jaxmpc.live import LiveController
from jaxmpc.methods import METHODS
from jaxmpc.persistence import load_controller
from jaxmpc.pipeline import evaluate, train
from jaxmpc.protocol import Observation, RecedingHorizon, check_controller
from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp

from test_experiment import TINY

#: A tiny run of each JAX method on the CSTR (a few seconds each).
NARX_TABLE = {"y_lags": 2, "u_lags": 2, "mlp": {"widths": [8], "max_epochs": 3,
                                                  "n_members": 2, "batch_size": 64}}
TINY_METHODS = {
    "cost_identification": TINY,
    "learned_dynamics": dict(TINY, name="tiny_narx", controller={
        "method": "learned_dynamics", "learned_dynamics": NARX_TABLE,
        "profile": {"knots": [0, 4]},
        "search": {"solver": "mppi", "n_starts": 2, "n_iterations": 2, "n_samples": 4}}),
    "model": dict(TINY, name="tiny_model", plant={"name": "cstr",
                                                 "options": {"integrator": "rk4"}},
                  controller={"method": "model", "profile": {"knots": [0, 4]},
                              "search": {"solver": "gradient", "n_starts": 2,
                                         "gradient_steps": 3}}),
}


@pytest.fixture(scope="module", params=sorted(TINY_METHODS))
def trained_method(request):
    jax.config.update("jax_enable_x64", True)
    return request.param, train(config_from_dict(TINY_METHODS[request.param]))


def test_every_jax_method_passes_the_controller_conformance_check(trained_method):
    name, trained = trained_method
    controller = trained.controller
    assert isinstance(controller, RecedingHorizon)
    n = controller.horizon
    observation = Observation(jnp.full((n, 1), 0.08), jnp.full((n, 1), 0.2),
                              jnp.array([0.1, 0.08, 0.2]))
    check_controller(controller, trained.params, observation, jax.random.PRNGKey(0))
    assert trained.setup.method is METHODS[name]


def test_train_and_evaluate_decide_as_jaxmpc_run_and_the_saved_controller_serves_live(
        trained_method, tmp_path):
    name, trained = trained_method
    evaluation = evaluate(trained)
    metrics = run_experiment(config_from_dict(TINY_METHODS[name]), tmp_path / "run",
                             progress=False, plots=False)
    stored = np.load(tmp_path / "run" / "closed_loop.npz")
    np.testing.assert_array_equal(stored["u"], evaluation.result.u)  # bit for bit
    np.testing.assert_array_equal(stored["y"], evaluation.result.y)
    assert json.loads((tmp_path / "run" / "metrics.json").read_text()) == metrics
    # The saved controller, loaded, makes the closed loop's decisions step by step.
    controller, params = load_controller(tmp_path / "run" / "controller.npz")
    assert type(controller) is type(trained.controller)
    horizon, result = controller.horizon, evaluation.result
    keys = jax.random.split(evaluation.scenarios.keys[0], result.u.shape[1] - horizon)
    live = LiveController(controller, params, evaluation.scenarios.keys[0], trained.guard,
                          cost=trained.setup.cost)
    for j, k in enumerate(range(horizon, horizon + 3)):
        u = live(result.y[0, k - horizon + 1:k + 1], result.u[0, k - horizon:k], key=keys[j],
                 x=result.x[0, k])
        np.testing.assert_array_equal(u, result.u[0, k])


def test_the_method_is_chosen_and_checked_in_the_config():
    config = config_from_dict(TINY_METHODS["learned_dynamics"])
    assert config.method.name == "learned_dynamics"
    assert config.method.settings.y_lags == 2 and config.method.settings.loss == "one_step"
    with pytest.raises(ValueError, match="controller.method must be one of"):
        config_from_dict(dict(TINY, controller={"method": "pets"}))
    with pytest.raises(ValueError, match=r"\[controller.learned_dynamics\] is the table of"):
        config_from_dict(dict(TINY, controller={"learned_dynamics": {"y_lags": 2}}))
    with pytest.raises(ValueError, match="controller.learned_dynamics.*loss"):
        config_from_dict(dict(TINY, controller={"method": "learned_dynamics",
                                                "learned_dynamics": {"loss": "two_step"}}))
    with pytest.raises(ValueError, match="learns nothing"):
        from jaxmpc.pipeline import prepare

        prepare(config_from_dict(dict(TINY_METHODS["model"], iterate={"rounds": 1})))


def test_rollout_windows_are_consecutive_training_rows_of_one_record():
    y = np.arange(12.0)[:, None]
    u = np.zeros((12, 1))
    one = narx_learning_set(y, u, 2, 2)  # rows k = 1..10
    two = narx_learning_set(y, u, 2, 2)
    rows = one._replace(features=np.concatenate([one.features, two.features]),
                        labels=np.concatenate([one.labels, two.labels]),
                        decision_index=np.concatenate([one.decision_index,
                                                       two.decision_index]))
    train = np.setdiff1d(np.arange(20), [4])  # row 4 (k = 5) is a test row
    starts = rollout_windows(rows, train, 3)
    # In the first record: rows 0..3 and 5..9; in the second, rows 10..19 (no straddling).
    assert starts.tolist() == [0, 1, 5, 6, 7] + list(range(10, 18))


def test_the_multi_step_loss_lowers_the_simulation_error_of_a_one_step_fit():
    jax.config.update("jax_enable_x64", True)
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (1500, 1))
    y = np.zeros((1500, 1))
    for k in range(1499):  # a stable nonlinear plant
        y[k + 1] = 0.8 * y[k] + 0.3 * np.tanh(2 * u[k]) + 0.05 * y[k] ** 2
    settings = NarxSettings(y_lags=1, u_lags=1, loss="multi_step", rollout=15,
                            rollout_epochs=8, rollout_learning_rate=3e-3,
                            mlp=MLPTrainSettings(widths=(8,), max_epochs=6, n_members=1,
                                                 batch_size=64, spread_weight=0.0))
    rows = narx_learning_set(y, u, 1, 1)
    train = np.arange(len(rows.labels))
    one_step = (fit_mlp(rows.features, rows.labels[:, 0], settings.mlp).params,)
    tuned = multi_step_fit(one_step, rows, train, settings, 1, 1, seed=0)

    rollout = jax.jit(narx_rollout)  # one program for every start and both fits

    def simulation_error(params):
        errors = []
        for start in range(100, 1400, 97):
            predicted = rollout(params, jnp.asarray(y[start:start + 1]), jnp.zeros((0, 1)),
                                jnp.asarray(u[start:start + 40]))
            errors.append(np.mean((np.asarray(predicted) - y[start + 1:start + 41]) ** 2))
        return float(np.mean(errors))

    assert simulation_error(tuned) < 0.8 * simulation_error(one_step)


@pytest.mark.slow  # DeePC's QPs on the host: a few seconds per scenario
def test_deepc_is_a_method_of_the_pipeline_run_on_the_host():
    jax.config.update("jax_enable_x64", True)
    # Hankel columns are cut from runs of consecutive training samples: the time blocks.
    # One round that learns from its check runs, as every method of the rematch gets; the
    # affine constraint, as the rematch runs it.
    config = config_from_dict(dict(TINY, name="tiny_deepc", learning={"n_blocks": 3},
                                   iterate={"rounds": 1, "n_states": 0, "check": {
                                       "n_states": 2, "t_final": 1.0,
                                       "learn_from_checks": True}},
                                   controller={
        "method": "deepc", "profile": {"knots": [0, 4]},
        "deepc": {"t_ini": 5, "n_columns": 200, "condensed": True, "lambda_g": 10.0,
                  "lambda_y": 1e4, "affine": True}}))
    trained = train(config)
    assert len(trained.data.rounds) == 1 and trained.data.rounds[0].check_after is not None
    evaluation = evaluate(trained)
    result = evaluation.result
    assert result.u.shape == (2, 60, 1) and np.all(np.isfinite(result.y))
    assert np.all(result.solver_status == 0)
    assert np.all((result.u >= 0.049 - 1e-9) & (result.u <= 0.449 + 1e-9))
    assert trained.params.n_y == 1


#: The model method at the CSTR benchmark's own settings (configs/beyond_steady.toml: horizon
#: 100, 20 aligned blocks of 5, two gradient starts of 40 steps), planning on the cheap RK4
#: model of examples/reference_controller.py.
MODEL_AT_SCALE = {
    "name": "model_at_scale", "plant": {"name": "cstr", "options": {"integrator": "auto"}},
    "cost": {"name": "economic", "options": {"alpha": 0.3}},
    "features": {"horizon": 100},
    "controller": {
        "method": "model",
        "model": {"plant": {"name": "cstr", "options": {"integrator": "rk4",
                                                          "fixed_steps": 8}}},
        "profile": {"knots": list(range(0, 100, 5)), "kind": "constant", "aligned": True},
        "search": {"solver": "gradient", "n_starts": 2, "gradient_steps": 40,
                   "gradient_learning_rate": 0.05}},
}


@pytest.mark.slow  # three states of the study over 30 time units, gradients through the model
def test_the_model_method_reaches_the_perfect_model_reference_at_the_benchmarks_settings():
    """The perfect-model yardstick of docs/results/beyond_steady_fast_seed_study.json (all
    100 inputs free, a cold restart at every decision), state by state over the long run
    [10, 30]: the model method with the benchmark's 20 blocks reaches it within 2 %."""
    from pathlib import Path

    jax.config.update("jax_enable_x64", True)
    study = json.loads((Path(__file__).parents[1] / "docs/results/"
                        "beyond_steady_fast_seed_study.json").read_text())
    picked = [0, 2, 12]
    states = [study["initial_states"][i] for i in picked]
    yardstick = [study["perfect_model"]["per_state"][i]["mean_y_10_30"] for i in picked]
    config = config_from_dict(dict(MODEL_AT_SCALE, closed_loop={
        "t_final": 30.0, "initial_states": states, "windows": [[10.0, 30.0]]}))
    trained = train(config)
    evaluation = evaluate(trained)
    tau = trained.setup.plant.tau
    reached = np.asarray(evaluation.result.y)[:, round(10 / tau):round(30 / tau), 0].mean(1)
    np.testing.assert_allclose(reached, yardstick, rtol=0.02)


def test_the_gradient_search_plans_through_the_narx_rollout():
    """Any registered search plans a learned-dynamics decision: the rollout's gradient
    matches finite differences, and a gradient search decides through it."""
    jax.config.update("jax_enable_x64", True)
    from jaxmpc.costs import economic_cost
    from jaxmpc.learned_dynamics import fit_narx_record, make_learned_dynamics_controller
    from jaxmpc.optimisers import Search
    from jaxmpc.parameterisation import InputProfile
    from jaxmpc.planner import make_planner

    rng = np.random.default_rng(1)
    u = rng.uniform(0, 1, (400, 1))
    y = np.cumsum(0.1 * u - 0.05, axis=0) * 0.1
    narx = NarxSettings(y_lags=2, u_lags=2, mlp=MLPTrainSettings(
        widths=(8,), max_epochs=3, n_members=2, batch_size=32, dtype="float64"))
    params = fit_narx_record(y, u, narx)
    planner = make_planner(InputProfile(10, (0, 4, 9)), Search(
        "gradient", n_starts=2, gradient_steps=5), [0.0], [1.0])
    controller = make_learned_dynamics_controller(narx, planner, economic_cost(), 1)
    observation = Observation(jnp.asarray(y[:10]), jnp.asarray(u[:10]))
    args = controller.prepare(params, observation, 0)
    x = jnp.array([0.3, 0.6, 0.2])
    grad = np.asarray(jax.jit(jax.grad(controller.objective))(x, args))
    eps = 1e-6
    objective = jax.jit(controller.objective)  # one program for the six evaluations
    fd = [(objective(x.at[i].add(eps), args) - objective(x.at[i].add(-eps), args)) / (2 * eps)
          for i in range(3)]
    np.testing.assert_allclose(grad, np.asarray(fd), rtol=1e-5, atol=1e-9)
    check_controller(controller, params, observation, jax.random.PRNGKey(0))


def test_every_method_gets_the_rounds_judged_by_check_runs():
    """The one protocol: a learned-dynamics refit on its closed-loop windows is kept or
    dropped by the check runs on the plant, as ours is."""
    jax.config.update("jax_enable_x64", True)
    config = config_from_dict(dict(TINY_METHODS["learned_dynamics"], iterate={
        "rounds": 1, "n_states": 1, "t_final": 1.2,
        "check": {"n_states": 1, "t_final": 1.2}}))
    trained = train(config)
    (record,) = trained.data.rounds
    assert record.check_before is not None and record.check_after is not None
    assert record.windows_added > 0 and record.plant_samples > 0
    assert trained.data.info()["plant_samples"] > config.excitation.n_samples
