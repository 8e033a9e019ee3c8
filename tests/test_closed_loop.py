import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.closed_loop import batched_closed_loop, closed_loop
from jaxmpc.controller import make_controller
from jaxmpc.excitation import random_piecewise_constant
from jaxmpc.learning_set import regressor
from jaxmpc.parameterisation import piecewise_linear_profile
from jaxmpc.plant import simulate
from jaxmpc.surrogates import forest_predict
from helpers import flat_settings, forest_problem

HORIZON = 20


@pytest.fixture(scope="module")
def small_problem():
    p = forest_problem(horizon=HORIZON, n_starts=2, n_iterations=8)
    return p.plant, p.controller, p.params


def test_objective_builds_the_learning_set_regressor(small_problem, rng):
    plant, controller, params = small_problem
    y_past, u_past = jnp.asarray(rng.uniform(size=(HORIZON, 1))), jnp.asarray(
        rng.uniform(0.05, 0.45, size=(HORIZON, 1)))
    p = jnp.asarray(rng.uniform(0.05, 0.45, size=(2, 1)))
    profile = piecewise_linear_profile(p, (0, 4), HORIZON)
    full = forest_predict(params, regressor(y_past, u_past, profile, 3, 1))
    s = controller.settings
    past = regressor(y_past, u_past, profile, s.features.n_moments, s.features.smoothing)[:6]
    assert float(controller.objective(p.reshape(-1), (params, past, 0))) == pytest.approx(
        float(full), rel=1e-12)


def test_decision_stays_in_the_box_and_beats_the_warm_start(small_problem, key, rng):
    plant, controller, params = small_problem
    y_past = jnp.asarray(rng.uniform(0, 0.1, size=(HORIZON, 1)))
    u_past = jnp.asarray(rng.uniform(0.05, 0.45, size=(HORIZON, 1)))
    warm = controller.initial_guess()
    d = jax.jit(controller.decide)(params, y_past, u_past, warm, key)
    assert np.all(np.asarray(d.p) >= plant.u_lo - 1e-15) and np.all(
        np.asarray(d.p) <= plant.u_hi + 1e-15)
    past = regressor(y_past, u_past, jnp.zeros((HORIZON, 1)), 3, 1)[:6]
    warm_x = warm.reshape(-1)
    assert float(d.predicted_cost) <= float(controller.objective(warm_x, (params, past, 0)))
    np.testing.assert_allclose(d.u, d.p[0])


def test_batched_closed_loop_equals_looped_runs(small_problem):
    plant, controller, params = small_problem
    x0s = jnp.array([[0.05, 0.05, 0.1], [0.5, 0.0, 0.3], [0.2, 0.1, 0.1]])
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    warm = jnp.stack([random_piecewise_constant(k, HORIZON, plant.u_lo, plant.u_hi, 1, 20)
                      for k in keys])
    n_steps = 60
    batched = batched_closed_loop(plant, controller, n_steps)(params, x0s, warm, keys)
    single = jax.jit(lambda x0, w, k: closed_loop(plant, controller, params, x0, w, k, n_steps))
    for i in range(3):
        one = single(x0s[i], warm[i], keys[i])
        np.testing.assert_allclose(batched.y[i], one.y, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(batched.u[i], one.u, rtol=1e-10, atol=1e-13)
    assert batched.x.shape == (3, n_steps + 1, 3) and batched.y.shape == (3, n_steps, 1)
    assert np.all(np.isnan(np.asarray(batched.predicted_cost[:, :HORIZON])))
    assert np.all(np.asarray(batched.n_evals[:, HORIZON:]) == 2 * (3 + 8 * 2 * 2))
    np.testing.assert_allclose(batched.u[:, :HORIZON], warm)
    assert np.all(np.asarray(batched.plant_status) == 0)
    # The plant is really driven by the applied inputs.
    xs, ys, _ = simulate(plant, x0s[1], batched.u[1])
    np.testing.assert_allclose(ys, batched.y[1], rtol=1e-9, atol=1e-12)


def test_jitted_decision_does_not_recompile(small_problem, key, rng):
    plant, controller, params = small_problem
    decide = jax.jit(controller.decide)
    args = [jnp.asarray(rng.uniform(size=(HORIZON, 1))),
            jnp.asarray(rng.uniform(0.05, 0.45, size=(HORIZON, 1))), controller.initial_guess()]
    decide(params, *args, key)
    before = decide._cache_size()
    decide(params, args[0] * 0.5, args[1], args[2], jax.random.PRNGKey(9))
    assert decide._cache_size() == before == 1


def test_surrogate_of_the_wrong_width_is_a_clear_error(small_problem):
    plant, controller, params = small_problem
    wide = make_controller(flat_settings(horizon=HORIZON, knots=(0, 4), n_moments=4),
                           forest_predict, plant.u_lo, plant.u_hi, 1)
    run = batched_closed_loop(plant, wide, 40)
    x0s = jnp.array([[0.05, 0.05, 0.1]])
    with pytest.raises(ValueError, match="surrogate expects 9 features .* 12"):
        run(params, x0s, jnp.full((1, HORIZON, 1), 0.2), jax.random.split(jax.random.PRNGKey(0), 1))


def test_bad_controller_settings():
    with pytest.raises(ValueError, match="knots"):
        flat_settings(horizon=10, knots=(0, 10))
    with pytest.raises(ValueError, match="n_starts"):
        flat_settings(n_starts=0)
    with pytest.raises(ValueError, match="n_moments"):
        flat_settings(n_moments=0)
    with pytest.raises(ValueError, match="input box"):
        make_controller(flat_settings(), forest_predict, 0.4, 0.1, 1)
