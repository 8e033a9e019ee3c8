"""The data-driven NMPC decision (paper eq. 15): minimise the learned cost over knot values.

At decision sample ``k`` the controller sees the last ``N`` measurements ``y_past: (N, n_y)``
(``y[k-N+1 .. k]``) and the last ``N`` applied inputs ``u_past: (N, n_u)`` (``u[k-N .. k-1]``),
builds the regressor ``[phi(y_past), phi(u_past), phi(U(p))]`` exactly as the learning set does,
and minimises ``predict(params, regressor)`` over ``p: (n_knots, n_u)`` in the input box with
its [`Search`][jaxmpc.optimisers.search.Search]. It applies ``U(p*)[0] = p*[0]``.

The profile features are linear in ``p`` (``phi(U(p)) = W A p``), so the search never builds a
length-``N`` profile; the past features are computed once per decision.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import NON_NEGATIVE, as_box, check_settings, positive_int, setting
from jaxmpc.features import MomentFeatures
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.planner import Decision, PlannedController, ProfilePlanner, make_planner
from jaxmpc.protocol import Observation

Predict = Callable[[Any, "jax.Array"], "jax.Array"]  # (strings: no JAX at import)


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """Static settings of the data-driven controller (they fix shapes and loop lengths).

    Attributes:
        features: the feature map (horizon ``N``, moments, smoothing, sub-windows); must be
            the learning set's.
        profile: the input parameterisation (knots and kind) over the same horizon; default
            [`InputProfile`][jaxmpc.parameterisation.InputProfile] of ``features.horizon`` (the ramp
            ``(0, N - 1)``).
        search: the solver and its budget ([`Search`][jaxmpc.optimisers.search.Search]; the
            first start is the warm start).
        move_penalty: weight of ``mean(((p - p_warm) / box width)^2)`` added to the predicted
            cost (move suppression). Moment features see only a few combinations of the knot
            values, so with more knots than independent features a whole line of profiles
            shares one predicted cost; the penalty picks the one closest to the previous plan
            instead of an arbitrary one, which stops the applied input from chattering.

    Raises:
        ValueError: a profile over another horizon than the features', or a bad penalty.
    """

    features: MomentFeatures = MomentFeatures()
    profile: InputProfile | None = None
    search: Search = Search()
    move_penalty: float = setting(0.0, NON_NEGATIVE)

    def __post_init__(self):
        for name, cls in (("features", MomentFeatures), ("search", Search)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be a {cls.__name__}; got {getattr(self, name)!r}")
        if self.profile is None:
            object.__setattr__(self, "profile", InputProfile(self.features.horizon))
        if not isinstance(self.profile, InputProfile):
            raise ValueError(f"profile must be an InputProfile; got {self.profile!r}")
        if self.profile.horizon != self.features.horizon:
            raise ValueError(f"profile.horizon ({self.profile.horizon}) must equal the "
                             f"features' horizon ({self.features.horizon})")
        check_settings(self)

    @property
    def horizon(self) -> int:
        return self.features.horizon


@dataclasses.dataclass(frozen=True, eq=False)
class Controller(PlannedController):
    """Cost identification: features + surrogate over a [`ProfilePlanner`][jaxmpc.planner.ProfilePlanner].
    Build with [`make_controller`][jaxmpc.controller.make_controller].

    Its observation is ``(y_past: (N, n_y), u_past: (N, n_u))`` (a
    [`Observation`][jaxmpc.protocol.Observation]; the state is not read), its ``params`` the
    surrogate's, its objective the predicted cost of the regressor
    ``[phi(y_past), phi(u_past), phi(U(p))]`` and its decision's row that regressor."""

    settings: ControllerSettings
    predict: Predict
    planner: ProfilePlanner
    n_y: int
    # (n_phases, S m, n_knots): knot values of one channel -> profile features, per phase
    knot_features: np.ndarray

    @property
    def n_features(self) -> int:
        """Width of the regressor the surrogate is fed, ``S m (n_y + 2 n_u)``."""
        return self.settings.features.width(self.n_y, self.n_u)

    def check_params(self, params) -> None:
        """Raise ``ValueError`` if surrogate ``params`` expect another regressor width
        (checked at the Python edge: inside jit a wrong width would index garbage)."""
        width = getattr(params, "n_features", None)
        if width is not None and width != self.n_features:
            raise ValueError(
                f"surrogate expects {width} features but the controller builds regressors of "
                f"{self.n_features} (features={self.settings.features}, n_y={self.n_y}, "
                f"n_u={self.n_u})"
            )

    def regressor_of(self, x, past_features, phase=0):
        """The regressor ``[past_features, phi(U(p))]`` of the flat decision ``x`` at
        ``phase`` (``()`` int; 0 unless the profile is aligned)."""
        p = self.planner.knots(x)
        knot_features = jnp.asarray(self.knot_features, p.dtype)[phase]
        future_features = (knot_features @ p).T.reshape(-1)
        return jnp.concatenate([past_features, future_features])

    def prepare(self, params, observation, phase):
        """``(params, past_features, phase)`` of ``observation = (y_past, u_past, ...)``: the
        past features are computed once per decision."""
        y_past, u_past = self.past_windows(observation)
        features = self.settings.features
        return params, jnp.concatenate([features(y_past), features(u_past)]), phase

    def objective(self, x, args):
        """Predicted cost of the flat decision ``x: (n_knots * n_u,)``;
        ``args = (params, past_features, phase)`` (the planner adds the move penalty)."""
        params, past_features, phase = args
        return self.predict(params, self.regressor_of(x, past_features, phase))

    def row(self, x, args):
        """The regressor of the decision ``x`` (a row of the learning set)."""
        return self.regressor_of(x, args[1], args[2])

    def decide(self, params, y_past, u_past, warm_p, key, radius=1.0, phase=0) -> Decision:
        """`decide_on` on ``(y_past: (N, n_y), u_past: (N, n_u))`` (pure, jit-able,
        vmap-able): the plan in the trust box of ``radius`` box widths around
        ``warm_p: (n_knots, n_u)`` at ``phase`` (``()`` int in ``[0, n_phases)``).

        Raises:
            ValueError: (at trace time) an argument of the wrong shape, or a phase outside
                ``[0, n_phases)``.
        """
        return self.decide_on(params, Observation(y_past, u_past), warm_p, key, radius, phase)


def make_controller(
    settings: ControllerSettings, predict: Predict, u_lo, u_hi, n_y: int
) -> Controller:
    """A controller for a surrogate ``predict(params, features)`` and an input box
    ``u_lo, u_hi: (n_u,)``; ``n_y`` outputs.

    Raises:
        ValueError: bad settings, box or ``n_y`` (named).
    """
    if not isinstance(settings, ControllerSettings):
        raise ValueError(f"settings must be ControllerSettings; got {settings!r}")
    if not callable(predict):
        raise ValueError(f"predict must be callable predict(params, features); got {predict!r}")
    lo, hi = as_box(u_lo, u_hi)
    positive_int(n_y, "n_y")
    with jax.ensure_compile_time_eval():
        weights = np.asarray(settings.features.matrix())
    planner = make_planner(settings.profile, settings.search, lo, hi, settings.move_penalty)
    return Controller(settings, predict, planner, int(n_y),
                      weights @ settings.profile.matrices())
