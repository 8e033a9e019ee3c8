"""Bring your own plant: a chemostat, economic control from data, against the best constant input.

Two cases, each a config run through the pipeline (``jaxmpc.experiment.run_experiment``):

* ``siso`` (``configs/chemostat.toml``): input the dilution rate ``D``, output the biomass
  ``X``; the objective is the biomass productivity ``D X`` (cost ``-mean(u * y)``).
* ``mimo`` (``configs/chemostat_mimo.toml``): inputs ``(D, S_f)`` (dilution rate, feed
  concentration), outputs ``(X, S)``; the objective is the profit ``D (X - 0.1 S_f)`` with a
  soft limit ``X <= 6`` (the oxygen transfer of the vessel), a penalty inside the cost.

What is this script's own: the yardstick. It finds the best *constant* input by a grid
search over the input box on the true plant (same initial states, same window, scored by the
same cost as the learning labels), and compares the closed loop with it. It writes the
pipeline's run to ``<out>/<case>/`` and ``<case>.md`` / ``<case>.json`` / ``<case>.png``.

    python examples/chemostat.py [--case siso|mimo|both] [--out runs/chemostat]
        [--data-seeds 1 2 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc import simulate
from jaxmpc.config import ExperimentConfig, load_config
from jaxmpc.diagnostics import window_key
from jaxmpc.experiment import run_experiment
from jaxmpc.pipeline import Setup, enable_x64, prepare
from jaxmpc.study import data_seed_overrides
from jaxmpc.atomic import save_figure, write_text_atomic
from jaxmpc.cli import parse_changes

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
CASES = {"siso": CONFIGS / "chemostat.toml", "mimo": CONFIGS / "chemostat_mimo.toml"}
#: Grid points per input channel of the constant-input search (MIMO: 41 x 41 inputs).
GRID_POINTS = {"siso": 81, "mimo": 41}


def case_config(name: str, overrides: dict | None = None) -> ExperimentConfig:
    """The shipped config of case ``name`` with ``overrides`` (``{"section.key": value}``)."""
    if name not in CASES:
        raise ValueError(f"case must be one of {sorted(CASES)}; got {name!r}")
    return load_config(CASES[name]).with_values(overrides or {})


def score_window(setup: Setup) -> tuple[int, int]:
    """The sample range ``[start, end)`` scored: the config's last report window."""
    start, end = setup.config.closed_loop.report_windows(setup.spec)[-1]
    tau = setup.plant.tau
    return int(round(start / tau)), int(round(end / tau))


def bound_violation(setup: Setup, y):
    """Per scenario, for ``y: (B, T, n_y)``: the mean violation of the cost's soft output
    bounds over the scored window."""
    start, end = score_window(setup)
    y = jnp.asarray(y)[:, start:end]
    ref = setup.config.cost
    violation = jnp.zeros_like(y)
    if ref.output_lo:
        violation = jnp.maximum(violation, jnp.asarray(ref.output_lo) - y)
    if ref.output_hi:
        violation = jnp.maximum(violation, y - jnp.asarray(ref.output_hi))
    return np.asarray(jnp.sum(violation, axis=-1).mean(axis=1))


def best_constant_input(setup: Setup, x0s, grid_points: int):
    """Grid search over constant inputs on the true plant: the input whose average economic
    value, ``-cost`` over the scored window (the cost that labelled the data, its soft output
    bounds included), over the initial states ``x0s: (B, n_x)`` is best. Returns ``(u,
    value, violation)``."""
    plant = setup.plant
    axes = [np.linspace(lo, hi, grid_points) for lo, hi in zip(plant.u_lo, plant.u_hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, plant.n_u)
    n_steps = score_window(setup)[1]
    x0s = jnp.asarray(x0s)

    @jax.jit
    def mean_value(u_const):  # (n_u,) -> the mean value over the states
        u = jnp.broadcast_to(u_const, (x0s.shape[0], n_steps, plant.n_u))
        y = jax.vmap(lambda x0, u_: simulate(plant, x0, u_)[1])(x0s, u)
        start, end = score_window(setup)
        value = -jax.vmap(setup.cost)(y[:, start:end], u[:, start:end])
        return value.mean()

    scored = np.asarray(jax.lax.map(mean_value, jnp.asarray(grid)))
    best = int(np.argmax(scored))
    u = jnp.broadcast_to(grid[best], (x0s.shape[0], n_steps, plant.n_u))
    y = jax.vmap(lambda x0, u_: simulate(plant, x0, u_)[1])(x0s, u)
    return grid[best], float(scored[best]), float(bound_violation(setup, y).mean())


def run_case(name: str, out_dir: str | Path, overrides: dict | None = None,
             grid_points: int | None = None, progress: bool = True,
             best_constant: tuple | None = None) -> dict:
    """The pipeline's run of case ``name`` (its config with ``overrides``) and the comparison
    with the best constant input; returns the summary dict (also written to JSON).
    ``best_constant``: ``(u, value, violation)`` of an earlier grid search from the same
    initial states, window and cost, reused instead of searched again."""
    enable_x64()
    setup = prepare(case_config(name, overrides))
    out = Path(out_dir)
    metrics = run_experiment(setup, out / name, progress=progress)
    run = np.load(out / name / "closed_loop.npz")
    # The pipeline scores every report window by -cost (metrics' value_<a>_<b>).
    scored = window_key("value", setup.config.closed_loop.report_windows(setup.spec)[-1])
    value = np.array([row[scored] for row in metrics["per_state"]])
    violation = bound_violation(setup, run["y"])
    x0s = np.asarray(metrics["initial_states"])
    start = time.perf_counter()
    u_best, value_best, violation_best = best_constant or best_constant_input(
        setup, x0s, grid_points or GRID_POINTS[name])
    start_t, end_t = (i * setup.plant.tau for i in score_window(setup))
    summary = {
        "case": name,
        "config": metrics["config"],
        "window": [start_t, end_t],
        "initial_states": metrics["initial_states"],
        "surrogate": metrics["surrogate"],
        "closed_loop_value": value.tolist(),
        "closed_loop_violation": violation.tolist(),
        "closed_loop_mean_value": float(value.mean()),
        "closed_loop_worst_value": float(value.min()),
        "best_constant_input": np.asarray(u_best).tolist(),
        "best_constant_value": value_best,
        "best_constant_violation": violation_best,
        "ratio_to_best_constant": float(value.mean() / value_best),
        "final_input_mean": run["u"][:, -50:].mean(axis=(0, 1)).tolist(),
        "plant_status": run["plant_status"].tolist(),
        # Which refits of [iterate] its check runs kept, in order (none without rounds).
        "rounds_kept": [r["kept"] for r in metrics["data"].get("iterate_rounds", ())],
        "timing_s": {**metrics["timing"], "grid_s": time.perf_counter() - start},
    }
    write_text_atomic(out / f"{name}.json", json.dumps(summary, indent=2))
    _write_table(summary, out / f"{name}.md")
    _plot(setup, run, u_best, summary, out / f"{name}.png")
    if progress:
        print(f"[{name}] closed loop {value.mean():.4f} vs best constant input {u_best} "
              f"{value_best:.4f}: ratio {summary['ratio_to_best_constant']:.4f}; wrote {out}")
    return summary


def run_seeds(name: str, out_dir: str | Path, data_seeds, overrides: dict | None = None,
              grid_points: int | None = None, progress: bool = True) -> dict:
    """Case ``name`` on each of ``data_seeds``: every seed site set as a study sets it
    ([`data_seed_overrides`][jaxmpc.study.data_seed_overrides]), the config's own initial
    states, the best constant input searched once (it depends on the states, not on the
    data). Each seed's run goes to ``<out>/seed_<s>/``; returns the summary over the seeds
    (also written to ``<out>/<name>_seeds.json``)."""
    out, config = Path(out_dir), case_config(name, overrides)
    runs, best = [], None
    for seed in data_seeds:
        summary = run_case(name, out / f"seed_{seed}",
                           {**(overrides or {}), **data_seed_overrides(config, seed)},
                           grid_points, progress, best)
        best = best or (np.asarray(summary["best_constant_input"]),
                        summary["best_constant_value"], summary["best_constant_violation"])
        if runs and summary["initial_states"] != runs[0]["initial_states"]:
            raise RuntimeError("the seeds' runs started from different initial states")
        runs.append(summary)
    value_best = best[1]
    seeds = {
        "case": name,
        "config": runs[0]["config"],
        "window": runs[0]["window"],
        "initial_states": runs[0]["initial_states"],
        "best_constant_input": best[0].tolist(),
        "best_constant_value": value_best,
        "per_seed": [{"data_seed": seed, "ratio_to_best_constant": run["ratio_to_best_constant"],
                      "mean_value": run["closed_loop_mean_value"],
                      "worst_scenario_ratio": run["closed_loop_worst_value"] / value_best,
                      "test_mae": run["surrogate"].get("test_mae"),
                      "rounds_kept": run["rounds_kept"]}
                     for seed, run in zip(data_seeds, runs)],
    }
    ratios = [row["ratio_to_best_constant"] for row in seeds["per_seed"]]
    seeds.update(mean_ratio=float(np.mean(ratios)), worst_seed_ratio=min(ratios),
                 worst_scenario_ratio=min(r["worst_scenario_ratio"] for r in seeds["per_seed"]))
    write_text_atomic(out / f"{name}_seeds.json", json.dumps(seeds, indent=2))
    return seeds


def _write_table(summary: dict, path: Path) -> None:
    start, end = summary["window"]
    rows = [f"{summary['config']['name']}: mean economic value (-cost) over [{start:g}, "
            f"{end:g}]", "",
            "| initial state | closed loop (data-driven) | mean bound violation |",
            "|---|---|---|"]
    for x0, v, w in zip(summary["initial_states"], summary["closed_loop_value"],
                        summary["closed_loop_violation"]):
        rows.append(f"| ({', '.join(f'{c:g}' for c in x0)}) | {v:.4f} | {w:.4f} |")
    best = ", ".join(f"{c:.3f}" for c in summary["best_constant_input"])
    rows += [f"| **average** | **{summary['closed_loop_mean_value']:.4f}** | "
             f"{np.mean(summary['closed_loop_violation']):.4f} |",
             f"| best constant input ({best}), grid search on the true plant | "
             f"{summary['best_constant_value']:.4f} | {summary['best_constant_violation']:.4f} |",
             f"| ratio closed loop / best constant | {summary['ratio_to_best_constant']:.4f} | |"]
    write_text_atomic(path, "\n".join(rows) + "\n")


def _plot(setup: Setup, run, u_best, summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plant = setup.plant
    y, u = run["y"], run["u"]
    t = np.arange(y.shape[1]) * plant.tau
    n_rows = plant.n_y + plant.n_u
    fig, axes = plt.subplots(n_rows, 1, figsize=(8, 2.2 * n_rows), sharex=True)
    y_names, u_names = ["X (biomass)", "S (substrate)"], ["D (dilution rate)", "S_f (feed)"]
    for i in range(plant.n_y):
        axes[i].plot(t, y[:, :, i].T, lw=1)
        axes[i].set_ylabel(y_names[i])
        hi = setup.config.cost.output_hi
        if hi and np.isfinite(hi[i]):
            axes[i].axhline(hi[i], color="k", ls=":", lw=1, label="soft limit")
            axes[i].legend(loc="upper right")
    for j in range(plant.n_u):
        ax = axes[plant.n_y + j]
        ax.step(t, u[:, :, j].T, where="post", lw=1)
        ax.axhline(u_best[j], color="k", ls="--", lw=1, label="best constant input")
        ax.set_ylabel(u_names[j])
        ax.legend(loc="upper right")
    for ax in axes:
        ax.axvline(summary["window"][0], color="grey", lw=0.5)
        ax.axvline(setup.config.features.horizon * plant.tau, color="grey", ls=":", lw=0.5)
    axes[-1].set_xlabel("time")
    axes[0].set_title(f"{summary['config']['name']}: closed loop vs the best constant input "
                      f"(ratio {summary['ratio_to_best_constant']:.4f})", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=["siso", "mimo", "both"], default="both")
    parser.add_argument("--out", default="runs/chemostat")
    parser.add_argument("--data-seeds", type=int, nargs="+", default=None,
                        help="run each case on these data seeds (every seed site set as a "
                             "study sets it) and write <case>_seeds.json over them")
    parser.add_argument("--artifact", type=Path, default=None,
                        help="with --data-seeds and one case: also write its summary over the "
                             "seeds here, with this command line")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override one key of the case's config (repeatable), as "
                             "`jaxmpc run --set`, e.g. iterate.rounds=3")
    args = parser.parse_args(argv)
    try:  # every override judged against each case's config before any run
        overrides = parse_changes(args.set)
        names = list(CASES) if args.case == "both" else [args.case]
        for name in names:
            case_config(name, overrides)
    except ValueError as error:
        parser.error(str(error))
    if args.artifact is not None and (args.data_seeds is None or args.case == "both"):
        parser.error("--artifact needs --data-seeds and one --case")
    if args.data_seeds is not None and len(set(args.data_seeds)) != len(args.data_seeds):
        parser.error(f"--data-seeds: each seed once; got {args.data_seeds}")
    for name in names:
        if args.data_seeds is None:
            run_case(name, args.out, overrides)
        else:
            seeds = run_seeds(name, Path(args.out) / name, args.data_seeds, overrides)
            if args.artifact is not None:
                command = " ".join(["python examples/chemostat.py", *(argv if argv is not None
                                                                     else sys.argv[1:])])
                write_text_atomic(args.artifact, json.dumps({"command": command, **seeds},
                                                            indent=2))


if __name__ == "__main__":
    main()
