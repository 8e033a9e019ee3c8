"""Moment features (paper eq. 12): the mean of a signal and of its successive differences.

For a window ``s: (N, n)`` and ``m`` moments, channel ``c`` gives
``phi_j = mean(diff(smooth(s[:, c]), j))`` for ``j = 0 .. m-1`` (``diff(., 0)`` is the signal).
Features are ordered channel-major: ``[c0: phi_0..phi_{m-1}, c1: ...]``, shape ``(n * m,)``.

With ``n_subwindows = S > 1`` the window is cut into ``S`` equal consecutive parts and the
``m`` moments are taken on each part (channel-major, then sub-window, then moment; shape
``(n * S * m,)``): the features then say *when* inside the window the signal is high or
rising, which the whole-window moments cannot (a pulse early and a pulse late in the horizon
have the same mean). ``S = 1`` is the paper's feature map.

Every feature is a linear function of the window, so [`moment_matrix`][jaxmpc.features.moment_matrix] gives the
``(m, N)`` matrix ``W`` with ``features = (W @ s).T.ravel()``; the controller uses it to map
knot values straight to profile features. Both come from the same code path.
"""

from __future__ import annotations

import dataclasses

from jaxmpc._lazy import jax, jnp
from jaxmpc._checks import (
    MAX_RUN_SAMPLES,
    at_least,
    capped_int,
    check_settings,
    described,
    positive_int,
    setting,
)


def check_moment_settings(horizon: int, n_moments: int, smoothing: int,
                          n_subwindows: int = 1) -> None:
    """Raise ``ValueError`` for ``m < 1``, ``smoothing < 1``, ``S < 1``, an ``N`` that ``S``
    does not divide, or a (sub-)window too short for the moments."""
    positive_int(n_moments, "n_moments (m)")
    positive_int(smoothing, "smoothing")
    positive_int(horizon, "horizon (N)")
    positive_int(n_subwindows, "n_subwindows (S)")
    if horizon % n_subwindows:
        raise ValueError(
            f"n_subwindows (S)={n_subwindows} must divide the horizon (N)={horizon}"
        )
    length = horizon // n_subwindows
    if length - smoothing + 1 < n_moments:
        raise ValueError(
            f"window of {length} samples (horizon (N)={horizon} / n_subwindows={n_subwindows}) "
            f"too short for n_moments={n_moments} with smoothing={smoothing}: the smoothed "
            f"window must have at least m samples"
        )


def _smooth(s, width: int):
    if width == 1:
        return s
    kernel = jnp.ones(width, s.dtype) / width
    return jax.vmap(lambda c: jnp.convolve(c, kernel, mode="valid"), in_axes=1, out_axes=1)(s)


def _window_moments(s, n_moments: int, smoothing: int):
    smoothed = _smooth(s, smoothing)
    moments = [jnp.mean(jnp.diff(smoothed, n=j, axis=0), axis=0) for j in range(n_moments)]
    return jnp.stack(moments, axis=1)  # (n, m)


def moment_features(s, n_moments: int = 3, smoothing: int = 1, n_subwindows: int = 1):
    """Moment features of one window.

    Args:
        s: ``(N, n)`` window (one row per sample).
        n_moments: ``m``, number of moments (static).
        smoothing: moving-average width applied before differencing (static, 1 = none).
        n_subwindows: ``S``, equal sub-windows the moments are taken on (static, divides N).

    Returns:
        ``(n * S * m,)`` features: channel-major, then sub-window, then moment.
    """
    if jnp.ndim(s) != 2:
        raise ValueError(f"moment_features: s must have shape (N, n); got {jnp.shape(s)}")
    check_moment_settings(s.shape[0], n_moments, smoothing, n_subwindows)
    parts = s.reshape(n_subwindows, s.shape[0] // n_subwindows, s.shape[1])
    per_part = jax.vmap(lambda part: _window_moments(part, n_moments, smoothing))(parts)
    return jnp.transpose(per_part, (1, 0, 2)).reshape(-1)  # (S, n, m) -> (n, S, m)


def moment_matrix(horizon: int, n_moments: int = 3, smoothing: int = 1, n_subwindows: int = 1):
    """The ``(S m, N)`` matrix ``W`` with ``moment_features(s) == (W @ s).T.ravel()``."""
    identity = jnp.eye(horizon)
    # Column i of W is the feature vector of the unit impulse at sample i.
    return jax.vmap(
        lambda e: moment_features(e[:, None], n_moments, smoothing, n_subwindows), out_axes=1
    )(identity)


def features_per_channel(n_moments: int, n_subwindows: int = 1) -> int:
    """``S m``: features per signal channel."""
    return n_moments * n_subwindows


def n_features(n_y: int, n_u: int, n_moments: int, n_subwindows: int = 1) -> int:
    """Width of the regressor ``[phi(y_past), phi(u_past), phi(u_future)]``."""
    return features_per_channel(n_moments, n_subwindows) * (n_y + 2 * n_u)


@dataclasses.dataclass(frozen=True)
class MomentFeatures:
    """The feature map of one window, shared by the learning set and the controller (they must
    agree, so one value serves both).

    Attributes:
        horizon: ``N``, the window length in samples (static): the past window, the
            future horizon of the learned cost and of the controller's profile.
        n_moments: ``m``, moments per (sub-)window.
        smoothing: moving-average width before differencing (1 = none).
        n_subwindows: ``S``, equal sub-windows the moments are taken on.

    Raises:
        ValueError: see [`check_moment_settings`][jaxmpc.features.check_moment_settings].
    """

    horizon: int = setting(100, described(
        ">= 1 and <= 1,000,000",
        lambda value, name, _: capped_int(value, name, MAX_RUN_SAMPLES, minimum=1)))
    n_moments: int = setting(3, described(
        ">= 1, and a (sub-)window of ``N / S`` samples keeps at least ``m`` after the smoothing",
        lambda value, name, _: positive_int(value, "n_moments (m)")))
    smoothing: int = setting(1, at_least(1))
    # The relations of the four (S divides N; a sub-window keeps m samples) are checked last.
    n_subwindows: int = setting(1, described(
        ">= 1, divides ``N``", lambda value, name, settings: check_moment_settings(
            settings.horizon, settings.n_moments, settings.smoothing, value)))

    def __post_init__(self):
        check_settings(self)

    def __call__(self, s):
        """Features ``(n S m,)`` of one window ``s: (N, n)``."""
        return moment_features(s, self.n_moments, self.smoothing, self.n_subwindows)

    def matrix(self):
        """``W: (S m, N)`` with ``self(s) == (W @ s).T.ravel()``."""
        return moment_matrix(self.horizon, self.n_moments, self.smoothing, self.n_subwindows)

    def width(self, n_y: int, n_u: int) -> int:
        """Width of the regressor ``[phi(y_past), phi(u_past), phi(u_future)]``."""
        return n_features(n_y, n_u, self.n_moments, self.n_subwindows)
