"""The trust guard: when to distrust a decision, and what to apply instead.

The drift score of a decision is ``max_i d_i`` with
``d_i = max(0, lo_i - f_i, f_i - hi_i) / (hi_i - lo_i)``: how far its regressor ``f`` lies
outside the training features' range ``[lo, hi]``, in units of that range. A decision is
overridden by the fallback when its drift score exceeds the threshold, its predicted cost or
input is not finite, or its solver reports a failure.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import INFINITE_OK, described, setting
from jaxmpc.consistency import Consistency, ConsistencySettings


class Guard(NamedTuple):
    """Traced numbers of the guard (changing them does not recompile).

    ``feature_lo, feature_hi: (n_features,)`` the training range, ``threshold: ()``,
    ``fallback: (n_u,)``; NaN entries of the fallback mean "the last input that was not
    overridden". ``consistency``: the closed-loop consistency guard's numbers
    ([`Consistency`][jaxmpc.consistency.Consistency]; off by default).
    """

    feature_lo: jax.Array
    feature_hi: jax.Array
    threshold: jax.Array
    fallback: jax.Array
    consistency: Consistency = Consistency()

    @staticmethod
    def disabled(n_features: int, n_u: int) -> "Guard":
        """No drift limit; non-finite or failed decisions still fall back to the last input."""
        return Guard(jnp.full(n_features, -jnp.inf), jnp.full(n_features, jnp.inf),
                     jnp.asarray(jnp.inf), jnp.full(n_u, jnp.nan))

    @staticmethod
    def from_features(features, threshold: float, fallback=None, n_u: int = 1,
                      consistency: Consistency = Consistency()) -> "Guard":
        """The training features' range ``features: (n_rows, n_features)``; raises
        ``ValueError`` for a negative or NaN threshold or a fallback of the wrong shape."""
        if not threshold >= 0:
            raise ValueError(f"drift threshold must be >= 0; got {threshold!r}")
        features = np.asarray(features)
        if features.ndim != 2 or features.shape[0] == 0:
            raise ValueError(f"features must be (n_rows >= 1, n_features); got {features.shape}")
        fb = np.full(n_u, np.nan) if fallback is None else np.atleast_1d(
            np.asarray(fallback, float))
        if fb.shape != (n_u,):
            raise ValueError(f"fallback must have shape ({n_u},); got {fb.shape}")
        return Guard(jnp.asarray(features.min(0)), jnp.asarray(features.max(0)),
                     jnp.asarray(float(threshold)), jnp.asarray(fb), consistency)


def _above_zero_or_off(value, name, _) -> None:
    if not value > 0:  # inf: off
        raise ValueError(f"{name} must be > 0; got {value!r}")


@dataclasses.dataclass(frozen=True)
class GuardSettings(ConsistencySettings):
    """The guard of an experiment (``[guard]``): a fallback input where the controller is
    outside its data, and the consistency guard's ``consistency_*`` settings
    ([`ConsistencySettings`][jaxmpc.consistency.ConsistencySettings]).

    Attributes:
        consistency_threshold: shrink the search while the averaged gap between realised and
            predicted horizon cost exceeds this (cost units; ``inf``: off).
        consistency_shrink: radius factor per sample over the threshold.
        consistency_min_radius: smallest trust radius, in box widths.
        consistency_smoothing: weight of the newest gap in the average.
        drift_threshold: how far outside the training data (in units of each feature's
            training range) a decision may be before the fallback is applied (``inf``: only
            non-finite or failed decisions are overridden).
        fallback: the input applied instead, ``(n_u,)`` inside the box; empty: the last
            trusted input.
    """

    drift_threshold: float = setting(float("inf"), described("> 0", _above_zero_or_off),
                                     metadata=INFINITE_OK)
    fallback: tuple[float, ...] = ()

    def __post_init__(self):
        super().__post_init__()  # every constrained field, the base's and these
        if not all(np.isfinite(v) for v in self.fallback):
            raise ValueError(f"fallback must be finite; got {self.fallback!r}")

    def check(self, n_u: int, u_lo=None, u_hi=None) -> None:
        """Raise ``ValueError`` unless the fallback is empty, or has ``n_u`` entries inside
        the input box ``[u_lo, u_hi]`` when one is given (it is applied to the plant)."""
        if self.fallback and len(self.fallback) != n_u:
            raise ValueError(f"fallback must have {n_u} value(s) (one per input) or none; "
                             f"got {list(self.fallback)!r}")
        if self.fallback and u_lo is not None:
            value = np.asarray(self.fallback, float)
            if np.any(value < np.asarray(u_lo)) or np.any(value > np.asarray(u_hi)):
                raise ValueError(f"fallback {list(self.fallback)!r} lies outside the input box "
                                 f"[{np.asarray(u_lo).tolist()}, {np.asarray(u_hi).tolist()}]")

    def build(self, training_features, n_u: int, n_features: int | None = None) -> Guard:
        """The [`Guard`][jaxmpc.guard.Guard] over the range of ``training_features: (n_rows, n_features)``;
        ``None`` (a method that learns nothing): no drift range over ``n_features``."""
        self.check(n_u)
        fallback = np.asarray(self.fallback) if self.fallback else None
        if training_features is None:
            unbounded = np.stack([np.full(n_features, -np.inf), np.full(n_features, np.inf)])
            return Guard.from_features(unbounded, self.drift_threshold, fallback, n_u,
                                       self.consistency())
        return Guard.from_features(training_features, self.drift_threshold, fallback, n_u,
                                   self.consistency())


def drift_score(guard: Guard, features):
    """Per-feature drift ``(n_features,)`` of a regressor, see the module docstring."""
    width = guard.feature_hi - guard.feature_lo
    width = jnp.where(jnp.isfinite(width) & (width > 0), width, 1.0)
    outside = jnp.maximum(0.0, jnp.maximum(guard.feature_lo - features,
                                           features - guard.feature_hi))
    return outside / width


class GuardedInput(NamedTuple):
    """The input to apply after the guard has looked at a decision."""

    u: jax.Array  # (n_u,) the decision's input, or the fallback
    last_good_u: jax.Array  # (n_u,) the last input that was not overridden
    drift: jax.Array  # () drift score of the decision
    feature_drift: jax.Array  # (n_features,)
    distrusted: jax.Array  # () bool: the fallback was applied


def guard_decision(guard: Guard, decision, last_good_u) -> GuardedInput:
    """Apply ``guard`` to a `Decision` (pure, jit-able)."""
    feature_drift = drift_score(guard, decision.features)
    drift = jnp.max(feature_drift)
    distrusted = ((drift > guard.threshold) | ~jnp.isfinite(decision.predicted_cost)
                  | (decision.status != 0) | ~jnp.all(jnp.isfinite(decision.u)))
    fallback = jnp.where(jnp.isnan(guard.fallback), last_good_u, guard.fallback)
    u = jnp.where(distrusted, fallback.astype(decision.u.dtype), decision.u)
    return GuardedInput(u, jnp.where(distrusted, last_good_u, decision.u), drift,
                        feature_drift, distrusted)
