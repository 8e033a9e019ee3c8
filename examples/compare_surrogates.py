"""Forest + Torczon (the paper's path) against MLP + Torczon + gradient, head to head.

Both paths learn from the same record and the same learning set and start from the same
initial states; the script writes ``comparison.md`` / ``comparison.json`` (per-state mean y
on [2,10] and [6,10], fit errors, time per closed-loop step, evaluations per step) and
``comparison.png`` (the closed-loop outputs of both paths overlaid).

    python examples/compare_surrogates.py [--setting dof2|dof4|both] [--out runs/compare]

Setting dof2 compares paper_dof2 (forest), mlp_dof2 (MLP, same budget) and mlp_wide (MLP,
32 starts); dof4 compares paper_dof4 and mlp_dof4.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from jaxmpc.atomic import save_figure, write_text_atomic
from jaxmpc.config import ExperimentConfig, config_from_dict, load_config
from jaxmpc.experiment import DATA_SECTIONS, run_experiment
from jaxmpc.pipeline import collect_data, prepare, train

ROOT = Path(__file__).resolve().parent.parent


def _override(config: ExperimentConfig, overrides: dict | None) -> ExperimentConfig:
    if not overrides:
        return config
    def merge(base, extra):
        return {k: merge(base.get(k, {}), v) if isinstance(v, dict) and isinstance(
            base.get(k, {}), dict) else v for k, v in {**base, **extra}.items()}

    return config_from_dict(merge(config.to_dict(), overrides), config.base_dir)


def run(configs: list[ExperimentConfig], out_dir: str | Path, overrides: dict | None = None,
        progress: bool = True) -> list[dict]:
    """Run each config on one shared learning record; write the table and the overlay plot.

    Args:
        configs: configs differing only in surrogate / controller (the first one's plant,
            cost, excitation, features and learning sections are used for the shared data;
            its ``[learning]``, the split included, and its ``[iterate]`` replace the
            others').
        overrides: ``{section: {key: value}}`` (nested tables merged) applied to every config
            (tiny runs in tests).

    Returns:
        one metrics dict per config.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = [_override(c, overrides) for c in configs]
    # One split for all, the first config's, and its rounds (none for the paper's settings):
    # the paths learn from the same windows (the paper's forest settings keep the paper's
    # shuffled split, the MLP's default is time blocks; mlp_wide's own rounds learn from its
    # check runs, which would be other windows).
    first = configs[0].to_dict()
    shared = {section: first.get(section, {}) for section in ("learning", "iterate")}
    configs = configs[:1] + [config_from_dict({**c.to_dict(), **shared}, c.base_dir)
                             for c in configs[1:]]
    for c in configs[1:]:
        for section in DATA_SECTIONS:
            if getattr(c, section) != getattr(configs[0], section):
                raise ValueError(f"configs must share [{section}] to compare on the same data; "
                                 f"{c.name!r} differs from {configs[0].name!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    setups = [prepare(c) for c in configs]
    data = collect_data(setups[0], progress=progress)
    results, fits = [], {}
    for setup in setups:
        config = setup.config
        if config.surrogate not in fits:  # configs differing only in the search share a fit
            fits[config.surrogate] = train(setup, data=data, progress=progress).fitted
        metrics = {**run_experiment(setup, out / config.name, progress=progress, plots=False,
                                    data=data, fitted=fits[config.surrogate]),
                   "trajectory": np.load(out / config.name / "closed_loop.npz")["y"][:, :, 0]}
        results.append(metrics)

    window_keys = [k for k in results[0]["per_state"][0] if k.startswith("mean_y_")]
    lines = ["| path | " + " | ".join(f"{k} avg (worst)" for k in window_keys)
             + " | test MAE | test R² | fit (s) | closed loop s / step (all states) "
               "| evals / step |",
             "|---|" + "---|" * (len(window_keys) + 5)]
    for m in results:
        cells = [f"{m['average'][k]:.4f} ({m['worst'][k]:.4f})" for k in window_keys]
        lines.append(
            f"| {m['name']} ({m['settings']['surrogate']['kind']}, "
            f"{m['settings']['controller']['search']['solver']}) | " + " | ".join(cells)
            + f" | {m['surrogate']['test_mae']:.2e} | {m['surrogate']['test_r2']:.4f} | "
              f"{m['timing']['fit_s']:.1f} | {m['timing']['closed_loop_s_per_step'] * 1e3:.1f} ms"
              f" | {np.mean([r['mean_evals_per_step'] for r in m['per_state']]):.0f} |")
    lines += ["", "Per state, mean y over [6,10]:", "",
              "| initial state | " + " | ".join(m["name"] for m in results) + " |",
              "|---|" + "---|" * len(results)]
    key = "mean_y_6_10" if "mean_y_6_10" in window_keys else window_keys[-1]
    for i, x0 in enumerate(results[0]["initial_states"]):
        lines.append(f"| {tuple(x0)} | "
                     + " | ".join(f"{m['per_state'][i][key]:.4f}" for m in results) + " |")
    write_text_atomic(out / "comparison.md", "\n".join(lines) + "\n")
    write_text_atomic(out / "comparison.json", json.dumps(
        [{k: v for k, v in m.items() if k != "trajectory"} for m in results], indent=2))

    n = results[0]["trajectory"].shape[0]
    cols = 3
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3 * rows), squeeze=False)
    t = np.arange(results[0]["trajectory"].shape[1]) * setups[0].plant.tau
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= n:
            ax.axis("off")
            continue
        for m in results:
            ax.plot(t, m["trajectory"][i], lw=1.0, label=m["name"])
        ax.axhline(results[0]["references"]["steady_opt"], color="k", ls="--", lw=0.8)
        ax.set_title(f"x0 = {tuple(results[0]['initial_states'][i])}", fontsize=9)
        if i == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "comparison.png", dpi=100)
    plt.close(fig)
    if progress:
        print("\n".join(lines))
    return results


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--setting", choices=("dof2", "dof4", "both"), default="both")
    parser.add_argument("--out", default="runs/compare")
    args = parser.parse_args(argv)
    settings = ("dof2", "dof4") if args.setting == "both" else (args.setting,)
    names = {"dof2": ("paper_dof2", "mlp_dof2", "mlp_wide"), "dof4": ("paper_dof4", "mlp_dof4")}
    for setting in settings:
        # The MLP variants beyond mlp_dof2 are override files of the surrogate comparison.
        configs = [load_config(ROOT / "studies" / "surrogates" / f"{name}.toml"
                               if name in ("mlp_wide", "mlp_dof4") else name)
                   for name in names[setting]]
        run(configs, Path(args.out) / setting)


if __name__ == "__main__":
    main()
