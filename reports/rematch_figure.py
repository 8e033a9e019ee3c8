"""The fair rematch's figure: every method's chosen setting on the evaluation cases, beside
the controls on the true plant.

    python -m reports.rematch_figure      # writes docs/figures/rematch.png
"""

from __future__ import annotations

import sys
import textwrap

from jaxmpc.atomic import save_figure
from reports.artifacts import ROOT, load
from reports.rematch import PROTOCOL, REMATCH, artifact_of, reference_of

FIGURE = "docs/figures/rematch.png"
#: One colour per method, the same on every panel.
COLOURS = {"cost_identification": "C0", "learned_dynamics": "C2", "deepc": "C1"}


def evaluation_rows(plant: str) -> list[dict]:
    """One row per evaluated variant of ``plant``: ``method``, ``variant``, ``scenarios``
    (every scenario's headline over every seed) and ``seed_means``, as fractions of the
    reference; methods whose evaluation has not run are left out."""
    rows = []
    for method in PROTOCOL["methods"]["names"]:
        artifact = ROOT / artifact_of(REMATCH / f"rematch_{plant}_evaluation_{method}.toml")
        if not artifact.exists():
            continue
        study = load(artifact)
        _, of = reference_of(study)
        for name, variant in study["variants"].items():
            rows.append({"method": method, "variant": name,
                         "scenarios": [v / of for s in variant["seeds"] for v in s["per_state"]],
                         "seed_means": [s["mean"][study["headline"]] / of
                                        for s in variant["seeds"]]})
    return rows


def ceiling_rows(plant: str) -> dict[str, float]:
    """``{control: its mean over the evaluation states, as a fraction of the reference}``
    (empty while the controls have not run)."""
    artifact = ROOT / artifact_of(REMATCH / f"rematch_{plant}_ceilings.toml")
    if not artifact.exists():
        return {}
    study = load(artifact)
    _, of = reference_of(study)
    return {name: v["over_seeds"][study["headline"]]["mean"] / of
            for name, v in study["variants"].items()}


def plot(path: str = FIGURE) -> None:
    """One panel per plant with an evaluation: each variant's scenarios as dots, its seeds'
    means as black bars, the controls as horizontal lines; fractions of the reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    plants = [p for p in PROTOCOL["plants"] if evaluation_rows(p)]
    if not plants:
        raise ValueError("no evaluation of the rematch has run yet: nothing to plot")
    fig, axes = plt.subplots(1, len(plants), figsize=(7.0 * len(plants), 4.8), squeeze=False)
    rng = np.random.default_rng(0)  # the dots' horizontal jitter only
    for ax, plant in zip(axes[0], plants):
        rows = evaluation_rows(plant)
        for i, row in enumerate(rows):
            values = np.asarray(row["scenarios"])
            ax.scatter(i + rng.uniform(-0.15, 0.15, values.size), values, s=10, alpha=0.6,
                       color=COLOURS.get(row["method"], "C7"))
            for mean in row["seed_means"]:
                ax.hlines(mean, i - 0.25, i + 0.25, color="k", linewidth=1.2)
        ceilings = ceiling_rows(plant)
        for j, (name, value) in enumerate(ceilings.items()):
            ax.axhline(value, color=f"C{3 + j}", linewidth=0.9, linestyle=":", label=name)
        ax.axhline(1.0, color="k", linewidth=0.8, linestyle="--")
        ax.set_xticks(range(len(rows)), [f"{r['method']}\n{textwrap.fill(r['variant'], 24)}"
                                         for r in rows], fontsize=7)
        ax.set_ylabel(f"{PROTOCOL['plants'][plant]['headline']} / reference")
        ax.set_title(f"{plant}: evaluation cases (dots: scenarios; bars: seed means)")
        if ceilings:
            ax.legend(fontsize=7, title="planned on the true plant", title_fontsize=7)
    fig.tight_layout()
    save_figure(fig, ROOT / path)  # atomically: a failed write leaves no figure
    plt.close(fig)


if __name__ == "__main__":
    plot(sys.argv[1] if len(sys.argv) > 1 else FIGURE)
