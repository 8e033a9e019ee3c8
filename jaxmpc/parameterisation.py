"""Parameterisations of the future input by its values at a few knots (paper Fig. 5).

The decision ``p: (n_knots, n_u)`` holds the input values at knot indices
``knots = (k_0 = 0 < k_1 < ... )`` inside the horizon ``N``. The profile ``u: (N, n_u)``
either interpolates linearly between knots (``kind="linear"``, the paper's) or holds each
knot value until the next knot (``kind="constant"``: free values over a coarse grid, the
form that can express a short pulse at the top of the box); both are constant after the last
knot and linear in ``p``: ``u = A @ p`` with ``A = interpolation_matrix(knots, N, kind=...)``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def check_knots(knots, horizon: int) -> tuple[int, ...]:
    """Validate knot indices: integers, strictly increasing, starting at 0, inside ``[0, N)``."""
    try:
        values = tuple(int(k) for k in knots)
    except (TypeError, ValueError) as err:
        raise ValueError(f"knots must be a sequence of integers; got {knots!r}") from err
    if any(int(k) != k for k in knots):
        raise ValueError(f"knots must be integers; got {knots!r}")
    if len(values) == 0:
        raise ValueError(f"knots must not be empty; got {knots!r}")
    if values[0] != 0:
        raise ValueError(f"knots must start at 0 (the applied input); got {knots!r}")
    if any(b <= a for a, b in zip(values, values[1:])):
        raise ValueError(f"knots must be strictly increasing; got {knots!r}")
    if values[-1] >= horizon:
        raise ValueError(f"knots must lie inside the horizon [0, {horizon}); got {knots!r}")
    return values


PROFILE_KINDS = ("linear", "constant")


def check_profile_kind(kind: str) -> str:
    """Raise ``ValueError`` unless ``kind`` is one of :data:`PROFILE_KINDS`."""
    if kind not in PROFILE_KINDS:
        raise ValueError(f"profile must be one of {PROFILE_KINDS}; got {kind!r}")
    return kind


def interpolation_matrix(knots, horizon: int, offset: int = 0,
                         kind: str = "linear") -> np.ndarray:
    """``A: (N, n_knots)`` with ``profile[i] = A[i] @ p`` evaluated at sample ``i + offset``.

    ``offset = 1`` gives the shifted profile used to warm-start the next decision.
    """
    check_profile_kind(kind)
    knots = np.asarray(knots, dtype=float)
    samples = np.arange(horizon, dtype=float) + offset
    matrix = np.zeros((horizon, knots.size))
    if kind == "constant":
        segment = np.searchsorted(knots, samples, side="right") - 1  # last knot <= sample
        matrix[np.arange(horizon), np.clip(segment, 0, knots.size - 1)] = 1.0
        return matrix
    for j in range(knots.size):
        unit = np.zeros(knots.size)
        unit[j] = 1.0
        # np.interp holds the end values constant outside the knots, as required.
        matrix[:, j] = np.interp(samples, knots, unit)
    return matrix


def piecewise_linear_profile(p, knots, horizon: int, kind: str = "linear"):
    """The profile ``(N, n_u)`` for knot values ``p: (n_knots, n_u)``."""
    return jnp.asarray(interpolation_matrix(knots, horizon, kind=kind)) @ p
