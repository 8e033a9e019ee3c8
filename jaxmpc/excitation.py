"""Random piecewise-constant excitation (the paper's open-loop learning input)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import as_box, positive_int


def random_piecewise_constant(
    key,
    n_samples: int,
    u_lo,
    u_hi,
    min_duration: int = 1,
    max_duration: int = 100,
    bound_probability: float = 0.0,
):
    """A random piecewise-constant input covering the whole box.

    Segment durations are uniform integers in ``[min_duration, max_duration]`` samples (the paper
    uses ``[tau, 100 tau]``); each segment's value is uniform in ``[u_lo, u_hi]`` per channel.
    With ``bound_probability = q > 0`` a segment instead sits at a bound of the box (lower or
    upper, equally likely, per channel) with probability ``q``: a pulse-rich input, so the data
    shows the bang-bang profiles that periodic economic operation uses, which uniform values
    almost never produce. ``q = 0`` draws exactly the paper's signal.

    Args:
        key: ``jax.random`` key.
        n_samples: length ``T`` of the returned signal (static); the number of segments follows,
            about ``2 T / (min_duration + max_duration)``.
        u_lo, u_hi: input box, shape ``(n_u,)``.

    Returns:
        ``u: (T, n_u)``.
    """
    n_samples = positive_int(n_samples, "n_samples")
    min_duration = positive_int(min_duration, "min_duration")
    max_duration = positive_int(max_duration, "max_duration")
    if max_duration < min_duration:
        raise ValueError(
            f"max_duration must be >= min_duration; got {max_duration!r} < {min_duration!r}"
        )
    if not 0.0 <= bound_probability <= 1.0:
        raise ValueError(f"bound_probability must be in [0, 1]; got {bound_probability!r}")
    lo, hi = as_box(u_lo, u_hi)
    return _piecewise_constant(key, n_samples, jnp.asarray(lo), jnp.asarray(hi), min_duration,
                               max_duration, bound_probability)


def _piecewise_constant(key, n_samples, lo, hi, min_duration, max_duration,
                        bound_probability=0.0):
    # Enough segments to cover n_samples even if every one has the minimum duration.
    n_segments = -(-n_samples // min_duration)
    key_durations, key_values = jax.random.split(key)
    durations = jax.random.randint(
        key_durations, (n_segments,), min_duration, max_duration + 1
    )
    ends = jnp.cumsum(durations)
    segment_of_sample = jnp.searchsorted(ends, jnp.arange(n_samples), side="right")
    values = jax.random.uniform(key_values, (n_segments, lo.shape[0]), minval=lo, maxval=hi)
    if bound_probability > 0:
        # Separate stream (fold_in), so q = 0 keeps the paper's draws bit for bit.
        key_at_bound, key_which = jax.random.split(jax.random.fold_in(key, 1))
        at_bound = jax.random.bernoulli(key_at_bound, bound_probability, values.shape)
        upper = jax.random.bernoulli(key_which, 0.5, values.shape)
        values = jnp.where(at_bound, jnp.where(upper, hi, lo), values)
    return values[segment_of_sample]


def n_segments_used(u) -> int:
    """Number of constant segments in a recorded ``(T, n_u)`` input (for reports)."""
    u = np.asarray(u)
    return int(1 + np.count_nonzero(np.any(np.diff(u, axis=0) != 0, axis=1)))
