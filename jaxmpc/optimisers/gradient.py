"""Projected gradient descent on a box with an optax optimiser (for smooth surrogates).

Sees only ``fn(x: (n,), args) -> scalar``. The search runs in box-normalised coordinates
``z = (x - lo) / (hi - lo)`` (so one learning rate suits every channel), projects onto
``[0, 1]`` after every update, and returns the best iterate seen, so it never returns a point
worse than its start. Non-finite values count as ``+inf``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from jaxmpc.optimisers.torczon import TORCZON_NONFINITE, TORCZON_OK, Objective, TorczonResult

GradientResult = TorczonResult  # same fields: x, f, n_evals, status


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
    status = jnp.where(jnp.isfinite(best_f), TORCZON_OK, TORCZON_NONFINITE).astype(jnp.int32)
    return GradientResult(best_x, best_f, jnp.int32(n_steps + 1), status)


def refine(fn: Objective, start: TorczonResult, args, lo, hi, n_steps: int,
           learning_rate: float = 0.02) -> TorczonResult:
    """Polish a search result with projected gradient steps; keep the polished point only if
    its value is lower, so refinement never makes a solution worse."""
    polished = projected_gradient(fn, start.x, args, lo, hi, n_steps, learning_rate)
    better = polished.f < start.f
    return TorczonResult(
        jnp.where(better, polished.x, start.x),
        jnp.where(better, polished.f, start.f),
        start.n_evals + polished.n_evals,
        jnp.where(better, polished.status, start.status),
    )


def multistart_gradient(fn: Objective, key, warm_start, args, lo, hi, n_starts: int,
                        n_steps: int, learning_rate: float = 0.02,
                        fixed_starts=None) -> GradientResult:
    """Projected gradient from the warm start, the ``fixed_starts: (k, n)`` (e.g. a cold
    start at the box centre; none by default) and ``n_starts - 1 - k`` uniform starts, all
    vmapped."""
    fixed = (jnp.zeros((0, warm_start.shape[0]), warm_start.dtype) if fixed_starts is None
             else jnp.asarray(fixed_starts, warm_start.dtype))
    if fixed.shape[0] > n_starts - 1:
        raise ValueError(f"n_starts={n_starts} leaves no room for the warm start and "
                         f"{fixed.shape[0]} fixed start(s)")
    random_starts = jax.random.uniform(key, (n_starts - 1 - fixed.shape[0],
                                             warm_start.shape[0]), warm_start.dtype, lo, hi)
    starts = jnp.concatenate([warm_start[None], fixed, random_starts], axis=0)
    results = jax.vmap(
        lambda x0: projected_gradient(fn, x0, args, lo, hi, n_steps, learning_rate))(starts)
    winner = jnp.argmin(results.f)
    return GradientResult(results.x[winner], results.f[winner], jnp.sum(results.n_evals),
                          results.status[winner])
