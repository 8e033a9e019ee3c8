"""Trust in the loop: drift score, guard, failure as data, realised cost."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.closed_loop import Guard, batched_closed_loop, drift_score, failed_scenarios
from jaxmpc.config import config_from_dict
from jaxmpc.controller import make_controller
from jaxmpc.costs import economic_cost
from jaxmpc.experiment import run_experiment
from jaxmpc.learning_set import build_learning_set
from jaxmpc.plant import PLANT_SOLVE_FAILED, simulate, step_plant
from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
from helpers import flat_settings

TINY = {
    "name": "tiny_guard",
    "plant": {"name": "cstr", "options": {"integrator": "tsit5"}},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "features": {"horizon": 20},
    "surrogate": {"kind": "forest", "forest": {"n_estimators": 4, "max_leaf_nodes": 100}},
    "controller": {"profile": {"knots": [0, 4]}, "search": {"n_iterations": 5}},
    "closed_loop": {"t_final": 2.0,
                    "initial_states": [[0.1, 0.1, 0.15], [3.0, 2.0, 0.2]]},
    "guard": {"drift_threshold": 0.2, "fallback": [0.15]},
}


def test_drift_score_is_distance_outside_the_range_in_range_units():
    guard = Guard.from_features(np.array([[0.0, 10.0], [1.0, 20.0]]), 0.5, n_u=1)
    np.testing.assert_allclose(drift_score(guard, jnp.array([0.5, 15.0])), [0.0, 0.0])
    np.testing.assert_allclose(drift_score(guard, jnp.array([1.5, 5.0])), [0.5, 0.5])
    with pytest.raises(ValueError, match="drift threshold"):
        Guard.from_features(np.zeros((2, 2)), -1.0)
    with pytest.raises(ValueError, match="fallback must have shape"):
        Guard.from_features(np.zeros((2, 2)), 1.0, fallback=[0.1, 0.2], n_u=1)


def test_far_initial_state_is_flagged_and_guarded_and_the_run_completes(tmp_path):
    metrics = run_experiment(config_from_dict(TINY), tmp_path, progress=False)
    normal, far = metrics["per_state"]
    assert far["max_drift"] > 0.2 and far["guarded_steps"] > 0
    assert far["max_drift"] > normal["max_drift"]
    assert metrics["guarded_steps"] == normal["guarded_steps"] + far["guarded_steps"]
    data = np.load(tmp_path / "closed_loop.npz")
    guarded = data["guarded"][1]
    np.testing.assert_allclose(data["u"][1][guarded], 0.15)  # the configured fallback
    assert np.all(np.isfinite(data["y"])) and metrics["failed_scenarios"] == []
    # The reported gap is the one in the recorded costs, recomputed here.
    gaps = [np.nanmean(np.abs(p - r)) for p, r in zip(data["predicted_cost"],
                                                      data["realised_cost"])]
    assert metrics["mean_abs_cost_gap"] == pytest.approx(np.mean(gaps), rel=1e-12)
    signed = [np.nanmean(r - p) for p, r in zip(data["predicted_cost"], data["realised_cost"])]
    assert [row["mean_cost_gap"] for row in metrics["per_state"]] == pytest.approx(signed,
                                                                                   rel=1e-12)
    assert (tmp_path / "diagnostics.png").stat().st_size > 1000


def test_a_failing_scenario_is_reported_and_the_others_are_intact():
    # A user plant that blows up (returns NaN) once its state passes 5.
    def step(x, u):
        x_next = 0.9 * x + u
        return jnp.where(x_next > 5.0, jnp.nan, x_next)

    plant = step_plant(step, lambda x: x, 0.0, 1.0, 1.0, n_x=1, n_y=1)
    u = jax.random.uniform(jax.random.PRNGKey(0), (600, 1), maxval=0.4)  # x stays below 4
    _, y, _ = simulate(plant, jnp.array([0.5]), u)
    horizon = 10
    ls = build_learning_set(y, u, horizon, economic_cost())
    params = forest_to_jax(fit_forest(ls.features, ls.labels, n_estimators=3,
                                      max_leaf_nodes=30))
    controller = make_controller(flat_settings(horizon=horizon, knots=(0, 3),
                                                    n_iterations=3),
                                 forest_predict, 0.0, 0.4, 1)
    run = batched_closed_loop(plant, controller, 40, cost=economic_cost())
    x0s = jnp.array([[0.5], [6.0], [1.0]])  # scenario 1 passes 5 at its first step
    warm = jnp.full((3, horizon, 1), 0.3)
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    result = run(params, x0s, warm, keys)
    assert int(result.plant_status[1]) == PLANT_SOLVE_FAILED
    report = failed_scenarios(result, np.asarray(x0s))
    assert [r["scenario"] for r in report] == [1]
    assert "plant solve failed" in report[0]["reason"] and report[0]["initial_state"] == [6.0]
    kept = jnp.array([0, 2])
    alone = run(params, x0s[kept], warm[kept], keys[kept])
    np.testing.assert_allclose(result.y[kept], alone.y, rtol=1e-12)
    assert np.all(np.isfinite(np.asarray(result.y[kept])))


def test_realised_cost_is_the_cost_of_the_next_horizon(tmp_path):
    config = dict(TINY, guard={}, closed_loop=dict(TINY["closed_loop"],
                                                   initial_states=[[0.1, 0.1, 0.15]]))
    run_experiment(config_from_dict(config), tmp_path, progress=False, plots=False)
    data = np.load(tmp_path / "closed_loop.npz")
    y, realised, horizon = data["y"][0, :, 0], data["realised_cost"][0], 20
    k = 25
    assert realised[k] == pytest.approx(-np.mean(y[k + 1 : k + 1 + horizon]))
    assert np.all(np.isnan(realised[:horizon])) and np.isnan(realised[-1])
