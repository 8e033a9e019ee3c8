"""Bring your own plant: a chemostat, economic control from data, against the best constant input.

Two cases, both through the public API only (no config file, no CSTR anywhere):

* ``siso``: input the dilution rate ``D``, output the biomass ``X``; the objective is the
  biomass productivity ``D X`` (cost ``-mean(u * y)`` over the horizon).
* ``mimo``: inputs ``(D, S_f)`` (dilution rate, feed concentration), outputs ``(X, S)``; the
  objective is the profit ``D (X - price * S_f)`` with a soft limit ``X <= 6`` (the oxygen
  transfer of the vessel), a penalty inside the learned cost.

For each case the script excites the plant, learns the cost with the paper's forest, closes
the loop from six initial states in one batched run, and compares with the best *constant*
input found by a grid search over the box on the true plant (same initial states, same
window). It writes ``<case>.md`` / ``<case>.json`` and ``<case>.png``.

    python examples/chemostat.py [--case siso|mimo|both] [--out runs/chemostat]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc import (
    ControllerSettings,
    batched_closed_loop,
    build_learning_set,
    check_cost,
    fit_forest,
    forest_predict,
    forest_to_jax,
    InputProfile,
    MomentFeatures,
    Search,
    make_controller,
    random_piecewise_constant,
    simulate,
    with_output_bounds,
)
from jaxmpc.diagnostics import fit_metrics
from jaxmpc.learning_set import train_test_split
from jaxmpc.plant import Plant
from jaxmpc.plants.chemostat import CHEMOSTAT_INITIAL_STATES, chemostat

FEED_PRICE = 0.1  # value of a unit of feed substrate relative to a unit of biomass
BIOMASS_LIMIT = 6.0  # soft upper limit on X in the MIMO case (oxygen transfer)
LIMIT_WEIGHT = 1.0  # its penalty weight, in the learned cost and in the score alike


@dataclasses.dataclass(frozen=True)
class Study:
    """Sizes of one run (static); the defaults are the shipped study."""

    n_samples: int = 30_000  # learning record (3000 time units)
    max_duration: int = 60  # longest excitation segment (samples)
    horizon: int = 50  # N (5 time units)
    knots: tuple = (0, 49)  # a ramp over the whole horizon: the applied first knot matters
    n_starts: int = 1
    n_iterations: int = 30
    n_estimators: int = 100
    max_leaf_nodes: int = 1200
    spread_weight: float = 0.0  # forest prediction = mean + spread_weight * std over trees
    t_final: float = 40.0
    t_score: float = 15.0  # score = mean rate over [t_score, t_final]
    grid_points: int = 81  # per input channel
    seed: int = 0


#: The shipped study of each case: the MIMO search has four knot values, so a larger budget
#: (the paper's setting B) and a coarser grid (41 x 41 constant inputs).
STUDIES = {"siso": Study(), "mimo": Study(n_starts=3, n_iterations=50, grid_points=41)}


class Case(NamedTuple):
    name: str
    plant: Plant
    cost: Callable  # horizon cost on (y_future (N, n_y), u_future (N, n_u)), for learning
    rate: Callable  # economic rate per sample, (y (T, n_y), u (T, n_u)) -> (T,): what is scored
    limit_weight: float  # weight of the soft limit X <= BIOMASS_LIMIT (0: no limit)
    description: str


def productivity(y, u):
    """Biomass productivity ``D X`` per sample."""
    return u[..., 0] * y[..., 0]


def profit(y, u):
    """``D (X - price S_f)`` per sample (biomass sold, substrate bought)."""
    return u[..., 0] * (y[..., 0] - FEED_PRICE * u[..., 1])


def make_case(name: str) -> Case:
    if name == "siso":
        return Case(name, chemostat(), lambda yf, uf: -jnp.mean(productivity(yf, uf)),
                    productivity, 0.0, "chemostat, u = D, y = X, maximise D X")
    if name == "mimo":
        cost = with_output_bounds(lambda yf, uf: -jnp.mean(profit(yf, uf)),
                                  hi=(BIOMASS_LIMIT, np.inf), weight=LIMIT_WEIGHT)
        return Case(name, chemostat(feed_input=True), cost, profit, LIMIT_WEIGHT,
                    f"chemostat, u = (D, S_f), y = (X, S), maximise D (X - {FEED_PRICE} S_f), "
                    f"soft X <= {BIOMASS_LIMIT}")
    raise ValueError(f"case must be 'siso' or 'mimo'; got {name!r}")


def score(case: Case, y, u, study: Study):
    """Per scenario over ``[t_score, t_final)``, for ``y: (B, T, n_y)``, ``u: (B, T, n_u)``:
    the economic rate minus the soft limit's penalty (what the cost asks for), and the mean
    violation of the limit ``max(0, X - limit)``."""
    start = int(round(study.t_score / case.plant.tau))
    rate = np.asarray(case.rate(y[:, start:], u[:, start:]))
    excess = np.maximum(np.asarray(y)[:, start:, 0] - BIOMASS_LIMIT, 0.0)
    if case.limit_weight == 0:
        excess = np.zeros_like(excess)
    return (rate - case.limit_weight * excess**2).mean(axis=1), excess.mean(axis=1)


def best_constant_input(case: Case, x0s, study: Study):
    """Grid search over constant inputs on the true plant: the input whose average score over
    the initial states is best (MIMO: with the same soft limit as the cost)."""
    plant = case.plant
    axes = [np.linspace(lo, hi, study.grid_points) for lo, hi in zip(plant.u_lo, plant.u_hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, plant.n_u)
    n_steps = int(round(study.t_final / plant.tau))

    @jax.jit
    def outputs(u_chunk):  # (G, n_u) constant inputs -> y (G, B, T, n_y)
        def one(u_const):
            u = jnp.broadcast_to(u_const, (n_steps, plant.n_u))
            return jax.vmap(lambda x0: simulate(plant, x0, u)[1])(x0s)

        return jax.vmap(one)(u_chunk)

    values, violations = [], []
    chunk = 64
    padded = np.concatenate([grid, np.repeat(grid[-1:], (-len(grid)) % chunk, axis=0)])
    for a in range(0, len(padded), chunk):
        u_chunk = padded[a:a + chunk]
        y = np.asarray(outputs(jnp.asarray(u_chunk)))
        for u_const, y_const in zip(u_chunk, y):
            rate, violation = score(case, y_const,
                                    np.broadcast_to(u_const, y_const.shape[:2] + (plant.n_u,)),
                                    study)
            values.append(rate.mean())
            violations.append(violation.mean())
    values, violations = np.array(values[:len(grid)]), np.array(violations[:len(grid)])
    best = int(np.argmax(values))
    return grid[best], float(values[best]), float(violations[best])


def run_case(name: str, out_dir: str | Path, study: Study | None = None, progress: bool = True):
    """The whole study for one case (``study`` defaults to ``STUDIES[name]``); returns the
    summary dict (also written to JSON)."""
    study = STUDIES[name] if study is None else study
    jax.config.update("jax_enable_x64", True)
    log = print if progress else (lambda *a, **k: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    case = make_case(name)
    plant = case.plant
    key_excite, key_warm, key_search = jax.random.split(jax.random.PRNGKey(study.seed), 3)
    x0s = jnp.asarray(plant.check_state(CHEMOSTAT_INITIAL_STATES, "initial_states"))
    plant.check(x0s[0])
    check_cost(case.cost, study.horizon, plant.n_y, plant.n_u)

    # 1. Excite the plant and record (y, u): the only thing the controller will know of it.
    timings = {}
    start = time.perf_counter()
    u_rec = random_piecewise_constant(key_excite, study.n_samples, plant.u_lo, plant.u_hi, 1,
                                      study.max_duration)
    _, y_rec, status = jax.jit(lambda x, u: simulate(plant, x, u))(x0s[2], u_rec)
    if int(status) != 0:
        raise RuntimeError("plant solve failed during the excitation")
    timings["simulate_s"] = time.perf_counter() - start

    # 2. Learn the horizon cost from moment features (66/33 split for the fit diagnostics).
    start = time.perf_counter()
    data = build_learning_set(y_rec, u_rec, study.horizon, case.cost)
    train, test = train_test_split(len(data.labels), 0.33, study.seed)
    forest = fit_forest(data.features[train], data.labels[train],
                        n_estimators=study.n_estimators, max_leaf_nodes=study.max_leaf_nodes,
                        seed=study.seed)
    params = forest_to_jax(forest, spread_weight=study.spread_weight)
    fit = fit_metrics(data.labels[test], forest.predict(data.features[test]))
    timings["learn_s"] = time.perf_counter() - start
    log(f"[{name}] {len(data.labels)} windows, forest test MAE {fit['mae']:.3e}, "
        f"R2 {fit['r2']:.4f}")

    # 3. Close the loop from every initial state in one batched, jit-compiled run.
    settings = ControllerSettings(MomentFeatures(study.horizon),
                                  InputProfile(study.horizon, tuple(study.knots)),
                                  Search(n_starts=study.n_starts,
                                         n_iterations=study.n_iterations))
    controller = make_controller(settings, forest_predict, plant.u_lo, plant.u_hi, plant.n_y)
    n_steps = int(round(study.t_final / plant.tau))
    warm_keys = jax.random.split(key_warm, x0s.shape[0])
    warmup = jnp.stack([random_piecewise_constant(k, study.horizon, plant.u_lo, plant.u_hi, 1,
                                                  study.max_duration) for k in warm_keys])
    run = batched_closed_loop(plant, controller, n_steps, cost=case.cost)
    start = time.perf_counter()
    result = jax.block_until_ready(
        run(params, x0s, warmup, jax.random.split(key_search, x0s.shape[0])))
    timings["closed_loop_s"] = time.perf_counter() - start
    y, u = np.asarray(result.y), np.asarray(result.u)
    rate, violation = score(case, y, u, study)

    # 4. The yardstick: the best constant input on the true plant.
    start = time.perf_counter()
    u_best, rate_best, violation_best = best_constant_input(case, x0s, study)
    timings["grid_s"] = time.perf_counter() - start
    summary = {
        "case": name,
        "description": case.description,
        "study": dataclasses.asdict(study),
        "fit": fit,
        "initial_states": np.asarray(x0s).tolist(),
        "closed_loop_rate": rate.tolist(),
        "closed_loop_violation": violation.tolist(),
        "closed_loop_mean_rate": float(rate.mean()),
        "best_constant_input": u_best.tolist(),
        "best_constant_rate": rate_best,
        "best_constant_violation": violation_best,
        "ratio_to_best_constant": float(rate.mean() / rate_best),
        "final_input_mean": u[:, -50:].mean(axis=(0, 1)).tolist(),
        "plant_status": np.asarray(result.plant_status).tolist(),
        "timing_s": timings,
    }
    (out / f"{name}.json").write_text(json.dumps(summary, indent=2))
    _write_table(summary, out / f"{name}.md")
    _plot(case, result, u_best, study, out / f"{name}.png")
    log(f"[{name}] closed loop {rate.mean():.4f} vs best constant input {u_best} "
        f"{rate_best:.4f}: ratio {summary['ratio_to_best_constant']:.4f}; wrote {out}")
    return summary


def _write_table(summary: dict, path: Path) -> None:
    rows = [f"{summary['description']}; mean rate over [{summary['study']['t_score']:g}, "
            f"{summary['study']['t_final']:g}]", "",
            "| initial state | closed loop (data-driven) | mean limit violation |",
            "|---|---|---|"]
    for x0, r, v in zip(summary["initial_states"], summary["closed_loop_rate"],
                        summary["closed_loop_violation"]):
        rows.append(f"| ({', '.join(f'{c:g}' for c in x0)}) | {r:.4f} | {v:.4f} |")
    best = ", ".join(f"{c:.3f}" for c in summary["best_constant_input"])
    rows += [f"| **average** | **{summary['closed_loop_mean_rate']:.4f}** | "
             f"{np.mean(summary['closed_loop_violation']):.4f} |",
             f"| best constant input ({best}), grid search on the true plant | "
             f"{summary['best_constant_rate']:.4f} | {summary['best_constant_violation']:.4f} |",
             f"| ratio closed loop / best constant | {summary['ratio_to_best_constant']:.4f} | |"]
    path.write_text("\n".join(rows) + "\n")


def _plot(case: Case, result, u_best, study: Study, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plant = case.plant
    y, u = np.asarray(result.y), np.asarray(result.u)
    t = np.arange(y.shape[1]) * plant.tau
    n_rows = plant.n_y + plant.n_u
    fig, axes = plt.subplots(n_rows, 1, figsize=(8, 2.2 * n_rows), sharex=True)
    y_names = ["X (biomass)", "S (substrate)"]
    u_names = ["D (dilution rate)", "S_f (feed)"]
    for i in range(plant.n_y):
        axes[i].plot(t, y[:, :, i].T, lw=1)
        axes[i].set_ylabel(y_names[i])
    if case.name == "mimo":
        axes[0].axhline(BIOMASS_LIMIT, color="k", ls=":", lw=1, label="soft limit")
        axes[0].legend(loc="upper right")
    for j in range(plant.n_u):
        ax = axes[plant.n_y + j]
        ax.step(t, u[:, :, j].T, where="post", lw=1)
        ax.axhline(u_best[j], color="k", ls="--", lw=1, label="best constant input")
        ax.set_ylabel(u_names[j])
        ax.legend(loc="upper right")
    for ax in axes:
        ax.axvline(study.t_score, color="grey", lw=0.5)
        ax.axvline(study.horizon * plant.tau, color="grey", ls=":", lw=0.5)
    axes[-1].set_xlabel("time")
    axes[0].set_title(case.description, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=["siso", "mimo", "both"], default="both")
    parser.add_argument("--out", default="runs/chemostat")
    args = parser.parse_args(argv)
    for name in (["siso", "mimo"] if args.case == "both" else [args.case]):
        run_case(name, args.out)


if __name__ == "__main__":
    main()
