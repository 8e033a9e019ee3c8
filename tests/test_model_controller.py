"""The perfect-model reference controller: gradients through the plant, decisions, closed loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.costs import economic_cost
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.closed_loop import batched_closed_loop, closed_loop
from jaxmpc.model_controller import ModelControllerSettings, make_model_controller
from jaxmpc.plant import simulate
from jaxmpc.plants import bailey_cstr

HORIZON = 15


@pytest.fixture(scope="module")
def reference():
    jax.config.update("jax_enable_x64", True)
    # The paper's single RK4 step as the model: gradients through it are cheap, and the
    # states below are cool ones where it is stable (the Kvaerno5 path is the same code).
    plant = bailey_cstr(integrator="rk4")
    settings = ModelControllerSettings(
        InputProfile(HORIZON, (0, 5)),
        Search("gradient", n_starts=3, gradient_steps=15, gradient_learning_rate=0.1))
    return plant, make_model_controller(settings, plant, economic_cost(0.3))


def test_horizon_cost_is_the_simulated_cost_and_its_gradient_matches_finite_differences(
        reference):
    plant, controller = reference
    x_state = jnp.array([0.1, 0.08, 0.2])
    p = jnp.array([0.12, 0.3])
    u = jnp.asarray(controller.planner.interpolation[0]) @ p[:, None]
    xs, ys, _ = simulate(plant, x_state, u)
    expected = -(np.mean(np.asarray(xs[1:, 1])) + 0.3 * float(xs[-1, 1]))
    assert float(controller.horizon_cost(p, x_state)) == pytest.approx(expected, rel=1e-12)
    grad = jax.grad(controller.horizon_cost)(p, x_state)
    h = 1e-6
    fd = [(controller.horizon_cost(p.at[i].add(h), x_state)
           - controller.horizon_cost(p.at[i].add(-h), x_state)) / (2 * h) for i in range(2)]
    np.testing.assert_allclose(np.asarray(grad), np.asarray(fd), rtol=2e-4, atol=1e-8)


def test_decision_beats_every_start_and_stays_in_the_box(reference):
    plant, controller = reference
    x_state = jnp.array([0.1, 0.08, 0.2])
    warm = controller.initial_guess()
    decision = jax.jit(controller.decide)(x_state, warm, jax.random.PRNGKey(0))
    assert np.all(np.asarray(decision.p) >= plant.u_lo - 1e-12)
    assert np.all(np.asarray(decision.p) <= plant.u_hi + 1e-12)
    assert float(decision.predicted_cost) <= float(controller.horizon_cost(warm.reshape(-1),
                                                                           x_state))
    # A grid over the two knot values finds nothing better than a few percent.
    grid = np.linspace(plant.u_lo[0], plant.u_hi[0], 15)
    pairs = jnp.asarray(np.stack(np.meshgrid(grid, grid), -1).reshape(-1, 2))
    best = float(jnp.min(jax.jit(jax.vmap(lambda p: controller.horizon_cost(p, x_state)))(pairs)))
    assert float(decision.predicted_cost) <= best + 0.02 * abs(best)


def test_the_model_runs_in_the_one_closed_loop_batched_as_looped_and_drives_the_plant(
        reference):
    plant, controller = reference
    x0s = jnp.array([[0.05, 0.05, 0.1], [0.3, 0.05, 0.05]])
    warmup = jnp.full((2, HORIZON, 1), 0.25)
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    result = batched_closed_loop(plant, controller, 45)(None, x0s, warmup, keys)
    assert result.x.shape == (2, 46, 3) and result.u.shape == (2, 45, 1)
    assert np.all(np.asarray(result.plant_status) == 0)
    single = jax.jit(lambda x0, w, k: closed_loop(plant, controller, None, x0, w, k, 45))(
        x0s[1], warmup[1], keys[1])
    np.testing.assert_allclose(result.u[1], single.u, rtol=1e-10)
    _, y_sim, _ = simulate(plant, x0s[0], result.u[0])
    np.testing.assert_allclose(result.y[0], y_sim, rtol=1e-9, atol=1e-12)
    # The decisions' rows are the observed states (what the drift guard would compare).
    assert result.feature_drift.shape == (2, 45, 3)


def test_bad_reference_settings_name_the_argument():
    with pytest.raises(ValueError, match="knots"):
        InputProfile(10, (0, 10))
    with pytest.raises(ValueError, match="learning_rate"):
        Search("gradient", gradient_learning_rate=0.0)
    with pytest.raises(ValueError, match="search must be a Search"):
        ModelControllerSettings(search="gradient")
    # A derivative-free search on the model is a search too (the sampling planner's peer).
    assert ModelControllerSettings(search=Search("mppi")).search.solver == "mppi"
    with pytest.raises(ValueError, match="scalar"):
        make_model_controller(ModelControllerSettings(InputProfile(5)), bailey_cstr(),
                              lambda y, u: y)


def test_fixed_starts_are_searched_and_a_cold_start_needs_room():
    from jaxmpc.optimisers.gradient import multistart_gradient

    # Two basins: the warm start sits in the worse one; only the fixed start is in the better.
    def fn(x, args):
        return jnp.minimum((x[0] - 0.1) ** 2 + 0.5, (x[0] - 0.9) ** 2)

    lo, hi = jnp.array([0.0]), jnp.array([1.0])
    warm = jnp.array([0.1])
    plain = multistart_gradient(fn, jax.random.PRNGKey(0), warm, None, lo, hi, 1, 0)
    assert float(plain.f) == pytest.approx(0.5)
    fixed = multistart_gradient(fn, jax.random.PRNGKey(0), warm, None, lo, hi, 2, 0,
                                fixed_starts=jnp.array([[0.9]]))
    assert float(fixed.f) == pytest.approx(0.0) and float(fixed.x[0]) == pytest.approx(0.9)
    with pytest.raises(ValueError, match="n_starts"):
        multistart_gradient(fn, jax.random.PRNGKey(0), warm, None, lo, hi, 1, 0,
                            fixed_starts=jnp.array([[0.9]]))
    with pytest.raises(ValueError, match="cold_start"):
        ModelControllerSettings(search=Search("gradient", n_starts=1), cold_start=True)


def test_cold_start_decision_is_at_least_as_good_as_the_box_centre(reference):
    plant, _ = reference
    settings = ModelControllerSettings(InputProfile(HORIZON, tuple(range(HORIZON))),
                                       Search("gradient", n_starts=2, gradient_steps=0),
                                       cold_start=True)
    controller = make_model_controller(settings, plant, economic_cost(0.3))
    x_state = jnp.array([0.1, 0.08, 0.2])
    worst_warm = jnp.full((HORIZON, 1), 0.049)  # lowest input everywhere: a poor plan
    decision = controller.decide(x_state, worst_warm, jax.random.PRNGKey(0))
    centre = jnp.full(HORIZON, 0.5 * (0.049 + 0.449))
    assert float(decision.predicted_cost) == pytest.approx(
        min(float(controller.horizon_cost(centre, x_state)),
            float(controller.horizon_cost(worst_warm.reshape(-1), x_state))))


def test_an_aligned_profiles_cost_is_the_simulated_cost_at_its_phase(reference):
    plant, _ = reference
    profile = InputProfile(HORIZON, (0, 5, 10), "constant", aligned=True)
    controller = make_model_controller(ModelControllerSettings(profile, Search("gradient")),
                                       plant, economic_cost(0.3))
    x_state, p = jnp.array([0.1, 0.08, 0.2]), jnp.array([0.12, 0.3, 0.2])
    for phase in range(5):
        u = jnp.asarray(profile.matrix(phase=phase)) @ p[:, None]
        xs, _, _ = simulate(plant, x_state, u)
        expected = -(np.mean(np.asarray(xs[1:, 1])) + 0.3 * float(xs[-1, 1]))
        assert float(controller.horizon_cost(p, x_state, phase)) == pytest.approx(expected,
                                                                                 rel=1e-12)
    run = jax.jit(lambda x0, key: closed_loop(plant, controller, None, x0,
                                              jnp.full((HORIZON, 1), 0.2), key, 27))
    result = run(x_state, jax.random.PRNGKey(0))
    us = result.u
    assert int(result.plant_status) == 0 and np.all((us >= plant.u_lo) & (us <= plant.u_hi))
