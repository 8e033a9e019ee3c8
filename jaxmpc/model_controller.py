"""The perfect-model reference: the same receding-horizon problem, solved on a known model.

At every sample the controller knows the plant *state* ``x[k]`` and its model, and minimises
``cost(y[k+1..k+N], U)`` over the same input profile ``U = A p`` (an
[`InputProfile`][jaxmpc.parameterisation.InputProfile]; all ``N`` inputs free is ``knots = range(N)``) inside the same box, by multi-start projected
gradient with gradients through the diffrax plant solve. It applies ``U[0]``. It is the
yardstick of how much of the attainable economic performance a data-driven controller
recovers, and a model-based economic NMPC on its own for users who have a model.

It runs in the one closed loop ([`jaxmpc.closed_loop.closed_loop`][jaxmpc.closed_loop.closed_loop]), which hands every
controller the plant state in its [`Observation`][jaxmpc.protocol.Observation]: the same scenarios,
warm-up and guard as the data-driven methods.
"""

from __future__ import annotations

import dataclasses

from jaxmpc._lazy import jax, jnp
from jaxmpc.costs import Cost, check_cost
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.plant import PLANT_OK, Plant, simulate
from jaxmpc.planner import Decision, PlannedController, ProfilePlanner, make_planner
from jaxmpc.protocol import Observation


@dataclasses.dataclass(frozen=True)
class ModelControllerSettings:
    """Static settings of the reference controller.

    Attributes:
        profile: the input parameterisation (the data-driven controller's
            [`InputProfile`][jaxmpc.parameterisation.InputProfile]; all ``N`` inputs free is
            ``knots = tuple(range(N))``).
        search: a [`Search`][jaxmpc.optimisers.search.Search], usually a gradient search
            through the model (the reference); ``Search("mppi")`` is the sampling planner of
            learned-dynamics MPC on the true model. The first start is the shifted previous
            plan, the others uniform in the box.
        cold_start: make the second start the box centre at every knot, the same every
            decision (a cold restart: the search does not only follow the previous plan's
            basin). Needs ``search.n_starts >= 2``.
        move_penalty: weight of the planner's move penalty
            ([`jaxmpc.planner.ProfilePlanner.penalised`][jaxmpc.planner.ProfilePlanner.penalised]); 0: none.
    """

    profile: InputProfile = InputProfile(100, (0, 10))
    search: Search = Search(solver="gradient", n_starts=4, gradient_steps=40,
                            gradient_learning_rate=0.05)
    cold_start: bool = False
    move_penalty: float = 0.0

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
class ModelController(PlannedController):
    """Receding-horizon economic control on the plant model (see the module docstring).

    Its observation must carry the state (``Observation(y_past, u_past, x)``); its ``params``
    are unused (``None``: the model is known); its decision's row is the state."""

    settings: ModelControllerSettings
    plant: Plant
    cost: Cost
    planner: ProfilePlanner
    n_y: int

    @property
    def n_features(self) -> int:
        """The state's width ``n_x`` (the decision's row)."""
        return self.plant.n_x

    def check_params(self, params) -> None:
        """Any ``params`` serve (the model is known; ``None`` by convention)."""

    def horizon_cost(self, x_flat, x_state, phase=0):
        """``cost(y[k+1..k+N], U(p))`` predicted by the model from state ``x_state``, with the
        profile at ``phase``; ``+inf`` where the solve fails. ``x_flat: (n_knots * n_u,)``."""
        u = self.planner.inputs(x_flat, phase)
        xs, _, status = simulate(self.plant, x_state, u)
        y_future = jax.vmap(self.plant.output)(xs[1:])
        value = self.cost(y_future, u)
        return jnp.where(status == PLANT_OK, value, jnp.inf)

    def prepare(self, params, observation, phase):
        """``(x_state, phase)``: the state of ``observation``; ``ValueError`` without one."""
        x_state = observation[2] if len(observation) > 2 else None
        if x_state is None:
            raise ValueError("the model controller decides on the plant state: give "
                             "Observation(y_past, u_past, x)")
        if jnp.shape(x_state) != (self.plant.n_x,):
            raise ValueError(f"the observed state must have shape ({self.plant.n_x},); got "
                             f"{jnp.shape(x_state)}")
        return x_state, phase

    def objective(self, x, args):
        """`horizon_cost` as the planner's objective, ``args = (x_state, phase)``."""
        return self.horizon_cost(x, *args)

    def row(self, x, args):
        return args[0]

    def decide(self, x_state, warm_p, key, radius=1.0, phase=0) -> Decision:
        """`decide_on` from the state ``x_state: (n_x,)`` alone (pure, jit-able,
        vmap-able)."""
        n, dtype = self.horizon, x_state.dtype
        observation = Observation(jnp.zeros((n, self.n_y), dtype),
                                  jnp.zeros((n, self.n_u), dtype), x_state)
        return self.decide_on(None, observation, warm_p, key, radius, phase)


def make_model_controller(settings: ModelControllerSettings, plant: Plant,
                          cost: Cost) -> ModelController:
    """A model-based controller for ``plant`` (its model: the true plant or a user's) and
    ``cost``; checks the cost. ``ValueError`` for bad settings (named)."""
    if not isinstance(settings, ModelControllerSettings):
        raise ValueError(f"settings must be ModelControllerSettings; got {settings!r}")
    check_cost(cost, settings.horizon, plant.n_y, plant.n_u)
    planner = make_planner(settings.profile, settings.search, plant.u_lo, plant.u_hi,
                           settings.move_penalty, settings.cold_start)
    return ModelController(settings, plant, cost, planner, int(plant.n_y))
