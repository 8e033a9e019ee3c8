"""The closed loop: plant + controller as one ``lax.scan``, ``vmap``-ed over scenarios.

Sample ``k``: measure ``y[k] = output(x[k])``; if ``k < N`` apply the warm-up input (the
buffer of past measurements is not full yet, paper section 5), else decide with the
controller; then ``x[k+1] = step(x[k], u[k])``. The warm-up and the controlled phase are two
scans, so the warm-up samples cost no optimisation.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxmpc.controller import Controller
from jaxmpc.plant import PLANT_OK, Plant


class ClosedLoopResult(NamedTuple):
    """Trajectories of one scenario (a leading ``B`` axis when batched).

    ``x: (T+1, n_x)``, ``y: (T, n_y)``, ``u: (T, n_u)``, ``predicted_cost: (T,)`` (NaN during
    warm-up), ``n_evals: (T,)`` surrogate evaluations per step, ``solver_status: (T,)``,
    ``plant_status: ()`` worst plant status over the run.
    """

    x: jax.Array
    y: jax.Array
    u: jax.Array
    predicted_cost: jax.Array
    n_evals: jax.Array
    solver_status: jax.Array
    plant_status: jax.Array


def closed_loop(plant: Plant, controller: Controller, params, x0, warmup_u, key, n_steps: int):
    """One closed-loop run (write for one instance; see :func:`batched_closed_loop`).

    Args:
        params: surrogate parameters.
        x0: ``(n_x,)`` initial state.
        warmup_u: ``(N, n_u)`` inputs applied while the buffer fills.
        key: randomness of the multi-start search.
        n_steps: ``T >= N`` total samples (static).
    """
    horizon = controller.settings.horizon
    if n_steps < horizon:
        raise ValueError(f"n_steps must be >= horizon N={horizon}; got {n_steps}")
    dtype = x0.dtype

    def warmup_body(carry, u_k):
        x, status = carry
        y_k = plant.output(x)
        x_next, step_status = plant.step(x, u_k)
        return (x_next, jnp.maximum(status, step_status)), (x, y_k)

    (x, plant_status), (x_warm, y_warm) = jax.lax.scan(
        warmup_body, (x0, jnp.int32(PLANT_OK)), warmup_u
    )

    def control_body(carry, key_k):
        x, y_buffer, u_buffer, warm_p, status = carry
        y_k = plant.output(x)
        y_buffer = jnp.concatenate([y_buffer[1:], y_k[None]], axis=0)
        decision = controller.decide(params, y_buffer, u_buffer, warm_p, key_k)
        u_k = decision.u
        x_next, step_status = plant.step(x, u_k)
        carry = (
            x_next,
            y_buffer,
            jnp.concatenate([u_buffer[1:], u_k[None]], axis=0),
            controller.warm_start(decision.p),
            jnp.maximum(status, step_status),
        )
        out = (x, y_k, u_k, decision.predicted_cost, decision.n_evals, decision.status)
        return carry, out

    keys = jax.random.split(key, n_steps - horizon)
    init = (x, y_warm, warmup_u.astype(dtype), controller.initial_guess().astype(dtype),
            plant_status)
    (x_last, _, _, _, plant_status), outs = jax.lax.scan(control_body, init, keys)
    x_ctl, y_ctl, u_ctl, cost_ctl, evals_ctl, status_ctl = outs
    return ClosedLoopResult(
        x=jnp.concatenate([x_warm, x_ctl, x_last[None]], axis=0),
        y=jnp.concatenate([y_warm, y_ctl], axis=0),
        u=jnp.concatenate([warmup_u.astype(dtype), u_ctl], axis=0),
        predicted_cost=jnp.concatenate([jnp.full((horizon,), jnp.nan, dtype), cost_ctl]),
        n_evals=jnp.concatenate([jnp.zeros((horizon,), jnp.int32), evals_ctl]),
        solver_status=jnp.concatenate([jnp.zeros((horizon,), jnp.int32), status_ctl]),
        plant_status=plant_status,
    )


def batched_closed_loop(plant: Plant, controller: Controller, n_steps: int):
    """A jit-compiled ``run(params, x0s: (B, n_x), warmup_u: (B, N, n_u), keys: (B,))``.

    All scenarios run as one computation (``vmap`` over the leading axis).
    """

    def run(params, x0s, warmup_u, keys):
        return jax.vmap(
            lambda x0, w, k: closed_loop(plant, controller, params, x0, w, k, n_steps)
        )(x0s, warmup_u, keys)

    jitted = jax.jit(run)

    def checked(params, x0s, warmup_u, keys):
        controller.check_params(params)
        return jitted(params, x0s, warmup_u, keys)

    def lower(params, *args):
        controller.check_params(params)
        return jitted.lower(params, *args)

    checked.lower = lower  # compile ahead of time: run.lower(...).compile()
    return checked
