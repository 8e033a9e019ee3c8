"""The cross-entropy method (CEM) on a box, as pure ``init`` / ``step`` functions.

The planner of PETS (Chua et al., "Deep reinforcement learning in a handful of trials using
probabilistic dynamics models", NeurIPS 2018), the strong version of sampling-based
learned-dynamics MPC. One iteration from the sampling ``mean: (n,)`` and ``std: (n,)``:

* draw ``n_samples`` candidates ``clip(mean + std * eps, lo, hi)``, ``eps ~ N(0, I)``. PETS
  instead caps the standard deviation at half the distance to the nearer bound, which
  freezes a mean that starts on a face (as a warm start of a bang-bang plan does); clipping
  keeps the search free to leave it, and puts mass on the faces where economic optima lie;
* keep the ``n_elites`` candidates of lowest value;
* move the mean and the standard deviation towards the elites' mean and standard deviation:
  ``new = SMOOTHING * old + (1 - SMOOTHING) * elites`` (PETS' ``alpha = 0.1``).

The best point ever evaluated is returned, the start included, so the result is never worse
than the start; an iteration costs ``n_samples`` evaluations. Non-finite values count as
``+inf`` (never an elite while a finite candidate is left). Write for one instance; ``vmap``
from outside ([`cem_search`][jaxmpc.optimisers.cem.cem_search] over the starts of
[`multistart`][jaxmpc.optimisers.search.multistart]). The objective is ``fn(x: (n,), args) ->
scalar``.
"""

from __future__ import annotations

from typing import NamedTuple

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import positive_int
from jaxmpc.optimisers.search import (
    SEARCH_NONFINITE,
    SEARCH_OK,
    Objective,
    SearchResult,
    finite_or_inf,
    multistart_drawing,
    register_solver,
)

#: The weight of the old distribution in each refit (PETS' ``alpha``).
SMOOTHING = 0.1


class CEMState(NamedTuple):
    """The search after some iterations: the sampling ``mean: (n,)`` and ``std: (n,)``, the
    best point and value seen, the key of the next draw and the evaluations so far."""

    mean: jax.Array
    std: jax.Array
    best_x: jax.Array
    best_f: jax.Array
    key: jax.Array
    n_evals: jax.Array


def check_elites(n_samples: int, n_elites: int) -> None:
    """Raise ``ValueError`` unless ``1 <= n_elites <= n_samples``."""
    positive_int(n_samples, "n_samples")
    positive_int(n_elites, "n_elites")
    if n_elites > n_samples:
        raise ValueError(f"n_elites must be <= n_samples={n_samples}; got {n_elites}")


def cem_init(fn: Objective, x0, args, lo, hi, key, initial_std: float = 0.25) -> CEMState:
    """Start at ``x0: (n,)`` (projected onto the box) with a standard deviation of
    ``initial_std`` box widths; one evaluation."""
    x0 = jnp.clip(x0, lo, hi)
    return CEMState(x0, initial_std * (hi - lo), x0, finite_or_inf(fn(x0, args)), key,
                    jnp.int32(1))


def cem_step(fn: Objective, state: CEMState, args, lo, hi, n_samples: int,
             n_elites: int) -> CEMState:
    """One CEM iteration (module docstring); ``n_samples`` evaluations."""
    key, draw = jax.random.split(state.key)
    eps = jax.random.normal(draw, (n_samples,) + state.mean.shape, state.mean.dtype)
    candidates = jnp.clip(state.mean + state.std * eps, lo, hi)
    values = finite_or_inf(jax.vmap(lambda x: fn(x, args))(candidates))
    order = jnp.argsort(values)
    elites = candidates[order[:n_elites]]
    any_finite = jnp.isfinite(values[order[0]])
    elite_mean = jnp.where(any_finite, jnp.mean(elites, axis=0), state.mean)
    elite_std = jnp.where(any_finite, jnp.std(elites, axis=0), state.std)
    winner = order[0]
    improved = values[winner] < state.best_f
    return CEMState(SMOOTHING * state.mean + (1 - SMOOTHING) * elite_mean,
                    SMOOTHING * state.std + (1 - SMOOTHING) * elite_std,
                    jnp.where(improved, candidates[winner], state.best_x),
                    jnp.where(improved, values[winner], state.best_f), key,
                    state.n_evals + n_samples)


def cem_search(fn: Objective, x0, args, lo, hi, key, n_iterations: int, n_samples: int,
               n_elites: int, initial_std: float = 0.25) -> SearchResult:
    """``n_iterations`` (static) CEM iterations of ``n_samples`` (static) candidates and
    ``n_elites`` elites from ``x0: (n,)``; ``n_evals = 1 + n_iterations * n_samples``.

    Raises:
        ValueError: a negative ``n_iterations``, ``n_samples < 1`` or ``n_elites`` outside
            ``[1, n_samples]``.
    """
    positive_int(n_iterations, "n_iterations", minimum=0)
    check_elites(n_samples, n_elites)
    state = jax.lax.fori_loop(
        0, n_iterations, lambda _, s: cem_step(fn, s, args, lo, hi, n_samples, n_elites),
        cem_init(fn, x0, args, lo, hi, key, initial_std))
    status = jnp.where(jnp.isfinite(state.best_f), SEARCH_OK, SEARCH_NONFINITE)
    return SearchResult(state.best_x, state.best_f, state.n_evals, status.astype(jnp.int32))


def _cem_solver(search, fn, key, warm_x, args, lo, hi, fixed_starts=None):
    def one(x0, start_key):
        return cem_search(fn, x0, args, lo, hi, start_key, search.n_iterations, search.n_samples,
                          search.n_elites, search.initial_step)

    return multistart_drawing(search, one, key, warm_x, lo, hi, fixed_starts)


register_solver("cem", _cem_solver, needs_gradient=False,
                budget=lambda search: f"{search.n_iterations} iterations x "
                                      f"{search.n_samples} samples ({search.n_elites} elites)")
