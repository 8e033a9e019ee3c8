"""The side by side's figure: each method's mean over the seeds against the plant samples.

    python -m reports.peers_figure      # writes docs/figures/peers.png
"""

from __future__ import annotations

import sys

from jaxmpc.atomic import save_figure
from reports.artifacts import ROOT
from reports.peers import PLANTS, metric_label, over_seeds, plant_runs

FIGURE = "docs/figures/peers.png"
#: The figure's colour of each method, the same on every panel.
COLOURS = {"ours": "C0", "deepc": "C1", "learned_dynamics x1": "C2",
           "learned_dynamics x4": "C3", "ours, paper path (paper_dof2)": "C4",
           "ours, MLP path (mlp_dof2)": "C5", "ours, MLP path": "C5"}


def plot(path: str = FIGURE) -> None:
    """Each method's mean over the seeds against the plant samples, one panel per plant,
    the seeds' range shaded; fractions of each plant's yardstick."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in PLANTS if (ROOT / PLANTS[n][0]).exists()]
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        plant = plant_runs(name)
        budgets = sorted(plant["runs"])
        methods = list(dict.fromkeys(m for b in budgets for m in plant["runs"][b]))
        for method in methods:
            xs = [b for b in budgets if plant["runs"][b].get(method)]
            rows = [over_seeds(plant["runs"][b][method]) for b in xs]
            scale = 1.0 / plant["yardstick"]
            # One colour per method on both panels; our other settings as squares.
            colour = COLOURS["ours"] if method == plant["label"] else COLOURS.get(method, "C7")
            other = method in plant["ours"] and method != plant["label"]
            ax.plot(xs, [r["mean"] * scale for r in rows], "s--" if other else "o-",
                    color=colour, label=method)
            low, high = ([r[k] * scale for r in rows] for k in ("worst_seed", "best_seed"))
            ax.fill_between(xs, low, high, color=colour, alpha=0.2, linewidth=0)
            ax.vlines(xs, low, high, color=colour, alpha=0.5)  # a lone budget's range too
        ax.axhline(1.0, color="k", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_xticks(budgets, [f"{b:,}" for b in budgets])
        ax.minorticks_off()
        ax.set_xlabel("plant samples per data seed")
        ax.set_ylabel(f"{metric_label(plant)} / {plant['reference']}")
        ax.set_title(f"{name}: mean over data seeds (range shaded)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, ROOT / path)  # atomically: a failed write leaves no figure
    plt.close(fig)


if __name__ == "__main__":
    plot(sys.argv[1] if len(sys.argv) > 1 else FIGURE)
