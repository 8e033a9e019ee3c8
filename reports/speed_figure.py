"""The benchmarks page's figure: where a data seed's time goes, phase by phase.

    python -m reports.speed_figure      # writes docs/figures/seed_phases.png
"""

from __future__ import annotations

import sys
from statistics import median

from jaxmpc.atomic import save_figure
from reports.artifacts import ROOT, load

FIGURE = "docs/figures/seed_phases.png"
#: A seed's phases, in the order they run, with the words the figure shows.
PHASES = {"excitation_s": "excitation", "first_fit_s": "first fit", "refits_s": "refits",
          "check_runs_s": "check runs", "final_closed_loop_s": "final closed loop"}


def rows() -> list[tuple[str, dict]]:
    """Each measured side of a seed (label, median seconds per phase): the seed benchmark's
    before and after, cold and warm, then the compilation cache's off, cold and warm runs
    (an earlier measurement of its own)."""
    seed, cache = load("benchmarks/seed.json"), load("benchmarks/compile_cache.json")
    # Round 0 of each side ran on an empty compilation cache (cold), the later ones warm.
    sides = [(f"{side} ({seed['config']}, seed {seed['seed']}), {temperature}", runs)
             for side in ("before", "after")
             for temperature, runs in (("cold", seed[side]["phases"][:1]),
                                       ("warm", seed[side]["phases"][1:]))]
    sides += [(f"cache {mode} (seed {cache['seed']})", cache["phases"][mode])
              for mode in ("off", "cold", "warm")]
    return [(label, {p: median(run[p] for run in runs) for p in [*PHASES, "whole_process_s"]})
            for label, runs in sides]


def plot(path: str = FIGURE) -> None:
    """Stacked bars, one a measured side: the seconds of each phase, and what the whole
    process took beyond them (imports, compilation outside the phases, writing)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    measured = rows()
    fig, ax = plt.subplots(figsize=(10, 4.2))
    for i, (label, seconds) in enumerate(reversed(measured)):
        left = 0.0
        for j, (phase, words) in enumerate(PHASES.items()):
            ax.barh(i, seconds[phase], left=left, color=f"C{j}", label=words if i == 0 else None)
            left += seconds[phase]
        rest = seconds["whole_process_s"] - left
        ax.barh(i, rest, left=left, color="0.8", label="rest of the process" if i == 0 else None)
        ax.text(seconds["whole_process_s"] + 2, i, f"{seconds['whole_process_s']:.0f} s",
                va="center", fontsize=8)
    ax.set_yticks(range(len(measured)), [label for label, _ in reversed(measured)], fontsize=8)
    ax.set_xlabel("wall time of one data seed (s, 2 CPU cores, median over rounds)")
    ax.set_title("One data seed of a study, by phase")
    ax.legend(fontsize=8, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    fig.tight_layout()
    save_figure(fig, ROOT / path)  # atomically: a failed write leaves no figure
    plt.close(fig)


if __name__ == "__main__":
    plot(sys.argv[1] if len(sys.argv) > 1 else FIGURE)
