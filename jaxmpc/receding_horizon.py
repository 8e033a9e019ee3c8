"""The receding-horizon step, one function for every driver.

Decide on the latest observation, let the guard look at the decision, and shift the plan by
one sample to warm-start the next decision. The batched closed loop
([`jaxmpc.closed_loop.closed_loop`][jaxmpc.closed_loop.closed_loop]) and the step-by-step
[`LiveController`][jaxmpc.live.LiveController] both call [`receding_horizon_step`][jaxmpc.receding_horizon.receding_horizon_step], for every
method; what it needs of a controller is the protocol [`jaxmpc.protocol.RecedingHorizon`][jaxmpc.protocol.RecedingHorizon]
(``decide_on``, ``warm_start``, ``initial_guess``, ``n_phases`` and ``horizon``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxmpc.consistency import TrustState, initial_trust, remember, update_trust
from jaxmpc.guard import Guard, GuardedInput, guard_decision


class PlanState(NamedTuple):
    """What a receding-horizon controller carries from one sample to the next."""

    warm_p: jax.Array  # (n_knots, n_u) the previous plan shifted by one sample
    last_good_u: jax.Array  # (n_u,) the last input the guard did not override
    trust: TrustState  # the consistency guard's memory and trust radius
    phase: jax.Array = 0  # () int: the aligned blocks' phase, k mod n_phases (0 otherwise)


def initial_plan(controller, last_u) -> PlanState:
    """The plan before the first decision: the controller's initial guess, and ``last_u:
    (n_u,)`` (e.g. the last warm-up input) as the input to fall back on."""
    return PlanState(controller.initial_guess().astype(last_u.dtype), last_u,
                     initial_trust(controller.horizon, last_u.dtype), jnp.int32(0))


def receding_horizon_step(controller, params, guard: Guard, state: PlanState, observation,
                          key, realised=None):
    """One decision, guarded, and the next plan state (pure, jit-able, vmap-able).

    Args:
        controller: a [`RecedingHorizon`][jaxmpc.protocol.RecedingHorizon].
        params: the controller's parameters (the surrogate's, the learned model's; ``None``
            for a known model).
        observation: a [`Observation`][jaxmpc.protocol.Observation].
        guard: [`Guard`][jaxmpc.guard.Guard].
        state: [`PlanState`][jaxmpc.receding_horizon.PlanState].
        key: randomness of the search.
        realised: ``()`` the cost the decision made ``N`` samples ago actually incurred (what
            the consistency guard scores; ``None``/NaN: unknown).

    Returns:
        ``(next_state, decision, guarded)``: the [`PlanState`][jaxmpc.receding_horizon.PlanState] for the next sample, the
        [`Decision`][jaxmpc.planner.Decision] and the [`GuardedInput`][jaxmpc.guard.GuardedInput]
        (``guarded.u`` is the input to apply).
    """
    realised = jnp.nan if realised is None else realised
    trust = update_trust(guard.consistency, state.trust, realised)
    phase = jnp.asarray(state.phase, jnp.int32)
    decision = controller.decide_on(params, observation, state.warm_p, key, trust.radius,
                                    phase)
    guarded: GuardedInput = guard_decision(guard, decision, state.last_good_u)
    trust = remember(trust, jnp.where(guarded.distrusted, jnp.nan, decision.predicted_cost))
    next_state = PlanState(controller.warm_start(decision.p, phase), guarded.last_good_u,
                           trust, (phase + 1) % controller.n_phases)
    return next_state, decision, guarded
