"""The data-driven NMPC decision (paper eq. 15): minimise the learned cost over knot values.

At decision sample ``k`` the controller sees the last ``N`` measurements ``y_past: (N, n_y)``
(``y[k-N+1 .. k]``) and the last ``N`` applied inputs ``u_past: (N, n_u)`` (``u[k-N .. k-1]``),
builds the regressor ``[phi(y_past), phi(u_past), phi(U(p))]`` exactly as the learning set does,
and minimises ``predict(params, regressor)`` over ``p: (n_knots, n_u)`` in the input box with
multi-start Torczon. It applies ``U(p*)[0] = p*[0]``.

The profile features are linear in ``p`` (``phi(U(p)) = W A p``), so the search never builds a
length-``N`` profile; the past features are computed once per decision.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import as_box, positive_int
from jaxmpc.features import check_moment_settings, moment_features, moment_matrix, n_features
from jaxmpc.optimisers.gradient import multistart_gradient, refine
from jaxmpc.optimisers.torczon import multistart_torczon
from jaxmpc.parameterisation import check_knots, check_profile_kind, interpolation_matrix

Predict = Callable[[Any, jax.Array], jax.Array]

SOLVERS = ("torczon", "gradient", "torczon+gradient")


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """Static settings (they fix shapes and loop lengths).

    Attributes:
        horizon: ``N``.
        knots: knot indices of the piecewise-linear profile, e.g. ``(0, 10)``.
        n_moments: ``m``; smoothing: moving-average width; n_subwindows: ``S``, sub-windows
            the moments are taken on (all three must match the learning set).
        profile: ``"linear"`` (the paper's piecewise-linear interpolation between knots) or
            ``"constant"`` (each knot value held until the next knot: free values over a
            coarse grid, which can express a pulse at the top of the box).
        n_starts, n_iterations: Torczon budget (first start = warm start).
        initial_step: initial simplex edge as a fraction of the box width.
        move_penalty: weight of ``mean(((p - p_warm) / box width)^2)`` added to the predicted
            cost (move suppression). Moment features see only a few combinations of the knot
            values, so with more knots than independent features a whole line of profiles
            shares one predicted cost; the penalty picks the one closest to the previous plan
            instead of an arbitrary one, which stops the applied input from chattering.
        solver: ``"torczon"`` (derivative-free, any surrogate), ``"gradient"`` (multi-start
            projected Adam; needs a differentiable surrogate) or ``"torczon+gradient"``
            (Torczon, then gradient refinement of its best point, kept only if better).
        gradient_steps, gradient_learning_rate: the gradient phase (box-normalised units).
    """

    horizon: int = 100
    knots: tuple[int, ...] = (0, 10)
    n_moments: int = 3
    smoothing: int = 1
    n_subwindows: int = 1
    profile: str = "linear"
    n_starts: int = 1
    n_iterations: int = 30
    initial_step: float = 0.25
    move_penalty: float = 0.0
    solver: str = "torczon"
    gradient_steps: int = 30
    gradient_learning_rate: float = 0.02

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}; got {self.solver!r}")
        positive_int(self.gradient_steps, "gradient_steps", minimum=0)
        if not self.gradient_learning_rate > 0:
            raise ValueError(f"gradient_learning_rate must be > 0; "
                             f"got {self.gradient_learning_rate!r}")
        positive_int(self.horizon, "horizon (N)")
        object.__setattr__(self, "knots", check_knots(self.knots, self.horizon))
        check_moment_settings(self.horizon, self.n_moments, self.smoothing, self.n_subwindows)
        check_profile_kind(self.profile)
        positive_int(self.n_starts, "n_starts")
        positive_int(self.n_iterations, "n_iterations", minimum=0)
        if not 0.0 < self.initial_step <= 1.0:
            raise ValueError(f"initial_step must be in (0, 1]; got {self.initial_step!r}")
        if not (self.move_penalty >= 0.0 and np.isfinite(self.move_penalty)):
            raise ValueError(f"move_penalty must be finite and >= 0; got {self.move_penalty!r}")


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
    knot_features: np.ndarray  # (S m, n_knots): knot values of one channel -> profile features
    shift: np.ndarray  # (n_knots, n_knots): knot values of the profile delayed by one sample

    @property
    def n_u(self) -> int:
        return int(self.u_lo.shape[0])

    @property
    def n_knots(self) -> int:
        return len(self.settings.knots)

    @property
    def n_features(self) -> int:
        """Width of the regressor the surrogate is fed, ``S m (n_y + 2 n_u)``."""
        s = self.settings
        return n_features(self.n_y, self.n_u, s.n_moments, s.n_subwindows)

    def check_params(self, params) -> None:
        """Raise ``ValueError`` if surrogate ``params`` expect another regressor width
        (checked at the Python edge: inside jit a wrong width would index garbage)."""
        width = getattr(params, "n_features", None)
        if width is not None and width != self.n_features:
            raise ValueError(
                f"surrogate expects {width} features but the controller builds regressors of "
                f"{self.n_features} (n_moments={self.settings.n_moments}, n_subwindows="
                f"{self.settings.n_subwindows}, n_y={self.n_y}, n_u={self.n_u})"
            )

    def initial_guess(self):
        """Box centre at every knot, ``(n_knots, n_u)``."""
        centre = 0.5 * (self.u_lo + self.u_hi)
        return jnp.asarray(np.tile(centre, (self.n_knots, 1)))

    def regressor_of(self, x, past_features):
        """The regressor ``[past_features, phi(U(p))]`` of the flat decision ``x``."""
        p = x.reshape(self.n_knots, self.n_u)
        future_features = (jnp.asarray(self.knot_features, p.dtype) @ p).T.reshape(-1)
        return jnp.concatenate([past_features, future_features])

    def objective(self, x, args):
        """Predicted cost of the flat decision ``x: (n_knots * n_u,)`` plus the move penalty;
        ``args = (params, past_features, warm_x)``."""
        params, past_features, warm_x = args
        predicted = self.predict(params, self.regressor_of(x, past_features))
        if self.settings.move_penalty == 0.0:
            return predicted
        width = jnp.asarray(np.tile(self.u_hi - self.u_lo, self.n_knots), x.dtype)
        return predicted + self.settings.move_penalty * jnp.mean(((x - warm_x) / width) ** 2)

    def decide(self, params, y_past, u_past, warm_p, key) -> Decision:
        """Solve one decision (pure, jit-able, vmap-able).

        Args:
            params: surrogate parameters (pytree) for ``self.predict``.
            y_past: ``(N, n_y)``; u_past: ``(N, n_u)``; warm_p: ``(n_knots, n_u)``; key.
        """
        s = self.settings
        past_features = jnp.concatenate(
            [
                moment_features(y_past, s.n_moments, s.smoothing, s.n_subwindows),
                moment_features(u_past, s.n_moments, s.smoothing, s.n_subwindows),
            ]
        )
        lo = jnp.asarray(np.tile(self.u_lo, self.n_knots), y_past.dtype)
        hi = jnp.asarray(np.tile(self.u_hi, self.n_knots), y_past.dtype)
        warm_x = warm_p.reshape(-1).astype(y_past.dtype)
        args = (params, past_features, warm_x)
        if s.solver == "gradient":
            result = multistart_gradient(self.objective, key, warm_x, args, lo, hi, s.n_starts,
                                         s.gradient_steps, s.gradient_learning_rate)
        else:
            result = multistart_torczon(self.objective, key, warm_x, args, lo, hi, s.n_starts,
                                        s.n_iterations, s.initial_step * (hi - lo))
            if s.solver == "torczon+gradient":
                result = refine(self.objective, result, args, lo, hi, s.gradient_steps,
                                s.gradient_learning_rate)
        p = result.x.reshape(self.n_knots, self.n_u)
        return Decision(p[0], p, result.f, result.n_evals, result.status,
                        self.regressor_of(result.x, past_features))

    def warm_start(self, p):
        """The previous solution shifted by one sample, ``(n_knots, n_u)``."""
        return jnp.asarray(self.shift, p.dtype) @ p


def make_controller(
    settings: ControllerSettings, predict: Predict, u_lo, u_hi, n_y: int
) -> Controller:
    """A controller for a surrogate ``predict(params, features)`` and an input box."""
    lo, hi = as_box(u_lo, u_hi)
    positive_int(n_y, "n_y")
    s = settings
    with jax.ensure_compile_time_eval():
        weights = np.asarray(moment_matrix(s.horizon, s.n_moments, s.smoothing, s.n_subwindows))
    knot_features = weights @ interpolation_matrix(s.knots, s.horizon, kind=s.profile)
    shift = interpolation_matrix(s.knots, s.horizon, offset=1, kind=s.profile)[list(s.knots)]
    return Controller(settings, predict, lo, hi, int(n_y), knot_features, shift)
