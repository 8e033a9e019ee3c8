"""Moment features (paper eq. 12): the mean of a signal and of its successive differences.

For a window ``s: (N, n)`` and ``m`` moments, channel ``c`` gives
``phi_j = mean(diff(smooth(s[:, c]), j))`` for ``j = 0 .. m-1`` (``diff(., 0)`` is the signal).
Features are ordered channel-major: ``[c0: phi_0..phi_{m-1}, c1: ...]``, shape ``(n * m,)``.

Every feature is a linear function of the window, so :func:`moment_matrix` gives the
``(m, N)`` matrix ``W`` with ``features = (W @ s).T.ravel()``; the controller uses it to map
knot values straight to profile features. Both come from the same code path.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxmpc._checks import positive_int


def check_moment_settings(horizon: int, n_moments: int, smoothing: int) -> None:
    """Raise ``ValueError`` for ``m < 1``, ``smoothing < 1`` or a window too short for them."""
    positive_int(n_moments, "n_moments (m)")
    positive_int(smoothing, "smoothing")
    positive_int(horizon, "horizon (N)")
    if horizon - smoothing + 1 < n_moments:
        raise ValueError(
            f"horizon (N)={horizon} too short for n_moments={n_moments} with "
            f"smoothing={smoothing}: the smoothed window must have at least m samples"
        )


def _smooth(s, width: int):
    if width == 1:
        return s
    kernel = jnp.ones(width, s.dtype) / width
    return jax.vmap(lambda c: jnp.convolve(c, kernel, mode="valid"), in_axes=1, out_axes=1)(s)


def moment_features(s, n_moments: int = 3, smoothing: int = 1):
    """Moment features of one window.

    Args:
        s: ``(N, n)`` window (one row per sample).
        n_moments: ``m``, number of moments (static).
        smoothing: moving-average width applied before differencing (static, 1 = none).

    Returns:
        ``(n * m,)`` features, channel-major.
    """
    smoothed = _smooth(s, smoothing)
    moments = [jnp.mean(jnp.diff(smoothed, n=j, axis=0), axis=0) for j in range(n_moments)]
    return jnp.stack(moments, axis=1).reshape(-1)


def moment_matrix(horizon: int, n_moments: int = 3, smoothing: int = 1):
    """The ``(m, N)`` matrix ``W`` with ``moment_features(s) == (W @ s).T.ravel()``."""
    identity = jnp.eye(horizon)
    # Column i of W is the feature vector of the unit impulse at sample i.
    return jax.vmap(lambda e: moment_features(e[:, None], n_moments, smoothing), out_axes=1)(
        identity
    )


def n_features(n_y: int, n_u: int, n_moments: int) -> int:
    """Width of the regressor ``[phi(y_past), phi(u_past), phi(u_future)]``."""
    return n_moments * (n_y + 2 * n_u)
