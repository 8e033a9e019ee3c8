"""The data-driven NMPC decision (paper eq. 15): minimise the learned cost over knot values.

At decision sample ``k`` the controller sees the last ``N`` measurements ``y_past: (N, n_y)``
(``y[k-N+1 .. k]``) and the last ``N`` applied inputs ``u_past: (N, n_u)`` (``u[k-N .. k-1]``),
builds the regressor ``[phi(y_past), phi(u_past), phi(U(p))]`` exactly as the learning set does,
and minimises ``predict(params, regressor)`` over ``p: (n_knots, n_u)`` in the input box with
its :class:`~jaxmpc.optimisers.search.Search`. It applies ``U(p*)[0] = p*[0]``.

The profile features are linear in ``p`` (``phi(U(p)) = W A p``), so the search never builds a
length-``N`` profile; the past features are computed once per decision.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import as_box, non_negative_number, positive_int
from jaxmpc.consistency import trust_box
from jaxmpc.features import MomentFeatures
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile

Predict = Callable[[Any, jax.Array], jax.Array]


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """Static settings of the data-driven controller (they fix shapes and loop lengths).

    Attributes:
        features: the feature map (horizon ``N``, moments, smoothing, sub-windows); must be
            the learning set's.
        profile: the input parameterisation (knots and kind) over the same horizon; default
            :class:`~jaxmpc.parameterisation.InputProfile` of ``features.horizon`` (the ramp
            ``(0, N - 1)``).
        search: the solver and its budget (:class:`~jaxmpc.optimisers.search.Search`; the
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
    move_penalty: float = 0.0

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
        non_negative_number(self.move_penalty, "move_penalty")

    @property
    def horizon(self) -> int:
        return self.features.horizon


class Decision(NamedTuple):
    """One decision: ``u: (n_u,)`` to apply, ``p: (n_knots, n_u)``, predicted cost,
    number of surrogate evaluations, solver status (0 = ok), and the regressor
    ``features: (n_features,)`` of the chosen profile (for drift checks)."""

    u: jax.Array
    p: jax.Array
    predicted_cost: jax.Array
    n_evals: jax.Array
    status: jax.Array
    features: jax.Array


@dataclasses.dataclass(frozen=True, eq=False)
class Controller:
    """Features + surrogate + optimiser. Build with :func:`make_controller`."""

    settings: ControllerSettings
    predict: Predict
    u_lo: np.ndarray
    u_hi: np.ndarray
    n_y: int
    # (n_phases, S m, n_knots): knot values of one channel -> profile features, per phase
    knot_features: np.ndarray
    # (n_phases, n_knots, n_knots): knot values of the profile delayed by one sample, per phase
    shift: np.ndarray

    @property
    def n_u(self) -> int:
        return int(self.u_lo.shape[0])

    @property
    def n_knots(self) -> int:
        return self.settings.profile.n_knots

    @property
    def n_phases(self) -> int:
        """Phases of the decision (:attr:`~jaxmpc.parameterisation.InputProfile.n_phases`)."""
        return self.settings.profile.n_phases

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

    def initial_guess(self):
        """Box centre at every knot, ``(n_knots, n_u)``."""
        return jnp.asarray(self.settings.profile.initial_guess(self.u_lo, self.u_hi))

    def regressor_of(self, x, past_features, phase=0):
        """The regressor ``[past_features, phi(U(p))]`` of the flat decision ``x`` at
        ``phase`` (``()`` int; 0 unless the profile is aligned)."""
        p = x.reshape(self.n_knots, self.n_u)
        knot_features = jnp.asarray(self.knot_features, p.dtype)[phase]
        future_features = (knot_features @ p).T.reshape(-1)
        return jnp.concatenate([past_features, future_features])

    def objective(self, x, args):
        """Predicted cost of the flat decision ``x: (n_knots * n_u,)`` plus the move penalty;
        ``args = (params, past_features, warm_x, phase)``."""
        params, past_features, warm_x, phase = args
        predicted = self.predict(params, self.regressor_of(x, past_features, phase))
        if self.settings.move_penalty == 0.0:
            return predicted
        width = jnp.asarray(np.tile(self.u_hi - self.u_lo, self.n_knots), x.dtype)
        return predicted + self.settings.move_penalty * jnp.mean(((x - warm_x) / width) ** 2)

    def decide(self, params, y_past, u_past, warm_p, key, radius=1.0, phase=0) -> Decision:
        """Solve one decision (pure, jit-able, vmap-able).

        Args:
            params: surrogate parameters (pytree) for ``self.predict``.
            y_past: ``(N, n_y)``; u_past: ``(N, n_u)``; warm_p: ``(n_knots, n_u)``; key.
            radius: ``()`` trust radius in box widths around ``warm_p``
                (:func:`jaxmpc.consistency.trust_box`; 1: the whole input box).
            phase: ``()`` int in ``[0, n_phases)``, the aligned blocks' phase (0 otherwise).

        Raises:
            ValueError: (at trace time) an argument of the wrong shape, or a phase outside
                ``[0, n_phases)``.
        """
        n = self.settings.horizon
        for name, value, shape in (("y_past", y_past, (n, self.n_y)),
                                   ("u_past", u_past, (n, self.n_u)),
                                   ("warm_p", warm_p, (self.n_knots, self.n_u))):
            if jnp.shape(value) != shape:
                raise ValueError(f"{name} must have shape {shape}; got {jnp.shape(value)}")
        if isinstance(phase, (int, np.integer)):  # a traced phase is the loop's own
            self.settings.profile.check_phase(phase)
        features = self.settings.features
        past_features = jnp.concatenate([features(y_past), features(u_past)])
        lo, hi = (jnp.asarray(b, y_past.dtype)
                  for b in self.settings.profile.box(self.u_lo, self.u_hi))
        warm_x = warm_p.reshape(-1).astype(y_past.dtype)
        lo, hi = trust_box(lo, hi, warm_x, radius)
        args = (params, past_features, warm_x, phase)
        result = self.settings.search(self.objective, key, warm_x, args, lo, hi)
        p = result.x.reshape(self.n_knots, self.n_u)
        return Decision(p[0], p, result.f, result.n_evals, result.status,
                        self.regressor_of(result.x, past_features, phase))

    def decide_on(self, params, observation, warm_p, key, radius=1.0, phase=0) -> Decision:
        """:meth:`decide` on ``observation = (y_past, u_past)`` (the receding-horizon step's
        common form, see :func:`jaxmpc.receding_horizon.receding_horizon_step`)."""
        y_past, u_past = observation
        return self.decide(params, y_past, u_past, warm_p, key, radius, phase)

    def warm_start(self, p, phase=0):
        """The plan ``p: (n_knots, n_u)`` decided at ``phase``, one sample later: knot values
        ``(n_knots, n_u)`` at the next phase."""
        return jnp.asarray(self.shift, p.dtype)[phase] @ p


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
    knot_features = weights @ settings.profile.matrices()
    return Controller(settings, predict, lo, hi, int(n_y), knot_features,
                      settings.profile.shifts())
