"""Searches over a box: one result type, one multi-start helper, one settings value.

A *local search* maps a start ``x0: (n,)`` to a [`SearchResult`][jaxmpc.optimisers.search.SearchResult]; [`multistart`][jaxmpc.optimisers.search.multistart]
runs it from the warm start, optional fixed starts and uniform random starts (vmapped) and
keeps the best. A [`Search`][jaxmpc.optimisers.search.Search] is the value a controller holds: the solver, by its
registered name, and its budget. Solvers are registered in `SOLVERS`
([`register_solver`][jaxmpc.optimisers.search.register_solver]), so configs name them and no caller branches on the name.

Every solver sees only ``fn(x: (n,), args) -> scalar`` and the box ``lo, hi: (n,)``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import (NON_NEGATIVE, POSITIVE, SEED, at_least, check_settings, interval,
                            non_negative_number, one_of, positive_int, setting)

Objective = Callable[["jax.Array", Any], "jax.Array"]  # (strings: no JAX at import)

# Status codes (failure is data inside jit).
SEARCH_OK = 0
SEARCH_NONFINITE = 1  # no finite value was ever found


class SearchResult(NamedTuple):
    """``x: (n,)`` best point, ``f`` its value, ``n_evals`` (objective evaluations, all starts
    together), ``status`` (`SEARCH_OK` or `SEARCH_NONFINITE`)."""

    x: jax.Array
    f: jax.Array
    n_evals: jax.Array
    status: jax.Array


def multistart(local: Callable[..., SearchResult], key, warm_start, lo, hi,
               n_starts: int, fixed_starts=None, switch_margin: float = 0.0,
               start_keys=None) -> SearchResult:
    """Run ``local`` from ``warm_start: (n,)``, then the ``fixed_starts: (k, n)`` (none by
    default), then ``n_starts - 1 - k`` uniform starts in the box drawn from ``key``, all
    ``vmap``-ed; the best result wins and ``n_evals`` is the total.

    ``start_keys``: a key to split into one key per start, for a ``local(start, key)``
    that draws random numbers of its own (``None``: ``local(start)``).

    ``switch_margin`` (``>= 0``, in the objective's units) is a hysteresis: another start
    wins over the warm start's result only when its value is lower by more than the margin
    (ties and near-ties keep the warm start's plan; among the other starts the lowest wins).

    Raises:
        ValueError: ``n_starts < 1``, no room for the fixed starts, or a negative margin.
    """
    positive_int(n_starts, "n_starts")
    non_negative_number(switch_margin, "switch_margin")
    fixed = (jnp.zeros((0, warm_start.shape[0]), warm_start.dtype) if fixed_starts is None
             else jnp.asarray(fixed_starts, warm_start.dtype))
    if fixed.shape[0] > n_starts - 1:
        raise ValueError(f"n_starts={n_starts} leaves no room for the warm start and "
                         f"{fixed.shape[0]} fixed start(s)")
    random_starts = jax.random.uniform(key, (n_starts - 1 - fixed.shape[0],
                                             warm_start.shape[0]), warm_start.dtype, lo, hi)
    starts = jnp.concatenate([warm_start[None], fixed, random_starts], axis=0)
    results = (jax.vmap(local)(starts) if start_keys is None else
               jax.vmap(local)(starts, jax.random.split(start_keys, n_starts)))
    # The warm start is row 0; every other start is handicapped by the margin, so the
    # applied plan changes regime only for a clear predicted gain, not for a near-tie that
    # the surrogate's error decides.
    handicap = jnp.full(results.f.shape, switch_margin, results.f.dtype).at[0].set(0.0)
    winner = jnp.argmin(results.f + handicap)
    return SearchResult(results.x[winner], results.f[winner], jnp.sum(results.n_evals),
                        results.status[winner])


def finite_or_inf(value):
    """``value`` where it is finite, ``+inf`` elsewhere: a non-finite objective value never
    wins a comparison (the sampling searches' rule)."""
    return jnp.where(jnp.isfinite(value), value, jnp.inf)


def multistart_drawing(search: "Search", local: Callable[..., SearchResult], key, warm_x, lo,
                       hi, fixed_starts=None) -> SearchResult:
    """[`multistart`][jaxmpc.optimisers.search.multistart] under ``search``'s starts and switch
    margin, for a ``local(start, start_key)`` that draws random numbers of its own (the
    sampling searches): ``key`` is split into the starts' key and the draws' key."""
    starts_key, draws_key = jax.random.split(key)
    return multistart(local, starts_key, warm_x, lo, hi, search.n_starts, fixed_starts,
                      search.switch_margin, start_keys=draws_key)


Solver = Callable[..., SearchResult]


class SolverEntry(NamedTuple):
    """A registered solver: ``run(search, fn, key, warm_x, args, lo, hi, fixed_starts)``,
    whether it needs a differentiable objective, and ``budget(search) -> str``, its budget
    in words (figure titles, reports)."""

    run: Solver
    needs_gradient: bool
    budget: Callable[["Search"], str]


#: Solvers by name; add one with [`register_solver`][jaxmpc.optimisers.search.register_solver].
SOLVERS: dict[str, SolverEntry] = {}


def register_solver(name: str, run: Solver, needs_gradient: bool,
                    budget: Callable[["Search"], str] | None = None) -> None:
    """Make ``run(search, fn, key, warm_x, args, lo, hi, fixed_starts) -> SearchResult``
    available as ``Search(solver=name)``; ``budget(search)`` says its budget in words
    (default: the starts)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"solver name must be a non-empty string; got {name!r}")
    if budget is not None and not callable(budget):
        raise ValueError(f"budget must be a function of the Search; got {budget!r}")
    SOLVERS[name] = SolverEntry(run, bool(needs_gradient),
                                budget or (lambda search: f"{search.n_starts} start(s)"))


@dataclasses.dataclass(frozen=True)
class Search:
    """A search and its budget (static: they fix loop lengths and the number of starts).

    Attributes:
        solver: a name in `SOLVERS`: ``"torczon"`` (the paper's derivative-free
            search, any surrogate), ``"gradient"`` (multi-start projected Adam; needs a
            differentiable objective), ``"torczon+gradient"`` (Torczon, then gradient
            refinement of its best point, kept only if better), ``"mppi"`` (sampling, the
            planner of learned-dynamics MPC) or ``"cem"`` (the cross-entropy method, PETS'
            planner).
        n_starts: starts per decision (the first is the warm start).
        switch_margin: how much lower (in the objective's units) another start's value must
            be to replace the warm start's plan ([`multistart`][jaxmpc.optimisers.search.multistart]; 0: the lowest wins).
        n_iterations: Torczon iterations per start.
        initial_step: Torczon's initial simplex edge as a fraction of the box width.
        gradient_steps: steps of the gradient phase (``"torczon+gradient"``, ``"gradient"``).
        gradient_learning_rate: the gradient phase's step, in box-normalised units.
        n_samples: ``"mppi"``'s and ``"cem"``'s candidates per iteration.
        temperature: ``"mppi"``'s temperature, relative to the spread of the candidates' values ([`jaxmpc.optimisers.mppi`][jaxmpc.optimisers.mppi]; it runs
            ``n_iterations`` iterations from an initial noise of ``initial_step`` box
            widths).
        n_elites: ``"cem"``'s elites per iteration (``<= n_samples``;
            [`jaxmpc.optimisers.cem`][jaxmpc.optimisers.cem]: ``n_iterations`` iterations from
            a standard deviation of ``initial_step`` box widths).
    """

    solver: str = setting("torczon", one_of(SOLVERS, "a registered solver (`SOLVERS`)"))
    n_starts: int = setting(1, at_least(1))
    n_iterations: int = setting(30, SEED)
    initial_step: float = setting(0.25, interval(0.0, 1.0, "(]"))
    gradient_steps: int = setting(30, SEED)
    gradient_learning_rate: float = setting(0.02, POSITIVE)
    switch_margin: float = setting(0.0, NON_NEGATIVE)
    n_samples: int = setting(32, at_least(1))
    temperature: float = setting(0.1, POSITIVE)
    n_elites: int = setting(4, at_least(1))

    def __post_init__(self):
        check_settings(self)
        if self.solver == "cem" and self.n_elites > self.n_samples:
            raise ValueError(f"n_elites must be <= n_samples={self.n_samples} for the cem "
                             f"solver; got {self.n_elites}")

    @property
    def needs_gradient(self) -> bool:
        return SOLVERS[self.solver].needs_gradient

    @property
    def budget(self) -> str:
        """The solver's budget in words, e.g. ``"30 iterations"`` (its registry entry's)."""
        return SOLVERS[self.solver].budget(self)

    def __call__(self, fn: Objective, key, warm_x, args, lo, hi,
                 fixed_starts=None) -> SearchResult:
        """Minimise ``fn(., args)`` over the box from ``warm_x: (n,)`` (pure, jit-able)."""
        return SOLVERS[self.solver].run(self, fn, key, warm_x, args, lo, hi, fixed_starts)
