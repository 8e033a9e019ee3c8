"""The perfect-model reference: the same receding-horizon problem, solved on a known model.

At every sample the controller knows the plant *state* ``x[k]`` and its model, and minimises
``cost(y[k+1..k+N], U)`` over the same input profile ``U = A p`` (an
:class:`~jaxmpc.parameterisation.InputProfile`; all ``N`` inputs free is ``knots = range(N)``) inside the same box, by multi-start projected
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
from jaxmpc.consistency import trust_box
from jaxmpc.controller import Decision
from jaxmpc.costs import Cost, check_cost
from jaxmpc.guard import Guard
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.plant import PLANT_OK, Plant, simulate
from jaxmpc.receding_horizon import initial_plan, receding_horizon_step


@dataclasses.dataclass(frozen=True)
class ModelControllerSettings:
    """Static settings of the reference controller.

    Attributes:
        profile: the input parameterisation (the data-driven controller's
            :class:`~jaxmpc.parameterisation.InputProfile`; all ``N`` inputs free is
            ``knots = tuple(range(N))``).
        search: a :class:`~jaxmpc.optimisers.search.Search`, usually a gradient search
            through the model (the reference); ``Search("mppi")`` is the sampling planner of
            learned-dynamics MPC on the true model. The first start is the shifted previous
            plan, the others uniform in the box.
        cold_start: make the second start the box centre at every knot, the same every
            decision (a cold restart: the search does not only follow the previous plan's
            basin). Needs ``search.n_starts >= 2``.
    """

    profile: InputProfile = InputProfile(100, (0, 10))
    search: Search = Search(solver="gradient", n_starts=4, gradient_steps=40,
                            gradient_learning_rate=0.05)
    cold_start: bool = False

    def __post_init__(self):
        if not isinstance(self.profile, InputProfile):
            raise ValueError(f"profile must be an InputProfile; got {self.profile!r}")
        if not isinstance(self.search, Search):
            raise ValueError(f"search must be a Search (e.g. Search('gradient'), with "
                             f"gradients through the model); got {self.search!r}")
        if self.cold_start and self.search.n_starts < 2:
            raise ValueError(f"cold_start needs n_starts >= 2 (the warm start comes first); "
                             f"got n_starts={self.search.n_starts}")

    @property
    def horizon(self) -> int:
        return self.profile.horizon


@dataclasses.dataclass(frozen=True, eq=False)
class ModelController:
    """Receding-horizon economic control on the plant model (see the module docstring)."""

    settings: ModelControllerSettings
    plant: Plant
    cost: Cost
    profile: np.ndarray  # (n_phases, N, n_knots) interpolation matrix per phase
    shift: np.ndarray  # (n_phases, n_knots, n_knots) warm start: the plan one sample later

    @property
    def n_knots(self) -> int:
        return self.settings.profile.n_knots

    @property
    def n_phases(self) -> int:
        """Phases of the decision (:attr:`~jaxmpc.parameterisation.InputProfile.n_phases`)."""
        return self.settings.profile.n_phases

    def initial_guess(self):
        """Box centre at every knot, ``(n_knots, n_u)``."""
        return jnp.asarray(self.settings.profile.initial_guess(self.plant.u_lo,
                                                               self.plant.u_hi))

    def horizon_cost(self, x_flat, x_state, phase=0):
        """``cost(y[k+1..k+N], U(p))`` predicted by the model from state ``x_state``, with the
        profile at ``phase``; ``+inf`` where the solve fails. ``x_flat: (n_knots * n_u,)``."""
        p = x_flat.reshape(self.n_knots, self.plant.n_u)
        u = jnp.asarray(self.profile, p.dtype)[phase] @ p
        xs, _, status = simulate(self.plant, x_state, u)
        y_future = jax.vmap(self.plant.output)(xs[1:])
        value = self.cost(y_future, u)
        return jnp.where(status == PLANT_OK, value, jnp.inf)

    def _phased_cost(self, x_flat, args):
        """:meth:`horizon_cost` as a search objective, ``args = (x_state, phase)``."""
        return self.horizon_cost(x_flat, *args)

    def decide(self, x_state, warm_p, key, radius=1.0, phase=0) -> Decision:
        """One decision from the state ``x_state: (n_x,)`` (pure, jit-able, vmap-able), in
        the trust box of ``radius`` around ``warm_p`` (:func:`jaxmpc.consistency.trust_box`;
        1: the whole input box), at ``phase`` (the aligned blocks'; 0 otherwise)."""
        if isinstance(phase, (int, np.integer)):  # a traced phase is the loop's own
            self.settings.profile.check_phase(phase)
        s, n_u = self.settings, self.plant.n_u
        lo, hi = (jnp.asarray(b, x_state.dtype)
                  for b in s.profile.box(self.plant.u_lo, self.plant.u_hi))
        warm_x = warm_p.reshape(-1).astype(x_state.dtype)
        lo, hi = trust_box(lo, hi, warm_x, radius)
        cold = 0.5 * (lo + hi)[None] if s.cold_start else None
        result = s.search(self._phased_cost, key, warm_x, (x_state, phase), lo, hi,
                          fixed_starts=cold)
        p = result.x.reshape(self.n_knots, n_u)
        return Decision(p[0], p, result.f, result.n_evals, result.status, x_state)

    def decide_on(self, params, observation, warm_p, key, radius=1.0, phase=0) -> Decision:
        """:meth:`decide` on the observed state (``params`` is unused: the model is known)."""
        del params
        return self.decide(observation, warm_p, key, radius, phase)

    def warm_start(self, p, phase=0):
        """The plan ``p`` decided at ``phase``, one sample later (at the next phase)."""
        return jnp.asarray(self.shift, p.dtype)[phase] @ p


def make_model_controller(settings: ModelControllerSettings, plant: Plant,
                          cost: Cost) -> ModelController:
    """A reference controller for ``plant`` (its model) and ``cost``; checks the cost."""
    check_cost(cost, settings.horizon, plant.n_y, plant.n_u)
    return ModelController(settings, plant, cost, settings.profile.matrices(),
                           settings.profile.shifts())


def model_closed_loop(plant: Plant, controller: ModelController, x0, key, n_steps: int):
    """Closed loop of the reference controller on ``plant`` (which may differ from its model),
    through the same :func:`~jaxmpc.receding_horizon.receding_horizon_step` as the
    data-driven loop (a decision with a non-finite cost falls back to the last input).

    Returns ``(x: (T+1, n_x), y: (T, n_y), u: (T, n_u), predicted_cost: (T,), plant_status)``.
    No warm-up: the state is known from the first sample.
    """
    guard = Guard.disabled(plant.n_x, plant.n_u)

    def body(carry, key_k):
        x, plan, status = carry
        plan, decision, guarded = receding_horizon_step(controller, None, guard, plan, x, key_k)
        x_next, step_status = plant.step(x, guarded.u)
        carry = (x_next, plan, jnp.maximum(status, step_status))
        return carry, (x, plant.output(x), guarded.u, decision.predicted_cost)

    centre = jnp.asarray(0.5 * (plant.u_lo + plant.u_hi), x0.dtype)
    init = (x0, initial_plan(controller, centre), jnp.int32(PLANT_OK))
    (x_last, _, status), (xs, ys, us, costs) = jax.lax.scan(
        body, init, jax.random.split(key, n_steps))
    return jnp.concatenate([xs, x_last[None]]), ys, us, costs, status


def batched_model_closed_loop(plant: Plant, controller: ModelController,
                              n_steps: int) -> Callable:
    """A jit-compiled ``run(x0s: (B, n_x), keys: (B,))`` of :func:`model_closed_loop`."""
    positive_int(n_steps, "n_steps")
    return jax.jit(jax.vmap(
        lambda x0, key: model_closed_loop(plant, controller, x0, key, n_steps)))
