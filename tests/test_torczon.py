import jax
import jax.numpy as jnp
import numpy as np
import pytest
import torczon as reference_torczon

from jaxmpc.optimisers.torczon import (
    TORCZON_NONFINITE,
    multistart_torczon,
    torczon,
    torczon_init,
    torczon_step,
)


def quadratic(x, c):
    return jnp.sum((x - c) ** 2)


def rosenbrock(x, args):
    return (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2


def booth(x, args):
    return (x[0] + 2 * x[1] - 7) ** 2 + (2 * x[0] + x[1] - 5) ** 2


def sphere_shifted_outside_box(x, args):
    # Unconstrained minimum at (2, -3): outside the box, so the box optimum is at a corner.
    return (x[0] - 2.0) ** 2 + (x[1] + 3.0) ** 2


PROBLEMS = [
    # (fn, args, lo, hi, x0, known minimiser)
    (quadratic, jnp.array([0.3, -0.2]), -1.0, 1.0, [0.9, 0.9], [0.3, -0.2]),
    (quadratic, jnp.array([0.1, 0.5, -0.4, 0.0]), -1.0, 1.0, [0.0, 0.0, 0.0, 0.8],
     [0.1, 0.5, -0.4, 0.0]),
    (booth, None, -5.0, 5.0, [-4.0, 4.5], [1.0, 3.0]),
    (sphere_shifted_outside_box, None, -1.0, 1.0, [0.0, 0.0], [1.0, -1.0]),
]


@pytest.mark.parametrize("fn, args, lo, hi, x0, x_star", PROBLEMS)
def test_finds_known_minima(fn, args, lo, hi, x0, x_star):
    n = len(x0)
    lo_v, hi_v = jnp.full(n, lo), jnp.full(n, hi)
    result = jax.jit(lambda x: torczon(fn, x, args, lo_v, hi_v, 300, 0.25))(jnp.asarray(x0))
    np.testing.assert_allclose(result.x, x_star, atol=2e-3)
    assert int(result.status) == 0
    assert int(result.n_evals) == n + 1 + 300 * 2 * n


@pytest.mark.parametrize(
    "fn, args, lo, hi, x0, x_star", PROBLEMS + [(rosenbrock, None, -2.0, 2.0, [-1.0, 1.5], None)]
)
def test_matches_or_beats_pypi_torczon_with_the_same_budget(fn, args, lo, hi, x0, x_star):
    n = len(x0)
    lo_v, hi_v = np.full(n, lo), np.full(n, hi)
    for n_iter in (10, 30, 60):
        evaluations = []

        def counted(x, p):
            evaluations.append(1)
            return float(fn(jnp.asarray(x), args))

        np.random.seed(0)
        ref = reference_torczon.solve(counted, None, np.asarray(x0, float), lo_v, hi_v, 1,
                                      n_iter, 0.1)
        # The reference reports the value of a reflected vertex but returns the old best
        # point: compare what each actually returns, evaluated again.
        f_ref = float(fn(jnp.asarray(ref.x), args))
        # Same budget of function evaluations (ours spends 2n per iteration, the reference
        # re-evaluates its whole simplex every iteration), so ours gets more iterations.
        our_iter = (len(evaluations) - (n + 1)) // (2 * n)
        ours = torczon(fn, jnp.asarray(x0, float), args, jnp.asarray(lo_v), jnp.asarray(hi_v),
                       our_iter, 0.1)
        assert int(ours.n_evals) <= len(evaluations)
        assert float(ours.f) == pytest.approx(float(fn(ours.x, args)), rel=1e-12, abs=1e-15)
        assert float(ours.f) <= f_ref + 1e-9 * (1 + abs(f_ref)), (n_iter, float(ours.f), f_ref)


def test_never_leaves_the_box_and_never_worse_than_start(rng):
    lo, hi = jnp.array([0.0, -1.0, 2.0]), jnp.array([1.0, 0.0, 5.0])
    for _ in range(10):
        c = jnp.asarray(rng.normal(size=3) * 5)
        x0 = jnp.asarray(rng.uniform([0, -1, 2], [1, 0, 5]))
        result = torczon(quadratic, x0, c, lo, hi, 20, 0.3)
        assert np.all(np.asarray(result.x) >= lo) and np.all(np.asarray(result.x) <= hi)
        assert float(result.f) <= float(quadratic(x0, c))


def test_step_keeps_state_shapes_and_dtypes():
    lo, hi = jnp.zeros(2), jnp.ones(2)
    state = torczon_init(quadratic, jnp.array([0.5, 0.5]), jnp.array([0.2, 0.1]), lo, hi, 0.1)
    new = jax.jit(lambda s: torczon_step(quadratic, s, jnp.array([0.2, 0.1]), lo, hi))(state)
    for a, b in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(new)):
        assert a.shape == b.shape and a.dtype == b.dtype


def test_nan_objective_becomes_inf_and_status_reports_it():
    def nan_fn(x, args):
        return jnp.nan * jnp.sum(x)

    result = torczon(nan_fn, jnp.array([0.5]), None, jnp.zeros(1), jnp.ones(1), 5, 0.1)
    assert float(result.f) == np.inf and int(result.status) == TORCZON_NONFINITE


def test_multistart_vmapped_equals_looped_and_first_start_is_warm(key):
    lo, hi = -jnp.ones(2), jnp.ones(2)
    fn = rosenbrock
    warm = jnp.array([-0.5, 0.5])
    multi = multistart_torczon(fn, key, warm, None, lo, hi, 5, 20, 0.2)
    starts = jnp.concatenate([warm[None], jax.random.uniform(key, (4, 2), warm.dtype, lo, hi)])
    looped = [torczon(fn, s, None, lo, hi, 20, 0.2) for s in starts]
    best = int(np.argmin([float(r.f) for r in looped]))
    np.testing.assert_allclose(multi.x, looped[best].x, rtol=1e-12)
    assert int(multi.n_evals) == sum(int(r.n_evals) for r in looped)
    single = multistart_torczon(fn, key, warm, None, lo, hi, 1, 20, 0.2)
    np.testing.assert_allclose(single.x, looped[0].x, rtol=1e-12)
