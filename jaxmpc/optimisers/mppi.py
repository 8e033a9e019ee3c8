"""Model predictive path integral (MPPI) search on a box, as pure ``init`` / ``step`` functions.

The sampling planner of model-based reinforcement learning (Williams et al., "Information
theoretic MPC for model-based reinforcement learning", ICRA 2017; the planner of PETS-style
learned-dynamics MPC). One iteration from the mean ``m: (n,)`` with noise ``sigma: (n,)``:

* draw ``n_samples`` candidates ``clip(m + sigma * eps, lo, hi)``, ``eps ~ N(0, I)``;
* weight them by ``exp(-(f - min f) / (temperature * std f))`` (the temperature relative to
  the spread of the values, so one setting suits costs of any scale);
* move the mean to the weighted average of the candidates and shrink the noise by ``decay``.

The best point ever evaluated is returned, the start included, so the result is never worse
than the start; an iteration costs ``n_samples`` evaluations. Non-finite values count as
``+inf`` (weight 0). Write for one instance; ``vmap`` from outside ([`mppi_search`][jaxmpc.optimisers.mppi.mppi_search] over
the starts of [`multistart`][jaxmpc.optimisers.search.multistart]). The objective is
``fn(x: (n,), args) -> scalar``.
"""

from __future__ import annotations

from typing import NamedTuple

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import positive_int, positive_number
from jaxmpc.optimisers.search import (
    SEARCH_NONFINITE,
    SEARCH_OK,
    Objective,
    SearchResult,
    finite_or_inf,
    multistart_drawing,
    register_solver,
)

#: How much the sampling noise shrinks at each iteration.
NOISE_DECAY = 0.7


class MPPIState(NamedTuple):
    """The search after some iterations: the sampling ``mean: (n,)`` and ``sigma: (n,)``, the
    best point and value seen, the key of the next draw and the evaluations so far."""

    mean: jax.Array
    sigma: jax.Array
    best_x: jax.Array
    best_f: jax.Array
    key: jax.Array
    n_evals: jax.Array


def mppi_init(fn: Objective, x0, args, lo, hi, key, initial_noise: float = 0.25) -> MPPIState:
    """Start at ``x0: (n,)`` (projected onto the box) with noise ``initial_noise`` box widths;
    one evaluation."""
    x0 = jnp.clip(x0, lo, hi)
    return MPPIState(x0, initial_noise * (hi - lo), x0, finite_or_inf(fn(x0, args)), key,
                     jnp.int32(1))


def mppi_step(fn: Objective, state: MPPIState, args, lo, hi, n_samples: int,
              temperature: float = 0.1) -> MPPIState:
    """One MPPI iteration (module docstring); ``n_samples`` evaluations."""
    key, draw = jax.random.split(state.key)
    eps = jax.random.normal(draw, (n_samples,) + state.mean.shape, state.mean.dtype)
    candidates = jnp.clip(state.mean + state.sigma * eps, lo, hi)
    values = finite_or_inf(jax.vmap(lambda x: fn(x, args))(candidates))
    finite = jnp.isfinite(values)
    best = jnp.min(values)
    spread = jnp.std(jnp.where(finite, values, best))
    scale = temperature * spread + jnp.finfo(values.dtype).tiny
    logits = jnp.where(finite, -(values - best) / scale, -jnp.inf)
    any_finite = jnp.any(finite)
    weights = jax.nn.softmax(jnp.where(any_finite, logits, 0.0))
    mean = jnp.where(any_finite, weights @ candidates, state.mean)
    winner = jnp.argmin(values)
    improved = values[winner] < state.best_f
    return MPPIState(mean, NOISE_DECAY * state.sigma,
                     jnp.where(improved, candidates[winner], state.best_x),
                     jnp.where(improved, values[winner], state.best_f), key,
                     state.n_evals + n_samples)


def mppi_search(fn: Objective, x0, args, lo, hi, key, n_iterations: int, n_samples: int,
                initial_noise: float = 0.25, temperature: float = 0.1) -> SearchResult:
    """``n_iterations`` (static) MPPI iterations of ``n_samples`` (static) candidates from
    ``x0: (n,)``; ``n_evals = 1 + n_iterations * n_samples``."""
    positive_int(n_iterations, "n_iterations", minimum=0)
    positive_int(n_samples, "n_samples")
    positive_number(temperature, "temperature")
    state = jax.lax.fori_loop(
        0, n_iterations, lambda _, s: mppi_step(fn, s, args, lo, hi, n_samples, temperature),
        mppi_init(fn, x0, args, lo, hi, key, initial_noise))
    status = jnp.where(jnp.isfinite(state.best_f), SEARCH_OK, SEARCH_NONFINITE)
    return SearchResult(state.best_x, state.best_f, state.n_evals, status.astype(jnp.int32))


def _mppi_solver(search, fn, key, warm_x, args, lo, hi, fixed_starts=None):
    def one(x0, start_key):
        return mppi_search(fn, x0, args, lo, hi, start_key, search.n_iterations, search.n_samples,
                           search.initial_step, search.temperature)

    return multistart_drawing(search, one, key, warm_x, lo, hi, fixed_starts)


register_solver("mppi", _mppi_solver, needs_gradient=False,
                budget=lambda search: f"{search.n_iterations} iterations x "
                                      f"{search.n_samples} samples")
