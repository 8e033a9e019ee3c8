"""Beyond the paper: beat the CSTR's best steady state from data alone.

Runs, on the 9 reference initial states:

* the perfect-model reference (``examples/reference_controller.py``): knots {0, 10} with a
  thorough search, and all ``N`` inputs free with ``alpha = 0.3``;
* the paper's data-driven setting (``configs/paper_dof2.toml``);
* the best data-driven setting (``configs/beyond_steady.toml``: pulse-train excitation,
  sub-window features, ``alpha = 0.3``, block profile, MLP searched by projected gradient from
  the warm start), over 10 time units and again over 20;
* the ablation: the best setting with one lever changed at a time.

Writes ``study.md`` / ``study.json`` (per state, mean y over [2,10] and [6,10] as a fraction
of the steady and of the periodic optimum; the ablation table) and ``study.png``.

    python examples/beyond_steady.py [--out runs/beyond_steady] [--no-reference]
        [--no-ablation] [--config configs/beyond_steady.toml]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from jaxmpc.config import ExperimentConfig, load_config
from jaxmpc.experiment import (
    enable_x64,
    learn_surrogate,
    prepare,
    prepare_learning_data,
    run_experiment,
)
from jaxmpc.plants import CSTR_INITIAL_STATES, CSTR_Y_PERIODIC_OPT, CSTR_Y_STEADY_OPT

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_controller  # noqa: E402  (the yardstick, a sibling example)

ROOT = Path(__file__).resolve().parents[1]

#: lever -> (what it is changed to, [(parameter, value), ...]), each applied to the best config
#: alone: the levers it uses are set back to the paper's choice (or a smaller one); the two it
#: leaves out (a wider search, iterative learning) are switched on.
ABLATIONS = {
    "search": ("8 starts (warm + 7 uniform) instead of the warm start alone",
               [("controller.search.n_starts", 8)]),
    "iterative learning": ("2 rounds added (18 closed loops each, refit)",
                           [("iterate.rounds", 2)]),
    "terminal weight": ("alpha = 0", [("cost.options.alpha", 0.0)]),
    "sub-window features": ("whole-window moments (m = 3, S = 1)",
                            [("features.n_subwindows", 1), ("features.n_moments", 3)]),
    "excitation": ("the paper's (uniform segments of 1-100 samples)",
                   [("excitation.kind", "segments"), ("excitation.bound_probability", 0.0),
                    ("excitation.min_duration", 1), ("excitation.max_duration", 100)]),
    "parameterisation": ("the paper's knots {0, 10}, linear",
                         [("controller.profile.knots", [0, 10]),
                          ("controller.profile.kind", "linear")]),
    "data length": ("half the data (25,000 samples)", [("excitation.n_samples", 25000)]),
    "surrogate size": ("MLP (64, 64)", [("surrogate.mlp.widths", [64, 64])]),
}


def with_values(config: ExperimentConfig, changes) -> ExperimentConfig:
    for parameter, value in changes:
        config = config.with_value(parameter, value)
    return config


def fractions(value: float) -> str:
    return (f"{value:.4f} ({value / CSTR_Y_STEADY_OPT:.3f} / "
            f"{value / CSTR_Y_PERIODIC_OPT:.3f})")


def run_data_driven(config: ExperimentConfig, out: Path, t_long: float | None = None) -> dict:
    """The experiment of ``config``; with ``t_long`` also the same controller (same data,
    same fit) over ``t_long`` time units. Returns ``{"short": metrics, "long": metrics}``."""
    enable_x64()
    setup = prepare(config)
    data = prepare_learning_data(setup, progress=False)
    data, fitted = learn_surrogate(setup, data, progress=False)
    runs = {"short": run_experiment(setup, out, False, True, data, fitted)}
    if t_long is not None:
        long_config = config.with_value("closed_loop.t_final", t_long)
        runs["long"] = run_experiment(long_config, out / f"t{t_long:g}", False, True, data,
                                      fitted)
    return runs


def per_state_table(columns: dict[str, list[dict]], keys: list[str]) -> list[str]:
    """Markdown rows: one per initial state, a column per (controller, window)."""
    head = "| initial state | " + " | ".join(f"{name}: {k}" for name in columns for k in keys)
    lines = [head + " |", "|---" * (1 + len(columns) * len(keys)) + "|"]
    n_states = len(next(iter(columns.values())))
    for i in range(n_states):
        state = next(iter(columns.values()))[i].get("initial_state", CSTR_INITIAL_STATES[i])
        cells = [fractions(rows[i][k]) for rows in columns.values() for k in keys]
        lines.append(f"| {tuple(round(v, 3) for v in state)} | " + " | ".join(cells) + " |")
    cells = [fractions(float(np.mean([r[k] for r in rows])))
             for rows in columns.values() for k in keys]
    lines.append("| **average** | " + " | ".join(cells) + " |")
    cells = [fractions(float(np.min([r[k] for r in rows])))
             for rows in columns.values() for k in keys]
    lines.append("| worst | " + " | ".join(cells) + " |")
    return lines


def plot(columns: dict[str, np.ndarray], tau: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(columns), 1, figsize=(10, 2.6 * len(columns)), sharex=True,
                             squeeze=False)
    for ax, (name, y) in zip(axes[:, 0], columns.items()):
        t = np.arange(y.shape[1]) * tau
        ax.plot(t, y[:, :, 0].T, lw=0.7)
        ax.axhline(CSTR_Y_STEADY_OPT, color="k", ls="--", lw=1, label="steady optimum")
        ax.axhline(CSTR_Y_PERIODIC_OPT, color="r", ls=":", lw=1, label="periodic optimum")
        ax.set_ylabel("y = x2")
        ax.set_title(name, fontsize=9)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("time")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_study(out_dir, best: ExperimentConfig, paper: ExperimentConfig, t_long: float = 20.0,
              reference: bool = True, ablation: bool = True, reference_settings=None,
              reference_from: Path | None = None, log=print) -> dict:
    """The whole study; returns what ``study.json`` holds. ``reference_from`` reuses the
    ``reference.json`` of an earlier run (the reference does not depend on the data-driven
    settings, and it is the study's longest part)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    study: dict = {"steady_optimum": CSTR_Y_STEADY_OPT, "periodic_optimum": CSTR_Y_PERIODIC_OPT}
    keys = ["mean_y_2_10", "mean_y_6_10"]
    columns, trajectories = {}, {}
    start = time.perf_counter()
    if reference_from is not None:
        refs = json.loads(Path(reference_from).read_text())
    elif reference:
        names = list(reference_settings or reference_controller.SETTINGS)
        refs = reference_controller.run(names, out / "reference", best.closed_loop.t_final,
                                        settings=reference_settings,
                                        initial_states=best.closed_loop.scenario_states(),
                                        progress=False)
    if reference or reference_from is not None:
        study["reference"] = refs
        for name, summary in refs.items():
            columns[f"perfect model, {name}"] = summary["per_state"]
        log(f"reference done ({time.perf_counter() - start:.0f} s)")
    paper_run = run_data_driven(paper, out / "paper")["short"]
    columns["paper (data)"] = paper_run["per_state"]
    log(f"paper's setting: {paper_run['average']} ({time.perf_counter() - start:.0f} s)")
    best_runs = run_data_driven(best, out / "best", t_long)
    columns["best (data)"] = best_runs["short"]["per_state"]
    log(f"best setting: {best_runs['short']['average']}, {t_long:g} time units: "
        f"{best_runs['long']['average']} ({time.perf_counter() - start:.0f} s)")
    study["paper"] = {k: paper_run[k] for k in ("average", "worst", "per_state", "surrogate")}
    study["best"] = {length: {k: m[k] for k in ("average", "worst", "per_state", "surrogate",
                                                 "data")}
                     for length, m in best_runs.items()}
    for name, path in (("paper (data)", out / "paper"), ("best (data)", out / "best"),
                       (f"best (data), {t_long:g} time units", out / "best" / f"t{t_long:g}")):
        trajectories[name] = np.load(path / "closed_loop.npz")["y"]

    lines = ["# Beyond the steady optimum: the study", "",
             f"Mean y per initial state, as value (fraction of the steady optimum "
             f"{CSTR_Y_STEADY_OPT} / of the periodic optimum {CSTR_Y_PERIODIC_OPT}).", ""]
    lines += per_state_table(columns, keys)
    long_key = f"mean_y_10_{t_long:g}"
    long_rows = best_runs["long"]["per_state"]
    lines += ["", f"Best data-driven setting over {t_long:g} time units, mean y over "
                  f"[10, {t_long:g}]:", ""]
    lines += per_state_table({"best (data)": long_rows}, [long_key])

    if ablation:
        best_metrics = best_runs["short"]
        rows = [("none (the best setting)", "", best_metrics)]
        for lever, (change, changes) in ABLATIONS.items():
            metrics = run_data_driven(with_values(best, changes),
                                      out / "ablation" / lever.replace(" ", "_"))["short"]
            rows.append((lever, change, metrics))
            log(f"ablation {lever}: {metrics['average']} ({time.perf_counter() - start:.0f} s)")
        study["ablation"] = [{"lever": lever, "changed_to": change, "average": m["average"],
                              "worst": m["worst"]} for lever, change, m in rows]
        base = best_metrics["average"]["mean_y_6_10"]
        lines += ["", "Ablation: the best setting with one lever changed at a time, one run "
                      "each, seeds fixed. The last column is the best setting's mean y over "
                      "[6, 10] minus the row's: what the best setting's choice is worth.", "",
                  "| lever | changed to | mean y [6,10] avg (of steady) | worst | "
                  "mean y [2,10] avg | best minus row, [6,10] |",
                  "|---|---|---|---|---|---|"]
        for lever, change, m in rows:
            avg, worst = m["average"], m["worst"]
            gain = "" if not change else f"{base - avg['mean_y_6_10']:+.4f}"
            lines.append(f"| {lever} | {change} | {avg['mean_y_6_10']:.4f} "
                         f"({avg['mean_y_6_10'] / CSTR_Y_STEADY_OPT:.3f}) | "
                         f"{worst['mean_y_6_10']:.4f} | {avg['mean_y_2_10']:.4f} | {gain} |")
    study["seconds"] = time.perf_counter() - start
    (out / "study.md").write_text("\n".join(lines) + "\n")
    (out / "study.json").write_text(json.dumps(study, indent=2, default=float))
    plot(trajectories, 0.02, out / "study.png")
    return study


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/beyond_steady")
    parser.add_argument("--config", default=str(ROOT / "configs" / "beyond_steady.toml"))
    parser.add_argument("--paper-config", default=str(ROOT / "configs" / "paper_dof2.toml"))
    parser.add_argument("--no-reference", action="store_true")
    parser.add_argument("--reference-from", type=Path, default=None,
                        help="reuse the reference.json of an earlier run")
    parser.add_argument("--no-ablation", action="store_true")
    args = parser.parse_args(argv)
    run_study(args.out, load_config(args.config), load_config(args.paper_config),
              reference=not args.no_reference, ablation=not args.no_ablation,
              reference_from=args.reference_from)


if __name__ == "__main__":
    main()
