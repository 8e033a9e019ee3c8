"""The closed-loop consistency guard: trust the learned cost only as far as it has kept its word.

A searched learned cost is optimistic where it errs (the winner's curse: the search finds the
profiles the surrogate under-predicts). The plant tells, ``N`` samples after each decision,
what that decision's horizon actually cost: at sample ``k`` the buffers hold
``y[k-N+1 .. k]`` and ``u[k-N .. k-1]``, the future of the decision made at ``k - N``. The
guard keeps the predicted costs of the last ``N`` decisions, averages the gap
``realised - predicted`` (positive: worse than predicted) exponentially, and while that average
exceeds a threshold it shrinks the *trust radius*: the next searches run inside the box
``warm +/- radius x (box width)`` around the last plan (shifted by one sample), clipped to the
input box. While the gap stays under the threshold the radius grows back to the whole box.
Every radius is recorded per step (``ClosedLoopResult.trust_radius``).

The numbers are traced ([`Consistency`][jaxmpc.consistency.Consistency]), the state is carried by the receding-horizon
step ([`TrustState`][jaxmpc.consistency.TrustState]), and the trust box is applied by every controller's decision
([`trust_box`][jaxmpc.consistency.trust_box]), so the guard works for any surrogate and any search. With the threshold
at ``inf`` (the default) the radius stays 1 and the decisions are bit-for-bit those without
the guard.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import INFINITE_OK, check_settings, described, interval, setting


class Consistency(NamedTuple):
    """Traced numbers of the consistency guard (changing them does not recompile).

    ``threshold: ()`` on the averaged gap ``realised - predicted`` in cost units (``inf``:
    off), ``shrink: ()`` factor on the radius per sample over the threshold (its inverse per
    sample under it), ``min_radius: ()`` in box widths, ``smoothing: ()`` weight of the newest
    gap in the exponential average.
    """

    threshold: jax.Array = np.inf
    shrink: jax.Array = 0.5
    min_radius: jax.Array = 0.05
    smoothing: jax.Array = 0.1


class TrustState(NamedTuple):
    """What the guard carries from one sample to the next."""

    predicted: jax.Array  # (N,) predicted costs of the last N decisions, oldest first (NaN: none)
    gap: jax.Array  # () exponential average of realised - predicted
    radius: jax.Array  # () trust radius in box widths (1: the whole box)


def _threshold(value, name, _):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
            or np.isnan(value):
        raise ValueError(f"{name} must be a number or inf; got {value!r}")


@dataclasses.dataclass(frozen=True)
class ConsistencySettings:
    """The consistency guard of an experiment (``[guard]``'s ``consistency_*`` keys).

    Attributes:
        consistency_threshold: shrink the search while the averaged gap between realised and
            predicted horizon cost exceeds this (cost units; ``inf``: off).
        consistency_shrink: radius factor per sample over the threshold.
        consistency_min_radius: smallest radius, in box widths.
        consistency_smoothing: weight of the newest gap in the average.
    """

    consistency_threshold: float = setting(float("inf"), described("a number or inf", _threshold),
                                           INFINITE_OK)
    consistency_shrink: float = setting(0.5, interval(0, 1, "()"))
    consistency_min_radius: float = setting(0.05, interval(0, 1, "(]"))
    consistency_smoothing: float = setting(0.1, interval(0, 1, "(]"))

    def __post_init__(self):
        check_settings(self)

    def consistency(self) -> Consistency:
        """The traced numbers."""
        return Consistency(jnp.asarray(float(self.consistency_threshold)),
                           jnp.asarray(float(self.consistency_shrink)),
                           jnp.asarray(float(self.consistency_min_radius)),
                           jnp.asarray(float(self.consistency_smoothing)))


def initial_trust(horizon: int, dtype=np.float64) -> TrustState:
    """No decision yet, no gap, the whole box."""
    return TrustState(jnp.full((horizon,), jnp.nan, dtype), jnp.zeros((), dtype),
                      jnp.ones((), dtype))


def update_trust(consistency: Consistency, state: TrustState, realised) -> TrustState:
    """Score the oldest remembered decision against ``realised: ()``, the cost its horizon
    actually incurred (NaN: unknown, nothing changes), and move the radius."""
    gap = realised - state.predicted[0]
    known = jnp.isfinite(gap)
    average = jnp.where(known, (1 - consistency.smoothing) * state.gap
                        + consistency.smoothing * gap, state.gap)
    over = known & (average > consistency.threshold)
    radius = jnp.where(over, jnp.maximum(state.radius * consistency.shrink,
                                         consistency.min_radius),
                       jnp.where(known, jnp.minimum(state.radius / consistency.shrink, 1.0),
                                 state.radius))
    return TrustState(state.predicted, average.astype(state.gap.dtype),
                      radius.astype(state.radius.dtype))


def remember(state: TrustState, predicted_cost) -> TrustState:
    """Push the newest decision's predicted cost (NaN when the guard overrode it)."""
    ring = jnp.concatenate([state.predicted[1:],
                            jnp.asarray(predicted_cost, state.predicted.dtype)[None]])
    return state._replace(predicted=ring)


def trust_box(lo, hi, warm_x, radius):
    """The search box ``[lo, hi] ∩ [warm_x - r w, warm_x + r w]`` (``w = hi - lo``); exactly
    ``(lo, hi)`` when ``radius >= 1``."""
    reach = radius * (hi - lo)
    whole = radius >= 1.0
    return (jnp.where(whole, lo, jnp.maximum(lo, warm_x - reach)),
            jnp.where(whole, hi, jnp.minimum(hi, warm_x + reach)))
