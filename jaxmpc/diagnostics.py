"""Fit diagnostics of a surrogate on held-out rows (paper Fig. 4) and closed-loop summaries."""

from __future__ import annotations

import numpy as np


def fit_metrics(true, predicted) -> dict:
    """MAE, R² and error statistics of ``predicted`` against ``true`` (1-D arrays)."""
    true = np.asarray(true, dtype=float)
    predicted = np.asarray(predicted, dtype=float)
    error = predicted - true
    ss_res = float(np.sum(error**2))
    ss_tot = float(np.sum((true - true.mean()) ** 2))
    return {
        "mae": float(np.mean(np.abs(error))),
        "r2": 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan"),
        "error_mean": float(np.mean(error)),
        "error_std": float(np.std(error)),
        "error_p05": float(np.percentile(error, 5)),
        "error_p95": float(np.percentile(error, 95)),
        "n_rows": int(true.size),
    }


def window_key(metric: str, window) -> str:
    """The metrics key of ``metric`` over ``window = (a, b)``: ``"<metric>_<a>_<b>"``."""
    a, b = window
    return f"{metric}_{a:g}_{b:g}"


def window_label(key: str) -> str:
    """``"mean_y_10_30"`` -> ``"[10, 30]"``: the window of a [`window_key`][jaxmpc.diagnostics.window_key]."""
    return "[" + ", ".join(key.split("_")[-2:]) + "]"


def window_means(y, tau: float, windows) -> list[dict]:
    """Mean of output 0 over time windows, per scenario.

    Args:
        y: ``(B, T, n_y)`` closed-loop outputs, ``y[:, k]`` at time ``k tau``.
        windows: ``[(t_start, t_end), ...]``; samples with ``t_start <= k tau < t_end``.

    Returns:
        one dict per scenario, ``{"mean_y_<a>_<b>": value}``.
    """
    y = np.asarray(y)[:, :, 0]
    times = np.arange(y.shape[1]) * tau
    out = [dict() for _ in range(y.shape[0])]
    for a, b in windows:
        # A small slack keeps k tau == a inside despite rounding of k * tau.
        mask = (times >= a - 1e-9) & (times < b - 1e-9)
        for i in range(y.shape[0]):
            out[i][window_key("mean_y", (a, b))] = float(y[i, mask].mean())
    return out


def regimes(y, u, predicted_cost, realised_cost, tau: float, window) -> list[dict]:
    """Which regime each closed loop ends in over ``window = (a, b)``: the mean of output 0,
    the mean predicted and realised horizon cost (steps whose realised cost is known), and
    the dominant period of input 0 (the strongest non-zero frequency of its spectrum; 0 for a
    constant input), in time units and in samples.

    Args:
        y: ``(B, T, n_y)`` closed-loop outputs.
        u: ``(B, T, n_u)`` closed-loop inputs.
        predicted_cost: ``(B, T)`` the horizon cost predicted at each step (``nan`` where not
            known).
        realised_cost: ``(B, T)`` the horizon cost realised after each step (``nan`` where
            not known yet).

    Returns:
        one dict per scenario with keys ``mean_y``, ``predicted_cost``, ``realised_cost``,
        ``input_period`` and ``input_period_samples``.
    """
    times = np.arange(np.asarray(y).shape[1]) * tau
    mask = (times >= window[0] - 1e-9) & (times < window[1] - 1e-9)
    out = []
    for yi, ui, pi, ri in zip(np.asarray(y)[:, mask, 0], np.asarray(u)[:, mask, 0],
                              np.asarray(predicted_cost)[:, mask],
                              np.asarray(realised_cost)[:, mask]):
        known = np.isfinite(ri) & np.isfinite(pi)
        spectrum = np.abs(np.fft.rfft(ui - ui.mean()))
        strongest = int(np.argmax(spectrum[1:])) + 1 if spectrum[1:].max() > 1e-12 else 0
        samples = ui.size / strongest if strongest else 0.0
        out.append({"mean_y": float(yi.mean()),
                    "predicted_cost": float(pi[known].mean()) if known.any() else None,
                    "realised_cost": float(ri[known].mean()) if known.any() else None,
                    "input_period": float(samples * tau), "input_period_samples": float(samples)})
    return out
