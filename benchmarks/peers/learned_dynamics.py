"""The learned-dynamics peer: an ensemble NARX model of the plant, planned by MPPI.

This is the model-based reinforcement-learning route (PETS, Chua et al. 2018; MPPI, Williams
et al. 2017) that a control engineer with plant data and no model would reach for instead of
cost identification. Only ``y`` is measured, so the model is a NARX map

    y[k+1] - y[k] = f(y[k-p+1..k], u[k-q+1..k])

fitted to the same record with the project's own MLP ensemble (:func:`jaxmpc.fit_mlp`, one
ensemble per output channel, the members' mean as the prediction) on one-step differences.
A decision rolls the model out over the horizon under each candidate input profile (the
same :class:`~jaxmpc.parameterisation.InputProfile` as ours), scores the rollout with the
same cost, and searches with ``Search("mppi")`` inside the same box. One cost evaluation is
one rollout over the horizon, counted by the search as ours are.

:class:`LearnedDynamicsController` has the receding-horizon interface of
:class:`jaxmpc.controller.Controller` (``decide_on(params, (y_past, u_past), ...)``), so it
runs in the same batched closed loop (:func:`jaxmpc.closed_loop.batched_closed_loop`) from
the same scenarios: the same initial states, warm-up inputs and keys.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import positive_int
from jaxmpc.consistency import trust_box
from jaxmpc.controller import Decision
from jaxmpc.costs import Cost, check_cost
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp, mlp_predict


@dataclasses.dataclass(frozen=True)
class NarxSettings:
    """The NARX model: ``y_lags`` past outputs and ``u_lags`` inputs (the current one
    included) in the regressor, and the ensemble's training settings."""

    y_lags: int = 4
    u_lags: int = 4
    mlp: MLPTrainSettings = MLPTrainSettings(widths=(64, 64), max_epochs=100, patience=15,
                                             n_members=4, spread_weight=0.0)

    def __post_init__(self):
        positive_int(self.y_lags, "y_lags")
        positive_int(self.u_lags, "u_lags")
        if not isinstance(self.mlp, MLPTrainSettings):
            raise ValueError(f"mlp must be MLPTrainSettings; got {self.mlp!r}")


def narx_learning_set(y, u, y_lags: int, u_lags: int):
    """Regressors and one-step output differences of a record ``y: (T, n_y)``, ``u: (T, n_u)``.

    Returns ``features: (T - L, y_lags n_y + u_lags n_u)`` (rows ``[y[k-p+1..k], u[k-q+1..k]]``,
    ``L = max(p, q)``) and ``labels: (T - L, n_y)`` (``y[k+1] - y[k]``).
    """
    y, u = np.asarray(y, float), np.asarray(u, float)
    if y.ndim != 2 or u.ndim != 2 or y.shape[0] != u.shape[0]:
        raise ValueError(f"y and u must be (T, n_y) and (T, n_u) of one length; got "
                         f"{y.shape} and {u.shape}")
    lags = max(y_lags, u_lags)
    if y.shape[0] <= lags + 1:
        raise ValueError(f"the record must be longer than {lags + 1} samples; got {y.shape[0]}")
    ks = np.arange(lags - 1, y.shape[0] - 1)  # the current sample k of each row
    y_rows = np.concatenate([y[ks - j] for j in range(y_lags - 1, -1, -1)], axis=1)
    u_rows = np.concatenate([u[ks - j] for j in range(u_lags - 1, -1, -1)], axis=1)
    return np.concatenate([y_rows, u_rows], axis=1), y[ks + 1] - y[ks]


def fit_narx(y, u, settings: NarxSettings = NarxSettings(), progress: bool = False) -> tuple:
    """One MLP ensemble per output channel on :func:`narx_learning_set` of the record: a tuple
    of :class:`~jaxmpc.surrogates.mlp.MLPParams`, the controller's ``params``."""
    features, labels = narx_learning_set(y, u, settings.y_lags, settings.u_lags)
    return tuple(fit_mlp(features, labels[:, i], settings.mlp, progress=progress).params
                 for i in range(labels.shape[1]))


def narx_rollout(params: tuple, y_hist, u_hist, u_future):
    """The model's outputs ``y[k+1..k+N]: (N, n_y)`` under ``u_future: (N, n_u)`` (``u[k..]``)
    from ``y_hist: (p, n_y)`` (``y[k-p+1..k]``) and ``u_hist: (q - 1, n_u)``
    (``u[k-q+1..k-1]``)."""
    def step(carry, u_k):
        y_hist, u_hist = carry
        regressor = jnp.concatenate([y_hist.reshape(-1), u_hist.reshape(-1), u_k])
        y_next = y_hist[-1] + jnp.stack([mlp_predict(p, regressor) for p in params])
        u_hist = jnp.concatenate([u_hist, u_k[None]])[1:]
        return (jnp.concatenate([y_hist[1:], y_next[None]]), u_hist), y_next

    _, y_future = jax.lax.scan(step, (y_hist, u_hist), u_future)
    return y_future


@dataclasses.dataclass(frozen=True, eq=False)
class LearnedDynamicsController:
    """Receding-horizon economic control on a learned NARX model (module docstring).

    Build with :func:`make_learned_dynamics_controller`."""

    narx: NarxSettings
    profile_settings: InputProfile
    search: Search
    cost: Cost
    u_lo: np.ndarray
    u_hi: np.ndarray
    n_y: int
    profile: np.ndarray  # (n_phases, N, n_knots)
    shift: np.ndarray  # (n_phases, n_knots, n_knots)

    @property
    def settings(self):  # the receding-horizon step reads settings.horizon
        return self.profile_settings

    @property
    def n_u(self) -> int:
        return int(self.u_lo.shape[0])

    @property
    def n_knots(self) -> int:
        return self.profile_settings.n_knots

    @property
    def n_phases(self) -> int:
        return self.profile_settings.n_phases

    @property
    def n_features(self) -> int:
        """The width of the model's state (its regressor without the current input)."""
        return self.narx.y_lags * self.n_y + (self.narx.u_lags - 1) * self.n_u

    def check_params(self, params) -> None:
        if not isinstance(params, tuple) or len(params) != self.n_y:
            raise ValueError(f"params must be a tuple of {self.n_y} fitted ensembles "
                             f"(fit_narx); got {type(params).__name__}")
        width = self.n_features + self.n_u
        for p in params:
            if p.n_features != width:
                raise ValueError(f"the NARX ensembles expect {p.n_features} regressors; the "
                                 f"controller's lags give {width}")

    def initial_guess(self):
        return jnp.asarray(self.profile_settings.initial_guess(self.u_lo, self.u_hi))

    def horizon_cost(self, x_flat, args):
        """The cost of the model's rollout under the flat plan ``x_flat``;
        ``args = (params, y_hist, u_hist, phase)``."""
        params, y_hist, u_hist, phase = args
        p = x_flat.reshape(self.n_knots, self.n_u)
        u = jnp.asarray(self.profile, p.dtype)[phase] @ p
        return self.cost(narx_rollout(params, y_hist, u_hist, u), u)

    def decide_on(self, params, observation, warm_p, key, radius=1.0, phase=0) -> Decision:
        """One decision from ``observation = (y_past: (N, n_y), u_past: (N, n_u))``."""
        y_past, u_past = observation
        y_hist = y_past[-self.narx.y_lags:]
        u_hist = u_past[u_past.shape[0] - (self.narx.u_lags - 1):]
        lo, hi = (jnp.asarray(b, y_past.dtype)
                  for b in self.profile_settings.box(self.u_lo, self.u_hi))
        warm_x = warm_p.reshape(-1).astype(y_past.dtype)
        lo, hi = trust_box(lo, hi, warm_x, radius)
        result = self.search(self.horizon_cost, key, warm_x, (params, y_hist, u_hist, phase),
                             lo, hi)
        p = result.x.reshape(self.n_knots, self.n_u)
        state = jnp.concatenate([y_hist.reshape(-1), u_hist.reshape(-1)])
        return Decision(p[0], p, result.f, result.n_evals, result.status, state)

    def warm_start(self, p, phase=0):
        return jnp.asarray(self.shift, p.dtype)[phase] @ p


def make_learned_dynamics_controller(narx: NarxSettings, profile: InputProfile, search: Search,
                                     cost: Cost, u_lo, u_hi, n_y: int
                                     ) -> LearnedDynamicsController:
    """A learned-dynamics controller; the NARX lags must fit in the horizon's past window."""
    if max(narx.y_lags, narx.u_lags - 1) > profile.horizon:
        raise ValueError(f"the NARX lags ({narx.y_lags}, {narx.u_lags}) must fit in the "
                         f"horizon's past window of {profile.horizon} samples")
    check_cost(cost, profile.horizon, n_y, len(np.atleast_1d(u_lo)))
    return LearnedDynamicsController(narx, profile, search, cost,
                                     np.atleast_1d(np.asarray(u_lo, float)),
                                     np.atleast_1d(np.asarray(u_hi, float)), int(n_y),
                                     profile.matrices(), profile.shifts())
