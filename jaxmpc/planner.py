"""The planning every receding-horizon method shares, written once: a search over the knot
values of an input profile, inside the input box and the trust box, from the previous plan.

A method (cost identification, learned dynamics, a known model) says only *what a plan
costs*: ``objective(x, args)`` for the flat knot values ``x: (n_knots * n_u,)``, and how it
prepares ``args`` from an observation. [`ProfilePlanner`][jaxmpc.planner.ProfilePlanner] does the rest:

* the input profile ``U = A p`` ([`InputProfile`][jaxmpc.parameterisation.InputProfile]) and its
  phases;
* the box of the knot values, narrowed to the trust box of the consistency guard
  ([`jaxmpc.consistency.trust_box`][jaxmpc.consistency.trust_box]);
* the initial guess (the box centre) and the warm start (the previous plan one sample later);
* the move penalty (``mean(((x - x_warm) / box width)^2)``, added to any objective) and the
  optional cold start (the box centre as a second start);
* the search ([`Search`][jaxmpc.optimisers.search.Search]) and the [`Decision`][jaxmpc.planner.Decision] it gives.

[`PlannedController`][jaxmpc.planner.PlannedController] is the base of the library's JAX controllers: it holds a planner
and implements the receding-horizon protocol ([`jaxmpc.protocol.RecedingHorizon`][jaxmpc.protocol.RecedingHorizon])
from three methods of the subclass: ``prepare``, ``objective`` and ``row``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import as_box, non_negative_number
from jaxmpc.consistency import trust_box
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile


class Decision(NamedTuple):
    """One decision of any receding-horizon controller.

    ``u: (n_u,)`` the input to apply (``p[0]``), ``p: (n_knots, n_u)`` the plan,
    ``predicted_cost: ()`` its cost as the method predicts it (move penalty included),
    ``n_evals: ()`` objective evaluations, ``status: ()`` the solver's status (0 = ok), and
    ``features: (n_features,)`` the decision as a row of the method's learning data (the
    regressor its fit sees for this decision), which the guard's drift check compares with
    the rows learned from."""

    u: jax.Array
    p: jax.Array
    predicted_cost: jax.Array
    n_evals: jax.Array
    status: jax.Array
    features: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class ProfilePlanner:
    """The profile, box, search and warm start of a receding-horizon decision.

    Build with [`make_planner`][jaxmpc.planner.make_planner]. ``interpolation: (n_phases, N, n_knots)`` gives the
    profile of one channel's knot values per phase; ``shift: (n_phases, n_knots, n_knots)``
    the plan delayed by one sample."""

    profile: InputProfile
    search: Search
    u_lo: np.ndarray
    u_hi: np.ndarray
    move_penalty: float
    cold_start: bool
    interpolation: np.ndarray
    shift: np.ndarray

    @property
    def horizon(self) -> int:
        return self.profile.horizon

    @property
    def n_u(self) -> int:
        return int(self.u_lo.shape[0])

    @property
    def n_knots(self) -> int:
        return self.profile.n_knots

    @property
    def n_phases(self) -> int:
        """Phases of the decision ([`n_phases`][jaxmpc.parameterisation.InputProfile.n_phases])."""
        return self.profile.n_phases

    def initial_guess(self):
        """Box centre at every knot, ``(n_knots, n_u)``."""
        return jnp.asarray(self.profile.initial_guess(self.u_lo, self.u_hi))

    def knots(self, x):
        """The flat decision ``x: (n_knots * n_u,)`` as knot values ``(n_knots, n_u)``."""
        return x.reshape(self.n_knots, self.n_u)

    def inputs(self, x, phase=0):
        """The input profile ``U(p): (N, n_u)`` of the flat decision ``x`` at ``phase``."""
        p = self.knots(x)
        return jnp.asarray(self.interpolation, p.dtype)[phase] @ p

    def warm_start(self, p, phase=0):
        """The plan ``p: (n_knots, n_u)`` decided at ``phase``, one sample later: knot values
        ``(n_knots, n_u)`` at the next phase."""
        return jnp.asarray(self.shift, p.dtype)[phase] @ p

    def penalised(self, objective, warm_x):
        """``objective`` plus the move penalty around ``warm_x`` (itself when the penalty is
        0). Moment features see few combinations of the knot values, and a model may be flat
        along some: the penalty picks the plan closest to the previous one among equals,
        which stops the applied input from chattering."""
        if self.move_penalty == 0.0:
            return objective
        width = jnp.asarray(np.tile(self.u_hi - self.u_lo, self.n_knots), warm_x.dtype)

        def with_penalty(x, args):
            return objective(x, args) + self.move_penalty * jnp.mean(((x - warm_x) / width) ** 2)

        return with_penalty

    def plan(self, objective, args, warm_p, key, radius=1.0, dtype=None):
        """Search ``objective(x, args)`` over the knot values in the box, narrowed to the
        trust box of ``radius`` box widths around ``warm_p: (n_knots, n_u)`` (1: the whole
        box); the first start is ``warm_p``. Returns the search's result (``x``, ``f``,
        ``n_evals``, ``status``)."""
        dtype = warm_p.dtype if dtype is None else dtype
        lo, hi = (jnp.asarray(b, dtype) for b in self.profile.box(self.u_lo, self.u_hi))
        warm_x = warm_p.reshape(-1).astype(dtype)
        lo, hi = trust_box(lo, hi, warm_x, radius)
        cold = 0.5 * (lo + hi)[None] if self.cold_start else None
        return self.search(self.penalised(objective, warm_x), key, warm_x, args, lo, hi,
                           fixed_starts=cold)


def make_planner(profile: InputProfile, search: Search, u_lo, u_hi, move_penalty: float = 0.0,
                 cold_start: bool = False) -> ProfilePlanner:
    """A planner over ``profile`` in the box ``u_lo, u_hi: (n_u,)`` with ``search``.

    Raises:
        ValueError: a bad profile, search, box or penalty (named), or a cold start with
            fewer than two starts (the warm start comes first).
    """
    if not isinstance(profile, InputProfile):
        raise ValueError(f"profile must be an InputProfile; got {profile!r}")
    if not isinstance(search, Search):
        raise ValueError(f"search must be a Search; got {search!r}")
    lo, hi = as_box(u_lo, u_hi)
    non_negative_number(move_penalty, "move_penalty")
    if cold_start and search.n_starts < 2:
        raise ValueError(f"cold_start needs n_starts >= 2 (the warm start comes first); "
                         f"got n_starts={search.n_starts}")
    return ProfilePlanner(profile, search, lo, hi, float(move_penalty), bool(cold_start),
                          profile.matrices(), profile.shifts())


class _FromPlanner:
    """An attribute of a controller that is its planner's attribute of the same name."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, controller, owner=None):
        return self if controller is None else getattr(controller.planner, self.name)


class PlannedController:
    """A receding-horizon controller over a [`ProfilePlanner`][jaxmpc.planner.ProfilePlanner] (the protocol's one
    implementation, [`jaxmpc.protocol.RecedingHorizon`][jaxmpc.protocol.RecedingHorizon]).

    A subclass is a frozen dataclass with a ``planner`` field and ``n_y``, and supplies:

    * ``prepare(params, observation, phase) -> args``: what a decision needs from the
      observation ([`jaxmpc.protocol.Observation`][jaxmpc.protocol.Observation]) and the parameters;
    * ``objective(x, args) -> ()``: the cost of the flat plan ``x``;
    * ``row(x, args) -> (n_features,)``: the decision as a row of its learning data;
    * ``check_params(params)`` and the property ``n_features``.
    """

    planner: ProfilePlanner
    n_y: int

    # The planner's own: the horizon, the box, the knots and the phases.
    horizon = _FromPlanner()
    n_u = _FromPlanner()
    u_lo = _FromPlanner()
    u_hi = _FromPlanner()
    n_knots = _FromPlanner()
    n_phases = _FromPlanner()

    def initial_guess(self):
        """Box centre at every knot, ``(n_knots, n_u)``."""
        return self.planner.initial_guess()

    def warm_start(self, p, phase=0):
        """The plan ``p`` decided at ``phase``, one sample later (at the next phase)."""
        return self.planner.warm_start(p, phase)

    def prepare(self, params, observation, phase) -> Any:  # pragma: no cover (abstract)
        raise NotImplementedError

    def past_windows(self, observation):
        """``(y_past: (N, n_y), u_past: (N, n_u))`` of ``observation``; ``ValueError`` (at
        trace time) for a window of another shape."""
        y_past, u_past = observation[0], observation[1]
        n = self.horizon
        for name, value, shape in (("y_past", y_past, (n, self.n_y)),
                                   ("u_past", u_past, (n, self.n_u))):
            if jnp.shape(value) != shape:
                raise ValueError(f"{name} must have shape {shape}; got {jnp.shape(value)}")
        return y_past, u_past

    def decide_on(self, params, observation, warm_p, key, radius=1.0, phase=0) -> Decision:
        """One decision on ``observation`` (pure, jit-able, vmap-able): the plan searched in
        the trust box of ``radius`` around ``warm_p: (n_knots, n_u)``, at ``phase`` (the
        aligned blocks'; 0 otherwise).

        Raises:
            ValueError: (at trace time) an observation of the wrong shape, or a phase
                outside ``[0, n_phases)``.
        """
        if isinstance(phase, (int, np.integer)):  # a traced phase is the loop's own
            self.planner.profile.check_phase(phase)
        if jnp.shape(warm_p) != (self.n_knots, self.n_u):
            raise ValueError(f"warm_p must have shape {(self.n_knots, self.n_u)}; got "
                             f"{jnp.shape(warm_p)}")
        args = self.prepare(params, observation, phase)
        dtype = jnp.result_type(*[a for a in observation if a is not None])
        result = self.planner.plan(self.objective, args, warm_p, key, radius, dtype)
        p = self.planner.knots(result.x)
        return Decision(p[0], p, result.f, result.n_evals, result.status,
                        self.row(result.x, args))
