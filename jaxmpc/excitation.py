"""Random excitation signals: the paper's piecewise-constant input and a pulse train.

[`Excitation`][jaxmpc.excitation.Excitation] is the open-loop learning experiment as one value (``[excitation]`` in a
config); its ``kind`` names a signal in `SIGNALS`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import (
    SEED,
    as_box,
    at_least,
    at_least_field,
    check_settings,
    described,
    interval,
    one_of,
    positive_int,
    setting,
)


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
        u_lo: the input box's lower bounds, shape ``(n_u,)``.
        u_hi: the input box's upper bounds, shape ``(n_u,)``.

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


def random_pulse_train(
    key,
    n_samples: int,
    u_lo,
    u_hi,
    min_gap: int = 20,
    max_gap: int = 150,
    min_width: int = 5,
    max_width: int = 30,
    bound_probability: float = 0.5,
):
    """A random pulse train: alternating gaps and pulses (the shape of periodic economic
    operation, e.g. a short burst at the top of the box, then a long rest at the bottom).

    Gap durations are uniform integers in ``[min_gap, max_gap]`` samples, pulse widths in
    ``[min_width, max_width]``. A gap sits at the lower bound with probability
    ``bound_probability`` and is uniform in the box otherwise; a pulse likewise at the upper
    bound. Every channel pulses at the same times.

    Returns:
        ``u: (T, n_u)``.
    """
    n_samples = positive_int(n_samples, "n_samples")
    for name, value in (("min_gap", min_gap), ("max_gap", max_gap), ("min_width", min_width),
                        ("max_width", max_width)):
        positive_int(value, name)
    if max_gap < min_gap or max_width < min_width:
        raise ValueError(f"need min_gap <= max_gap and min_width <= max_width; got gaps "
                         f"[{min_gap}, {max_gap}], widths [{min_width}, {max_width}]")
    if not 0.0 <= bound_probability <= 1.0:
        raise ValueError(f"bound_probability must be in [0, 1]; got {bound_probability!r}")
    lo, hi = (jnp.asarray(b) for b in as_box(u_lo, u_hi))
    n_cycles = -(-n_samples // (min_gap + min_width))
    keys = jax.random.split(key, 6)
    gaps = jax.random.randint(keys[0], (n_cycles,), min_gap, max_gap + 1)
    widths = jax.random.randint(keys[1], (n_cycles,), min_width, max_width + 1)
    shape = (n_cycles, lo.shape[0])

    def level(k_bound, k_value, bound):
        at_bound = jax.random.bernoulli(k_bound, bound_probability, shape)
        return jnp.where(at_bound, bound, jax.random.uniform(k_value, shape, minval=lo,
                                                             maxval=hi))

    values = jnp.stack([level(keys[2], keys[3], lo), level(keys[4], keys[5], hi)], axis=1)
    ends = jnp.cumsum(jnp.stack([gaps, widths], axis=1).reshape(-1))
    segment_of_sample = jnp.searchsorted(ends, jnp.arange(n_samples), side="right")
    return values.reshape(2 * n_cycles, lo.shape[0])[segment_of_sample]


#: Excitation signals by name: ``signal(settings, key, u_lo, u_hi) -> u: (T, n_u)``.
SIGNALS = {
    "segments": lambda s, key, lo, hi: random_piecewise_constant(
        key, s.n_samples, lo, hi, s.min_duration, s.max_duration, s.bound_probability),
    "pulses": lambda s, key, lo, hi: random_pulse_train(
        key, s.n_samples, lo, hi, s.min_duration, s.max_duration, s.pulse_min_width,
        s.pulse_max_width, s.bound_probability),
}


#: The longest record an experiment generates: its windows' features are held in memory.
MAX_SAMPLES = 10**8


def _record_length(n_samples, name, _) -> None:
    positive_int(n_samples, name)
    if n_samples > MAX_SAMPLES:
        raise ValueError(f"{name} = {n_samples} is more than {MAX_SAMPLES:,} samples "
                         f"(the record and its windows would not fit in memory)")


@dataclasses.dataclass(frozen=True)
class Excitation:
    """The open-loop learning experiment (``[excitation]``).

    Attributes:
        kind: ``"segments"`` (the paper's: random piecewise-constant values over the whole
            box, segments of ``min_duration..max_duration`` samples) or ``"pulses"`` (gaps of
            ``min_duration..max_duration`` samples alternating with pulses of
            ``pulse_min_width..pulse_max_width``).
        n_samples: length of the record, in samples.
        min_duration: shortest segment (or gap), in samples.
        max_duration: longest segment (or gap), in samples.
        bound_probability: share of levels at a bound of the box (0 keeps the paper's
            signal bit for bit).
        pulse_min_width: shortest pulse of ``kind = "pulses"``, in samples.
        pulse_max_width: longest pulse, in samples.
        seed: the signal's random key.
        x0: the plant's state when the record starts; empty: the plant spec's
            ``excitation_x0``.
    """

    kind: str = setting("segments", one_of(SIGNALS, "a name in `SIGNALS`"))
    # The horizon's part of the bound (>= 2N + 1) is checked with the features.
    n_samples: int = setting(50_000, described(">= 2N + 1", _record_length))
    min_duration: int = setting(1, at_least(1))
    max_duration: int = setting(100, at_least_field("min_duration"))
    bound_probability: float = setting(0.0, interval(0, 1))
    pulse_min_width: int = setting(5, at_least(1))
    pulse_max_width: int = setting(30, at_least_field("pulse_min_width"))
    seed: int = setting(0, SEED)
    x0: tuple[float, ...] = ()

    def __post_init__(self):
        check_settings(self)

    def signal(self, u_lo, u_hi):
        """The input record ``u: (n_samples, n_u)`` over the box ``[u_lo, u_hi]``."""
        return SIGNALS[self.kind](self, jax.random.PRNGKey(self.seed), u_lo, u_hi)
