"""Horizon costs ``cost(y_future: (N, n_y), u_future: (N, n_u)) -> scalar`` (lower is better).

``y_future = y[k+1 .. k+N]`` and ``u_future = u[k .. k+N-1]`` for a decision at sample ``k``.
Any jit-able function with this signature is a cost; :func:`economic_cost` is the paper's.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

Cost = Callable[[jax.Array, jax.Array], jax.Array]


def economic_cost(alpha: float = 0.0, output_index: int = 0) -> Cost:
    """The paper's economic cost ``-(mean(y_future) + alpha * y_{k+N})`` on one output channel.

    The terminal weight ``alpha`` defaults to 0 on purpose: in closed loop a large terminal
    weight makes the receding-horizon controller procrastinate (the best open-loop profile waits
    at low input and pulses at the end of the horizon, only the first, low, input is applied) and
    production collapses towards 0, even with the true model. The paper's fit figure uses
    ``alpha = 100``; a moderate ``alpha ~ 0.3`` helps rich parameterisations reach periodic
    operation; ``alpha >= 1`` can make a local search fall into the collapse.
    """
    if not np.isfinite(alpha):
        raise ValueError(f"alpha must be finite; got {alpha!r}")

    def cost(y_future, u_future):
        y = y_future[:, output_index]
        return -(jnp.mean(y) + alpha * y[-1])

    return cost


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
        raise ValueError(f"cost must return a scalar; got {out!r}")
