"""Horizon costs ``cost(y_future: (N, n_y), u_future: (N, n_u)) -> scalar`` (lower is better).

``y_future = y[k+1 .. k+N]`` and ``u_future = u[k .. k+N-1]`` for a decision at sample ``k``.
Any jit-able function with this signature is a cost; [`economic_cost`][jaxmpc.costs.economic_cost] is the paper's.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import non_negative_number

Cost = Callable[["jax.Array", "jax.Array"], "jax.Array"]  # (strings: no JAX at import)


def economic_cost(alpha: float = 0.0, output_index: int = 0) -> Cost:
    """The paper's economic cost ``-(mean(y_future) + alpha * y_{k+N})`` on one output channel.

    The terminal weight ``alpha`` defaults to 0 on purpose: in closed loop a large terminal
    weight makes the receding-horizon controller procrastinate (the best open-loop profile waits
    at low input and pulses at the end of the horizon, only the first, low, input is applied) and
    production collapses towards 0, even with the true model. The paper's fit figure uses
    ``alpha = 100``; a moderate ``alpha ~ 0.3`` helps rich parameterisations reach periodic
    operation; ``alpha >= 1`` can make a local search fall into the collapse.
    """
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.number)) \
            or not np.isfinite(alpha):
        raise ValueError(f"alpha must be a finite number; got {alpha!r}")
    if isinstance(output_index, bool) or not isinstance(output_index, (int, np.integer)) \
            or output_index < 0:
        raise ValueError(f"output_index must be an integer >= 0; got {output_index!r}")

    def cost(y_future, u_future):
        if output_index >= jnp.shape(y_future)[-1]:
            raise ValueError(f"economic_cost: output_index={output_index} but the plant has "
                             f"n_y={jnp.shape(y_future)[-1]} output(s)")
        y = y_future[:, output_index]
        return -(jnp.mean(y) + alpha * y[-1])

    return cost


def tracking_cost(reference, input_weight: float = 0.0, input_reference=None) -> Cost:
    """Quadratic tracking ``mean(|y - r|^2) + input_weight * mean(|u - u_r|^2)``.

    Args:
        reference: output set point, shape ``(n_y,)`` (a scalar for one output).
        input_weight: weight of the input term (>= 0).
        input_reference: input set point ``(n_u,)``; ``None`` penalises ``u`` itself.
    """
    r = np.atleast_1d(np.asarray(reference, dtype=float))
    if r.ndim != 1 or not np.all(np.isfinite(r)):
        raise ValueError(f"reference must be a finite vector (n_y,); got {reference!r}")
    non_negative_number(input_weight, "input_weight")
    u_r = None if input_reference is None else np.atleast_1d(np.asarray(input_reference, float))

    def cost(y_future, u_future):
        if jnp.shape(y_future)[-1] != r.shape[0]:
            raise ValueError(f"tracking_cost: reference has {r.shape[0]} value(s) but the "
                             f"plant has n_y={jnp.shape(y_future)[-1]} output(s)")
        du = u_future if u_r is None else u_future - u_r
        return (jnp.mean(jnp.sum((y_future - r) ** 2, axis=-1))
                + input_weight * jnp.mean(jnp.sum(du**2, axis=-1)))

    return cost


def with_output_bounds(cost: Cost, lo=None, hi=None, weight: float = 100.0) -> Cost:
    """``cost`` plus a soft output constraint ``lo <= y <= hi`` by an exterior penalty
    ``weight * mean(sum(max(0, lo - y, y - hi)^2))``; ``None`` leaves a side open.

    A hard constraint on a *learned* cost would have to trust the surrogate's extrapolation;
    as a penalty it becomes part of the labels, so the surrogate learns it from data.
    """
    lo_ = None if lo is None else np.atleast_1d(np.asarray(lo, dtype=float))
    hi_ = None if hi is None else np.atleast_1d(np.asarray(hi, dtype=float))
    for name, bound in (("lo", lo_), ("hi", hi_)):
        if bound is not None and (bound.ndim != 1 or np.any(np.isnan(bound))):
            raise ValueError(f"output bound {name} must be a vector (n_y,) without NaN; "
                             f"got {bound!r}")
    if lo_ is not None and hi_ is not None and np.any(lo_ > hi_):
        raise ValueError(f"output bounds need lo <= hi; got lo={lo!r}, hi={hi!r}")
    non_negative_number(weight, "weight")

    def penalised(y_future, u_future):
        violation = jnp.zeros_like(y_future)
        if lo_ is not None:
            violation = jnp.maximum(violation, lo_ - y_future)
        if hi_ is not None:
            violation = jnp.maximum(violation, y_future - hi_)
        return cost(y_future, u_future) + weight * jnp.mean(jnp.sum(violation**2, axis=-1))

    return penalised


def check_cost(cost: Cost, horizon: int, n_y: int, n_u: int) -> None:
    """Raise ``ValueError`` unless ``cost`` maps ``((N, n_y), (N, n_u))`` to a scalar."""
    try:
        out = jax.eval_shape(
            cost,
            jax.ShapeDtypeStruct((horizon, n_y), jnp.float32),
            jax.ShapeDtypeStruct((horizon, n_u), jnp.float32),
        )
    except Exception as err:  # a user function can fail in any way; say which one it was
        raise ValueError(f"cost failed on inputs of shape ({horizon}, {n_y}), ({horizon}, {n_u}): "
                         f"{err}") from err
    if not hasattr(out, "shape") or out.shape != ():
        raise ValueError(f"cost must return a scalar for y_future: ({horizon}, {n_y}), "
                         f"u_future: ({horizon}, {n_u}); got {out!r}")


#: Built-in costs by name (``[cost] name`` in a config): factories of a cost, whose keyword
#: arguments are ``[cost.options]``.
BUILTIN_COSTS = {"economic": economic_cost, "tracking": tracking_cost}
