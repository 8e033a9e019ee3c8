"""Figures (PNG): learning data, fit diagnostic, closed-loop grid. Only the experiment layer
calls these; the library modules never plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from jaxmpc.atomic import save_figure


def plot_learning_data(y, u, tau: float, path: Path, max_samples: int = 10_000) -> None:
    """Output and input of the open-loop experiment over time (first ``max_samples``)."""
    n = min(max_samples, y.shape[0])
    t = np.arange(n) * tau
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    axes[0].plot(t, y[:n, 0], lw=0.6)
    axes[0].set_ylabel("y")
    axes[1].plot(t, u[:n, 0], lw=0.6, color="tab:orange")
    axes[1].set_ylabel("u")
    axes[1].set_xlabel("time")
    axes[0].set_title(f"Learning data (first {n} of {y.shape[0]} samples)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_fit(true, predicted, metrics: dict, path: Path, title: str = "") -> None:
    """True vs predicted cost on the test rows, with error statistics (paper Fig. 4)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    lo, hi = float(np.min(true)), float(np.max(true))
    axes[0].plot(true, predicted, ".", ms=1.5, alpha=0.4)
    axes[0].plot([lo, hi], [lo, hi], "k--", lw=1)
    axes[0].set_xlabel("true cost")
    axes[0].set_ylabel("predicted cost")
    axes[0].set_title(f"{title} test MAE={metrics['mae']:.2e}, R²={metrics['r2']:.3f}",
                      fontsize=10)
    err = np.asarray(predicted) - np.asarray(true)
    axes[1].hist(err, bins=100)
    axes[1].set_xlabel("prediction error (predicted - true)")
    axes[1].locator_params(axis="x", nbins=5)
    axes[1].set_title(
        f"error mean={metrics['error_mean']:.1e}, std={metrics['error_std']:.1e}\n"
        f"5-95% = [{metrics['error_p05']:.1e}, {metrics['error_p95']:.1e}]",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_closed_loop_grid(y, u, tau, initial_states, references: dict, path: Path,
                          title: str = "") -> None:
    """One panel per scenario (3 columns): output 0 with the plant's named reference levels
    (none: no line), input 0 on a second axis."""
    n = y.shape[0]
    cols = 3
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.2 * rows), squeeze=False)
    t = np.arange(y.shape[1]) * tau
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= n:
            ax.axis("off")
            continue
        ax.plot(t, y[i, :, 0], lw=1.0, label="output y[0]")
        for (name, value), style in zip(references.items(), ("--", ":", "-.", "-")):
            ax.axhline(value, color="k", ls=style, lw=0.8, label=f"{name} {value:.4g}")
        ax.set_title(f"x0 = {tuple(round(v, 3) for v in initial_states[i])}", fontsize=9)
        twin = ax.twinx()
        twin.plot(t, u[i, :, 0], color="tab:orange", lw=0.6, alpha=0.7, label="input u[0]")
        if i % cols == 0:
            ax.set_ylabel("output y[0]", fontsize=8)
        if i % cols == cols - 1 or i == n - 1:
            twin.set_ylabel("input u[0]", fontsize=8, color="tab:orange")
        if i >= n - cols:
            ax.set_xlabel("time (plant time units)", fontsize=8)
        if i == 0:
            lines = ax.get_legend_handles_labels()
            extra = twin.get_legend_handles_labels()
            ax.legend(lines[0] + extra[0], lines[1] + extra[1], fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def plot_diagnostics(result, tau, initial_states, drift_threshold, path: Path) -> None:
    """Per scenario: predicted vs realised horizon cost over time (top) and the drift score
    with guarded steps marked (bottom)."""
    n = result.y.shape[0]
    t = np.arange(result.y.shape[1]) * tau
    fig, axes = plt.subplots(2, n, figsize=(2.6 * n, 5), squeeze=False, sharex=True)
    for i in range(n):
        ax = axes[0][i]
        ax.plot(t, result.predicted_cost[i], lw=0.8, label="predicted")
        ax.plot(t, result.realised_cost[i], lw=0.8, label="realised")
        ax.set_title(f"{tuple(round(v, 2) for v in initial_states[i])}", fontsize=8)
        if i == 0:
            ax.set_ylabel("horizon cost")
            ax.legend(fontsize=7)
        ax2 = axes[1][i]
        ax2.plot(t, result.drift[i], lw=0.8, color="tab:red")
        guarded = np.asarray(result.guarded[i], bool)
        if guarded.any():
            ax2.plot(t[guarded], result.drift[i][guarded], "k.", ms=2, label="guarded")
        if np.isfinite(drift_threshold):
            ax2.axhline(drift_threshold, color="k", ls="--", lw=0.7)
        ax2.set_xlabel("time")
        if i == 0:
            ax2.set_ylabel("drift score")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)
