"""The paper's modified Torczon multidirectional search, as pure ``init`` / ``step`` functions.

One iteration on the simplex ``S: (n+1, n)`` whose best vertex ``s0`` is kept in row 0, with
``D_i = s0 - S_i`` (Alamir's ``torczon`` package, the reference used by the paper):

* reflection ``S + 2 D`` (``2 s0 - S_i``); if its best value beats ``f(s0)``:
  expansion ``S + 4 D``, kept if its best value beats the reflection's, else the reflection;
* otherwise contraction ``S + D / 2`` towards ``s0``.

Box constraints are hard: the objective is only ever evaluated at points projected onto the box
(the search runs on ``f o proj`` plus a vanishing tie-break on the distance outside the box,
which has the same minimisers in the box and lets the search land exactly on a bound), and the
returned point is projected too. Unlike the reference, vertex values are carried over instead of being
re-evaluated and the best point ever seen is returned, so an iteration costs ``2 n``
evaluations (reflection, then expansion *or* contraction) and the result never gets worse.

Write for one instance; ``vmap`` from outside ([`multistart_torczon`][jaxmpc.optimisers.torczon.multistart_torczon]). The objective is
``fn(x: (n,), args) -> scalar``; NaN values are treated as ``+inf``.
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
    multistart,
    register_solver,
)

# Status codes (failure is data inside jit): the search module's.
TORCZON_OK = SEARCH_OK
TORCZON_NONFINITE = SEARCH_NONFINITE


class TorczonState(NamedTuple):
    """Immutable search state. ``n`` decision variables."""

    simplex: jax.Array  # (n+1, n), unprojected geometry
    values: jax.Array  # (n+1,) ranking values: f(proj(simplex)) + tie-break outside the box
    best_x: jax.Array  # (n,) best projected point seen
    best_f: jax.Array  # () its value
    iteration: jax.Array  # () int32
    n_evals: jax.Array  # () int32
    status: jax.Array  # () int32


# Relative weight of the distance outside the box, added to f(proj(x)). It only breaks the
# ties that the projection creates (all points beyond a face share one value), so that the
# simplex is pulled back to the box instead of drifting away from it.
_OUTSIDE_PENALTY = 1e-6


def _evaluate(fn: Objective, points, args, lo, hi):
    def one(x):
        inside = jnp.clip(x, lo, hi)
        f = fn(inside, args)
        f = jnp.where(jnp.isnan(f), jnp.inf, f)
        outside = jnp.sum(jnp.abs(x - inside) / (hi - lo))
        return f + _OUTSIDE_PENALTY * (1.0 + jnp.abs(f)) * outside, f

    return jax.vmap(one)(points)  # (ranking values, f at the projected points)


def _status(best_f):
    return jnp.where(jnp.isfinite(best_f), TORCZON_OK, TORCZON_NONFINITE).astype(jnp.int32)


def torczon_init(fn: Objective, x0, args, lo, hi, initial_step) -> TorczonState:
    """Initial simplex: ``x0`` (projected) and ``x0 +/- initial_step_i e_i``.

    Args:
        x0: ``(n,)`` start; lo, hi: ``(n,)`` box; initial_step: scalar or ``(n,)`` edge lengths.
    """
    x0 = jnp.clip(x0, lo, hi)
    n = x0.shape[0]
    step = jnp.broadcast_to(jnp.asarray(initial_step, x0.dtype), (n,))
    # Edges along +e_i as in the reference, flipped where that would leave the box (the
    # projection would flatten the first simplex).
    room_up = x0 + step <= hi
    edges = jnp.diag(jnp.where(room_up, step, -step))
    simplex = jnp.concatenate([x0[None], x0[None] + edges], axis=0)
    values, raw = _evaluate(fn, simplex, args, lo, hi)
    best = jnp.argmin(values)
    best_f = raw[best]
    return TorczonState(
        simplex,
        values,
        jnp.clip(simplex[best], lo, hi),
        best_f,
        jnp.int32(0),
        jnp.int32(n + 1),
        _status(best_f),
    )


def torczon_step(fn: Objective, state: TorczonState, args, lo, hi) -> TorczonState:
    """One reflection / expansion / contraction iteration (``2 n`` evaluations)."""
    best = jnp.argmin(state.values)
    # Move the best vertex to row 0 (swap), as the reference does.
    order = jnp.arange(state.values.shape[0]).at[0].set(best).at[best].set(0)
    simplex, values = state.simplex[order], state.values[order]
    s0, f0 = simplex[0], values[0]
    direction = s0[None] - simplex[1:]  # (n, n)

    reflected = simplex[1:] + 2.0 * direction
    f_reflected, raw_reflected = _evaluate(fn, reflected, args, lo, hi)
    reflection_wins = jnp.min(f_reflected) < f0

    # Expansion if the reflection succeeded, contraction otherwise: one batch of n evaluations.
    second = jnp.where(
        reflection_wins, simplex[1:] + 4.0 * direction, simplex[1:] + 0.5 * direction
    )
    f_second, raw_second = _evaluate(fn, second, args, lo, hi)
    expansion_wins = reflection_wins & (jnp.min(f_second) < jnp.min(f_reflected))
    keep_reflection = reflection_wins & ~expansion_wins
    new_rest = jnp.where(keep_reflection, reflected, second)
    new_values_rest = jnp.where(keep_reflection, f_reflected, f_second)
    new_raw_rest = jnp.where(keep_reflection, raw_reflected, raw_second)

    new_simplex = jnp.concatenate([s0[None], new_rest], axis=0)
    new_values = jnp.concatenate([f0[None], new_values_rest])
    # The best vertex of the new simplex is s0 or one of the new points.
    i = jnp.argmin(new_values_rest)
    improved = new_raw_rest[i] < state.best_f
    best_f = jnp.where(improved, new_raw_rest[i], state.best_f)
    best_x = jnp.where(improved, jnp.clip(new_rest[i], lo, hi), state.best_x)
    n = s0.shape[0]
    return TorczonState(
        new_simplex,
        new_values,
        best_x,
        best_f,
        state.iteration + 1,
        state.n_evals + 2 * n,
        _status(best_f),
    )


TorczonResult = SearchResult  # x, f, n_evals, status


def torczon(
    fn: Objective, x0, args, lo, hi, n_iterations: int, initial_step=0.1
) -> TorczonResult:
    """Fixed-budget driver: ``n_iterations`` (static) steps from ``x0`` in a ``fori_loop``.

    Raises:
        ValueError: a negative ``n_iterations``.
    """
    positive_int(n_iterations, "n_iterations", minimum=0)
    state = torczon_init(fn, x0, args, lo, hi, initial_step)
    state = jax.lax.fori_loop(
        0, n_iterations, lambda _, s: torczon_step(fn, s, args, lo, hi), state
    )
    return TorczonResult(state.best_x, state.best_f, state.n_evals, state.status)


def multistart_torczon(
    fn: Objective,
    key,
    warm_start,
    args,
    lo,
    hi,
    n_starts: int,
    n_iterations: int,
    initial_step=0.1,
) -> TorczonResult:
    """Multi-start search: start 0 at ``warm_start``, the others uniform in the box.

    The single-start search is ``vmap``-ed over the starts; the best result is kept.
    ``n_evals`` is the total over all starts.
    """
    positive_int(n_iterations, "n_iterations", minimum=0)
    return multistart(lambda x0: torczon(fn, x0, args, lo, hi, n_iterations, initial_step),
                      key, warm_start, lo, hi, n_starts)


def torczon_search(search, fn, key, warm_x, args, lo, hi, fixed_starts=None):
    """The ``"torczon"`` solver: [`multistart`][jaxmpc.optimisers.search.multistart] Torczon under ``search``'s budget."""
    return multistart(
        lambda x0: torczon(fn, x0, args, lo, hi, search.n_iterations,
                           search.initial_step * (hi - lo)),
        key, warm_x, lo, hi, search.n_starts, fixed_starts, search.switch_margin)


register_solver("torczon", torczon_search, needs_gradient=False,
                budget=lambda search: f"{search.n_iterations} iterations")
