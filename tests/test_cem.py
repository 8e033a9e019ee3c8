"""The CEM search: known minima, the box, never worse than its start, keys, vmap = loop, and
the planner on the true model against the perfect-model reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmpc.optimisers import Search
from jaxmpc.optimisers.cem import cem_init, cem_search, cem_step

from test_torczon import PROBLEMS


@pytest.mark.parametrize("fn, args, lo, hi, x0, x_star", PROBLEMS)
def test_finds_known_minima(fn, args, lo, hi, x0, x_star):
    n = len(x0)
    lo_v, hi_v = jnp.full(n, lo), jnp.full(n, hi)
    result = jax.jit(lambda x: cem_search(fn, x, args, lo_v, hi_v, jax.random.PRNGKey(0),
                                          30, 64, 8, 0.5))(jnp.asarray(x0))
    # A sampling search: near the minimiser, not on it.
    np.testing.assert_allclose(result.x, x_star, atol=0.05 * (hi - lo))
    assert int(result.status) == 0
    assert int(result.n_evals) == 1 + 30 * 64


def test_never_leaves_the_box_and_never_worse_than_start(rng):
    lo, hi = jnp.array([-1.0, 0.0, 2.0]), jnp.array([1.0, 0.5, 3.0])
    for trial in range(5):
        c = jnp.asarray(rng.normal(size=3) * 3)
        x0 = jnp.asarray(rng.uniform(np.asarray(lo), np.asarray(hi)))
        fn = lambda x, c: jnp.sum(jnp.sin(3 * x) * (x - c) ** 2)  # noqa: E731
        result = cem_search(fn, x0, c, lo, hi, jax.random.PRNGKey(trial), 5, 16, 4)
        assert np.all(np.asarray(result.x) >= np.asarray(lo))
        assert np.all(np.asarray(result.x) <= np.asarray(hi))
        assert float(result.f) <= float(fn(x0, c)) + 1e-12
        assert float(result.f) == pytest.approx(float(fn(result.x, c)))


def test_a_start_on_a_face_can_leave_it():
    # The optimum is inside; the warm start sits on the lower face (a bang-bang plan).
    lo, hi = jnp.zeros(2), jnp.ones(2)
    fn = lambda x, _: jnp.sum((x - 0.6) ** 2)  # noqa: E731
    result = cem_search(fn, jnp.zeros(2), None, lo, hi, jax.random.PRNGKey(1), 10, 32, 4)
    # (With PETS' cap the standard deviation would be 0 there and the plan would stay put.)
    assert np.all(np.asarray(result.x) > 0.4) and float(result.f) < 0.02 * float(fn(
        jnp.zeros(2), None))


def test_step_keeps_shapes_the_elites_are_the_lowest_and_a_nan_objective_is_reported():
    lo, hi = -jnp.ones(2), jnp.ones(2)
    fn = lambda x, _: jnp.sum(x ** 2)  # noqa: E731
    state = cem_init(fn, jnp.array([0.5, 0.5]), None, lo, hi, jax.random.PRNGKey(0))
    stepped = cem_step(fn, state, None, lo, hi, 8, 2)
    for a, b in zip(state, stepped):
        assert jnp.shape(a) == jnp.shape(b) and jnp.asarray(a).dtype == jnp.asarray(b).dtype
    assert int(stepped.n_evals) == 9
    # The refit, reproduced from the same draw: the two lowest of the eight candidates.
    _, draw = jax.random.split(state.key)
    eps = jax.random.normal(draw, (8, 2), state.mean.dtype)
    candidates = np.clip(np.asarray(state.mean + state.std * eps), -1, 1)
    elites = candidates[np.argsort((candidates ** 2).sum(axis=1))[:2]]
    np.testing.assert_allclose(stepped.mean, 0.1 * np.asarray(state.mean)
                               + 0.9 * elites.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(stepped.std, 0.1 * np.asarray(state.std)
                               + 0.9 * elites.std(axis=0), rtol=1e-6)
    nan = cem_search(lambda x, _: jnp.nan, jnp.zeros(2), None, lo, hi,
                     jax.random.PRNGKey(0), 3, 4, 2)
    assert int(nan.status) == 1 and not np.isfinite(float(nan.f))


def test_the_same_key_gives_the_same_plan_and_vmapped_equals_looped():
    lo, hi = jnp.zeros(4), jnp.ones(4)
    fn = lambda x, c: jnp.sum((x - c) ** 2) + jnp.sin(10 * x[0])  # noqa: E731
    c = jnp.array([0.2, 0.8, 0.4, 0.6])
    search = Search("cem", n_starts=3, n_iterations=6, n_samples=12, n_elites=3)
    keys = jax.random.split(jax.random.PRNGKey(3), 5)
    warm = jnp.full((5, 4), 0.5)
    one = jax.jit(lambda k, w: search(fn, k, w, c, lo, hi))
    batched = jax.jit(jax.vmap(lambda k, w: search(fn, k, w, c, lo, hi)))(keys, warm)
    for i in range(5):
        single = one(keys[i], warm[i])
        np.testing.assert_allclose(batched.x[i], single.x, rtol=1e-12, atol=1e-12)
        assert int(batched.n_evals[i]) == 3 * (1 + 6 * 12)
    np.testing.assert_array_equal(one(keys[0], warm[0]).x, one(keys[0], warm[0]).x)
    assert not np.array_equal(batched.x[0], batched.x[1])  # other keys, other draws
    assert search.budget == "6 iterations x 12 samples (3 elites)" and not search.needs_gradient


@pytest.mark.parametrize("settings, field", [({"n_samples": 0}, "n_samples"),
                                             ({"n_elites": 0}, "n_elites"),
                                             ({"n_samples": 4, "n_elites": 5}, "n_elites")])
def test_bad_cem_settings_name_themselves(settings, field):
    with pytest.raises(ValueError, match=field):
        Search("cem", **settings)
    with pytest.raises(ValueError, match=field):
        cem_search(lambda x, _: jnp.sum(x), jnp.zeros(1), None, jnp.zeros(1), jnp.ones(1),
                   jax.random.PRNGKey(0), 2, settings.get("n_samples", 8),
                   settings.get("n_elites", 2))
