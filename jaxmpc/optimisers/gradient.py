"""Projected gradient descent on a box with an optax optimiser (for smooth surrogates).

Sees only ``fn(x: (n,), args) -> scalar``. The search runs in box-normalised coordinates
``z = (x - lo) / (hi - lo)`` (so one learning rate suits every channel), projects onto
``[0, 1]`` after every update, and returns the best iterate seen, so it never returns a point
worse than its start. Non-finite values count as ``+inf``.
"""

from __future__ import annotations

from typing import NamedTuple

from jaxmpc._lazy import jax, jnp, optax
from jaxmpc._checks import positive_int
from jaxmpc.optimisers.torczon import torczon_search
from jaxmpc.optimisers.search import (
    SEARCH_NONFINITE,
    SEARCH_OK,
    Objective,
    SearchResult,
    multistart,
    register_solver,
)

GradientResult = SearchResult  # x, f, n_evals, status


class _State(NamedTuple):
    z: jax.Array
    opt_state: optax.OptState
    best_x: jax.Array
    best_f: jax.Array


def projected_gradient(
    fn: Objective, x0, args, lo, hi, n_steps: int, learning_rate: float = 0.02
) -> GradientResult:
    """``n_steps`` (static) Adam steps from ``x0`` inside the box ``[lo, hi]``.

    ``n_evals`` counts value-and-gradient evaluations (``n_steps + 1``).
    """
    positive_int(n_steps, "n_steps", minimum=0)
    width = hi - lo
    optimiser = optax.adam(learning_rate)

    def value_and_grad(z):
        value, grad = jax.value_and_grad(lambda z: fn(lo + z * width, args))(z)
        finite = jnp.isfinite(value)
        return jnp.where(finite, value, jnp.inf), jnp.where(finite, grad, 0.0)

    z0 = jnp.clip((x0 - lo) / width, 0.0, 1.0)

    def step(_, state):
        value, grad = value_and_grad(state.z)
        improved = value < state.best_f
        best_x = jnp.where(improved, lo + state.z * width, state.best_x)
        best_f = jnp.where(improved, value, state.best_f)
        updates, opt_state = optimiser.update(grad, state.opt_state, state.z)
        z = jnp.clip(optax.apply_updates(state.z, updates), 0.0, 1.0)
        return _State(z, opt_state, best_x, best_f)

    init = _State(z0, optimiser.init(z0), lo + z0 * width, jnp.asarray(jnp.inf, x0.dtype))
    state = jax.lax.fori_loop(0, n_steps, step, init)
    last, _ = value_and_grad(state.z)  # the final iterate is a candidate too
    improved = last < state.best_f
    best_x = jnp.where(improved, lo + state.z * width, state.best_x)
    best_f = jnp.where(improved, last, state.best_f)
    status = jnp.where(jnp.isfinite(best_f), SEARCH_OK, SEARCH_NONFINITE).astype(jnp.int32)
    return GradientResult(best_x, best_f, jnp.int32(n_steps + 1), status)


def refine(fn: Objective, start: SearchResult, args, lo, hi, n_steps: int,
           learning_rate: float = 0.02) -> SearchResult:
    """Polish a search result with projected gradient steps; keep the polished point only if
    its value is lower, so refinement never makes a solution worse."""
    polished = projected_gradient(fn, start.x, args, lo, hi, n_steps, learning_rate)
    better = polished.f < start.f
    return SearchResult(
        jnp.where(better, polished.x, start.x),
        jnp.where(better, polished.f, start.f),
        start.n_evals + polished.n_evals,
        jnp.where(better, polished.status, start.status),
    )


def multistart_gradient(fn: Objective, key, warm_start, args, lo, hi, n_starts: int,
                        n_steps: int, learning_rate: float = 0.02,
                        fixed_starts=None, switch_margin: float = 0.0) -> GradientResult:
    """Projected gradient from the warm start, the ``fixed_starts: (k, n)`` (e.g. a cold
    start at the box centre; none by default) and ``n_starts - 1 - k`` uniform starts, all
    vmapped; ``switch_margin``: see [`multistart`][jaxmpc.optimisers.search.multistart]."""
    return multistart(
        lambda x0: projected_gradient(fn, x0, args, lo, hi, n_steps, learning_rate),
        key, warm_start, lo, hi, n_starts, fixed_starts, switch_margin)


def _gradient_solver(search, fn, key, warm_x, args, lo, hi, fixed_starts=None):
    return multistart_gradient(fn, key, warm_x, args, lo, hi, search.n_starts,
                               search.gradient_steps, search.gradient_learning_rate,
                               fixed_starts, search.switch_margin)


def _torczon_gradient_solver(search, fn, key, warm_x, args, lo, hi, fixed_starts=None):
    best = torczon_search(search, fn, key, warm_x, args, lo, hi, fixed_starts)
    return refine(fn, best, args, lo, hi, search.gradient_steps, search.gradient_learning_rate)


register_solver("gradient", _gradient_solver, needs_gradient=True,
                budget=lambda search: f"{search.gradient_steps} gradient steps")
register_solver("torczon+gradient", _torczon_gradient_solver, needs_gradient=True,
                budget=lambda search: f"{search.n_iterations} iterations + "
                                      f"{search.gradient_steps} gradient steps")
