"""Figures (PNG): learning data, fit diagnostic, closed-loop grid. Only the experiment layer
calls these; the library modules never plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from jaxmpc.atomic import save_figure


def plot_learning_data(y, u, tau: float, path: Path, spec, max_samples: int = 10_000) -> None:
    """Every output and input of the open-loop experiment over time (first ``max_samples``),
    labelled by ``spec`` (a [`PlantSpec`][jaxmpc.plant.PlantSpec]: its axis labels and time unit)."""
    n = min(max_samples, y.shape[0])
    t = np.arange(n) * tau
    rows = [(y[:n, i], spec.output_label(i), "tab:blue") for i in range(y.shape[1])]
    rows += [(u[:n, j], spec.input_label(j), "tab:orange") for j in range(u.shape[1])]
    fig, axes = plt.subplots(len(rows), 1, figsize=(10, 1.2 + 1.9 * len(rows)), sharex=True,
                             squeeze=False)
    for ax, (signal, label, colour) in zip(axes[:, 0], rows):
        ax.plot(t, signal, lw=0.6, color=colour)
        ax.set_ylabel(label, fontsize=8)
    axes[-1, 0].set_xlabel(spec.time_label)
    axes[0, 0].set_title(f"Learning data (first {n} of {y.shape[0]} samples)")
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


def _scenario_panels(initial_states, cols: int):
    """A figure of one panel per scenario, ``cols`` to a row (the unused ones hidden), each
    titled by its initial state: ``(fig, axes)``, ``axes`` the scenarios' panels in order."""
    n = len(initial_states)
    rows = -(-n // cols)
    fig, grid = plt.subplots(rows, cols, figsize=(13, 3.2 * rows), squeeze=False)
    for ax in grid.flat[n:]:
        ax.axis("off")
    for ax, state in zip(grid.flat, initial_states):
        ax.set_title(f"x0 = {tuple(round(v, 3) for v in state)}", fontsize=9)
    return fig, list(grid.flat[:n])


def _label_panel(ax, twin, i: int, n: int, cols: int, left: str, right: str, right_colour: str,
                 time_label: str) -> None:
    """Panel ``i`` of ``n`` in a grid of ``cols`` columns: the left axis named in the first
    column, the right (``twin``) axis in the last column and on the last panel, time on the
    bottom row, and one legend of both axes on the first panel."""
    if i % cols == 0:
        ax.set_ylabel(left, fontsize=8)
    if i % cols == cols - 1 or i == n - 1:
        twin.set_ylabel(right, fontsize=8, color=right_colour)
    if i >= n - cols:
        ax.set_xlabel(time_label, fontsize=8)
    if i == 0:
        lines = ax.get_legend_handles_labels()
        extra = twin.get_legend_handles_labels()
        ax.legend(lines[0] + extra[0], lines[1] + extra[1], fontsize=7, loc="upper right")


def plot_closed_loop_grid(y, u, tau, initial_states, references: dict, path: Path, spec,
                          title: str = "") -> None:
    """One panel per scenario (3 columns): output 0 with the plant's named reference levels
    (none: no line), input 0 on a second axis, labelled by ``spec`` (a
    [`PlantSpec`][jaxmpc.plant.PlantSpec])."""
    n, cols = y.shape[0], 3
    t = np.arange(y.shape[1]) * tau
    fig, axes = _scenario_panels(initial_states[:n], cols)
    for i, ax in enumerate(axes):
        ax.plot(t, y[i, :, 0], lw=1.0, label=spec.output_label(0))
        for (name, value), style in zip(references.items(), ("--", ":", "-.", "-")):
            ax.axhline(value, color="k", ls=style, lw=0.8, label=f"{name} {value:.4g}")
        twin = ax.twinx()
        twin.plot(t, u[i, :, 0], color="tab:orange", lw=0.6, alpha=0.7,
                  label=spec.input_label(0))
        _label_panel(ax, twin, i, n, cols, spec.output_label(0), spec.input_label(0),
                     "tab:orange", spec.time_label)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def plot_diagnostics(result, tau, initial_states, drift_threshold, path: Path, spec) -> None:
    """One panel per scenario (3 columns, so the figure reads at page width): the predicted
    and realised horizon cost over time, and the drift score on a second axis with the
    guarded steps marked and the guard's threshold dashed."""
    n = result.y.shape[0]
    cols = min(3, n)
    t = np.arange(result.y.shape[1]) * tau
    fig, axes = _scenario_panels(initial_states[:n], cols)
    for i, ax in enumerate(axes):
        ax.plot(t, result.predicted_cost[i], lw=0.8, label="predicted horizon cost")
        ax.plot(t, result.realised_cost[i], lw=0.8, label="realised horizon cost")
        drift = ax.twinx()
        drift.plot(t, result.drift[i], lw=0.6, color="tab:red", alpha=0.7, label="drift score")
        guarded = np.asarray(result.guarded[i], bool)
        if guarded.any():
            drift.plot(t[guarded], result.drift[i][guarded], "k.", ms=2, label="guarded step")
        if np.isfinite(drift_threshold):
            drift.axhline(drift_threshold, color="k", ls="--", lw=0.7, label="drift threshold")
        _label_panel(ax, drift, i, n, cols, "horizon cost",
                     "drift score (ranges outside the data)", "tab:red", spec.time_label)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
