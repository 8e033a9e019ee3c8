"""The perfect-model reference: the same receding-horizon problem, solved on a known model.

At every sample the controller knows the plant *state* ``x[k]`` and its model, and minimises
``cost(y[k+1..k+N], U)`` over the same piecewise-linear input profile ``U = A p`` (or all
``N`` inputs free, ``knots = range(N)``) inside the same box, by multi-start projected
gradient with gradients through the diffrax plant solve. It applies ``U[0]``. It is the
yardstick of how much of the attainable economic performance a data-driven controller
recovers, and a model-based economic NMPC on its own for users who have a model.

Write for one instance (:meth:`ModelController.decide`, :func:`model_closed_loop`);
:func:`batched_model_closed_loop` vmaps and jit-compiles over initial states.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import positive_int
from jaxmpc.controller import Decision
from jaxmpc.costs import Cost, check_cost
from jaxmpc.optimisers.gradient import multistart_gradient
from jaxmpc.parameterisation import check_knots, interpolation_matrix
from jaxmpc.plant import PLANT_OK, Plant, simulate


@dataclasses.dataclass(frozen=True)
class ModelControllerSettings:
    """Static settings of the reference controller.

    Attributes:
        horizon: ``N``.
        knots: knot indices of the input profile; ``None`` leaves all ``N`` inputs free.
        n_starts: gradient starts per decision (the first is the shifted previous plan, the
            others uniform in the box).
        cold_start: make the second start the box centre at every knot, the same every
            decision (a cold restart: the search does not only follow the previous plan's
            basin). Needs ``n_starts >= 2``.
        gradient_steps, learning_rate: projected Adam in box-normalised coordinates.
    """

    horizon: int = 100
    knots: tuple[int, ...] | None = (0, 10)
    n_starts: int = 4
    gradient_steps: int = 40
    learning_rate: float = 0.05
    cold_start: bool = False

    def __post_init__(self):
        positive_int(self.horizon, "horizon (N)")
        knots = tuple(range(self.horizon)) if self.knots is None else self.knots
        object.__setattr__(self, "knots", check_knots(knots, self.horizon))
        positive_int(self.n_starts, "n_starts")
        if self.cold_start and self.n_starts < 2:
            raise ValueError(f"cold_start needs n_starts >= 2 (the warm start comes first); "
                             f"got n_starts={self.n_starts}")
        positive_int(self.gradient_steps, "gradient_steps", minimum=0)
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0; got {self.learning_rate!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class ModelController:
    """Receding-horizon economic control on the plant model (see the module docstring)."""

    settings: ModelControllerSettings
    plant: Plant
    cost: Cost
    profile: np.ndarray  # (N, n_knots) interpolation matrix
    shift: np.ndarray  # (n_knots, n_knots) warm start: the plan one sample later

    @property
    def n_knots(self) -> int:
        return len(self.settings.knots)

    def initial_guess(self):
        """Box centre at every knot, ``(n_knots, n_u)``."""
        centre = 0.5 * (self.plant.u_lo + self.plant.u_hi)
        return jnp.asarray(np.tile(centre, (self.n_knots, 1)))

    def horizon_cost(self, x_flat, x_state):
        """``cost(y[k+1..k+N], U(p))`` predicted by the model from state ``x_state``;
        ``+inf`` where the solve fails. ``x_flat: (n_knots * n_u,)``."""
        p = x_flat.reshape(self.n_knots, self.plant.n_u)
        u = jnp.asarray(self.profile, p.dtype) @ p
        xs, _, status = simulate(self.plant, x_state, u)
        y_future = jax.vmap(self.plant.output)(xs[1:])
        value = self.cost(y_future, u)
        return jnp.where(status == PLANT_OK, value, jnp.inf)

    def decide(self, x_state, warm_p, key) -> Decision:
        """One decision from the state ``x_state: (n_x,)`` (pure, jit-able, vmap-able)."""
        s, n_u = self.settings, self.plant.n_u
        lo = jnp.asarray(np.tile(self.plant.u_lo, self.n_knots), x_state.dtype)
        hi = jnp.asarray(np.tile(self.plant.u_hi, self.n_knots), x_state.dtype)
        cold = 0.5 * (lo + hi)[None] if s.cold_start else None
        result = multistart_gradient(self.horizon_cost, key,
                                     warm_p.reshape(-1).astype(x_state.dtype), x_state, lo, hi,
                                     s.n_starts, s.gradient_steps, s.learning_rate, cold)
        p = result.x.reshape(self.n_knots, n_u)
        return Decision(p[0], p, result.f, result.n_evals, result.status, x_state)

    def warm_start(self, p):
        return jnp.asarray(self.shift, p.dtype) @ p


def make_model_controller(settings: ModelControllerSettings, plant: Plant,
                          cost: Cost) -> ModelController:
    """A reference controller for ``plant`` (its model) and ``cost``; checks the cost."""
    check_cost(cost, settings.horizon, plant.n_y, plant.n_u)
    knots, horizon = settings.knots, settings.horizon
    profile = interpolation_matrix(knots, horizon)
    shift = interpolation_matrix(knots, horizon, offset=1)[list(knots)]
    return ModelController(settings, plant, cost, profile, shift)


def model_closed_loop(plant: Plant, controller: ModelController, x0, key, n_steps: int):
    """Closed loop of the reference controller on ``plant`` (which may differ from its model).

    Returns ``(x: (T+1, n_x), y: (T, n_y), u: (T, n_u), predicted_cost: (T,), plant_status)``.
    No warm-up: the state is known from the first sample.
    """
    def body(carry, key_k):
        x, warm_p, status = carry
        decision = controller.decide(x, warm_p, key_k)
        x_next, step_status = plant.step(x, decision.u)
        carry = (x_next, controller.warm_start(decision.p), jnp.maximum(status, step_status))
        return carry, (x, plant.output(x), decision.u, decision.predicted_cost)

    init = (x0, controller.initial_guess().astype(x0.dtype), jnp.int32(PLANT_OK))
    (x_last, _, status), (xs, ys, us, costs) = jax.lax.scan(
        body, init, jax.random.split(key, n_steps))
    return jnp.concatenate([xs, x_last[None]]), ys, us, costs, status


def batched_model_closed_loop(plant: Plant, controller: ModelController,
                              n_steps: int) -> Callable:
    """A jit-compiled ``run(x0s: (B, n_x), keys: (B,))`` of :func:`model_closed_loop`."""
    positive_int(n_steps, "n_steps")
    return jax.jit(jax.vmap(
        lambda x0, key: model_closed_loop(plant, controller, x0, key, n_steps)))
