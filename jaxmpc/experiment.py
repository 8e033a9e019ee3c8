"""The paper's experiment end to end: excite, learn, fit, close the loop, report.

This is the top layer: it reads configs, shows progress, times phases and writes files.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxmpc.closed_loop import (
    ClosedLoopResult,
    Guard,
    batched_closed_loop,
    failed_scenarios,
    run_in_chunks,
)
from jaxmpc.config import ExperimentConfig
from jaxmpc.controller import Controller, make_controller
from jaxmpc.costs import economic_cost
from jaxmpc.diagnostics import fit_metrics, window_means
from jaxmpc.excitation import n_segments_used, random_piecewise_constant, random_pulse_train
from jaxmpc.learning_set import LearningSet, build_learning_set, train_test_split
from jaxmpc.plant import PLANT_OK, Plant, check_rk4_stability, simulate
from jaxmpc.plants.cstr import CSTR_Y_PERIODIC_OPT, CSTR_Y_STEADY_OPT, bailey_cstr
from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
from jaxmpc.surrogates.mlp import check_mlp_params, fit_mlp, mlp_predict


def enable_x64() -> None:
    """Experiments run in float64: the stiff plant solve needs it at the default tolerances."""
    jax.config.update("jax_enable_x64", True)


def make_plant(config: ExperimentConfig) -> Plant:
    pc = config.plant
    return bailey_cstr(integrator=pc.integrator, rtol=pc.rtol, atol=pc.atol)


def generate_learning_data(plant: Plant, config: ExperimentConfig, n_chunks: int = 10,
                           progress: bool = True):
    """The excitation of ``config`` (random segments or a random pulse train) and the open-loop
    response, ``(y, u)``.

    Simulated in ``n_chunks`` scans (same numbers as one scan) so that a progress bar can move.
    """
    ex = config.excitation
    x0 = plant.check_state(ex.x0, "excitation.x0")[0]
    plant.check(x0)
    key = jax.random.PRNGKey(ex.seed)
    if ex.kind == "pulses":
        u = random_pulse_train(key, ex.n_samples, plant.u_lo, plant.u_hi, ex.min_duration,
                               ex.max_duration, ex.pulse_min_width, ex.pulse_max_width,
                               ex.bound_probability)
    else:
        u = random_piecewise_constant(key, ex.n_samples, plant.u_lo, plant.u_hi,
                                      ex.min_duration, ex.max_duration, ex.bound_probability)
    run_chunk = jax.jit(lambda x, uc: simulate(plant, x, uc))
    bounds = np.linspace(0, ex.n_samples, n_chunks + 1).astype(int)
    x = jnp.asarray(x0)
    ys = []
    for a, b in tqdm(list(zip(bounds[:-1], bounds[1:])), desc="simulate excitation",
                     disable=not progress):
        xs, y_chunk, status = run_chunk(x, u[a:b])
        if int(status) != PLANT_OK:
            raise RuntimeError(f"plant solve failed during the excitation (samples {a}-{b})")
        x = xs[-1]
        ys.append(np.asarray(y_chunk))
    return np.concatenate(ys), np.asarray(u)


class FittedSurrogate(NamedTuple):
    kind: str
    predict: Callable  # predict(params, features) -> scalar
    params: Any  # ForestParams or MLPParams
    reference: Any  # the scikit-learn model for a forest, None for an MLP
    test_true: np.ndarray
    test_predicted: np.ndarray  # by the JAX surrogate (a forest's plain mean)
    metrics: dict
    fit_s: float


def fit_surrogate(learning_set: LearningSet, config: ExperimentConfig,
                  progress: bool = False) -> FittedSurrogate:
    """Fit on the train split, convert / check, evaluate on the test split (66/33 default)."""
    lrn, sc = config.learning, config.surrogate
    train, test = train_test_split(len(learning_set.labels), lrn.test_fraction, lrn.split_seed)
    x_train, y_train = learning_set.features[train], learning_set.labels[train]
    start = time.perf_counter()
    if sc.kind == "forest":
        reference = fit_forest(x_train, y_train, n_estimators=sc.n_estimators,
                               max_leaf_nodes=sc.max_leaf_nodes, n_clusters=sc.n_clusters,
                               seed=sc.seed)
        params = forest_to_jax(reference, sc.spread_weight)
        predict = forest_predict
        # Diagnostics are of the mean prediction (scikit-learn's for a forest), whatever the weight.
        diagnostic_params = params._replace(spread_weight=jnp.zeros_like(params.spread_weight))
    else:
        reference = None
        params = fit_mlp(x_train, y_train, sc.mlp_settings(), progress=progress).params
        check_mlp_params(params, learning_set.features.shape[1])
        predict = mlp_predict
        diagnostic_params = params._replace(spread_weight=jnp.zeros_like(params.spread_weight))
    fit_s = time.perf_counter() - start
    predict_rows = jax.jit(jax.vmap(lambda f: predict(diagnostic_params, f)))
    predicted = np.asarray(predict_rows(jnp.asarray(learning_set.features[test])))
    true = learning_set.labels[test]
    return FittedSurrogate(sc.kind, predict, params, reference, true, predicted,
                           fit_metrics(true, predicted), fit_s)


class Scenarios(NamedTuple):
    """The closed-loop scenarios of a config: ``S`` initial states times the seeds."""

    x0s: jax.Array  # (B, n_x), B = S * n_seeds, seed-major
    warmup: jax.Array  # (B, N, n_u)
    keys: jax.Array  # (B,) search keys
    seeds: np.ndarray  # (B,) the seed of each scenario

    @property
    def initial_states(self) -> list[list[float]]:
        return np.asarray(self.x0s).tolist()


def closed_loop_inputs(plant: Plant, config: ExperimentConfig) -> Scenarios:
    """Initial states ``(B, n_x)``, warm-up inputs ``(B, N, n_u)`` and search keys ``(B,)``:
    every initial state of the config once per seed (one seed: the states in order)."""
    states = plant.check_state(config.closed_loop.scenario_states(), "closed_loop.initial_states")
    ex, n = config.excitation, states.shape[0]
    x0s, warmups, search, seeds = [], [], [], []
    for seed in config.closed_loop.scenario_seeds():
        keys = jax.random.split(jax.random.PRNGKey(seed), 2 * n)
        warmup_keys = keys[:n]
        draw = jax.jit(jax.vmap(lambda k: random_piecewise_constant(
            k, config.learning.horizon, plant.u_lo, plant.u_hi, ex.min_duration,
            ex.max_duration)))
        x0s.append(states)
        warmups.append(draw(warmup_keys))
        search.append(keys[n:])
        seeds.append(np.full(n, seed))
    return Scenarios(jnp.asarray(np.concatenate(x0s)), jnp.concatenate(warmups),
                     jnp.concatenate(search), np.concatenate(seeds))


def make_guard(config: ExperimentConfig, plant: Plant, training_features) -> Guard:
    """The trust guard of ``config`` over the training features' range."""
    gc = config.guard
    fallback = None if len(gc.fallback) == 0 else np.asarray(gc.fallback)
    return Guard.from_features(training_features, gc.drift_threshold, fallback, plant.n_u)


def run_closed_loop(plant: Plant, controller: Controller, params, config: ExperimentConfig,
                    guard: Guard | None = None, progress: bool = False,
                    scenarios: Scenarios | None = None):
    """Compile and run the batched closed loop over all scenarios (in chunks of
    ``closed_loop.chunk_size`` if set, sharded over all JAX devices); returns
    ``(result, compile_s, run_s)`` with NumPy arrays."""
    n_steps = int(round(config.closed_loop.t_final / plant.tau))
    if scenarios is None:
        scenarios = closed_loop_inputs(plant, config)
    x0s, warmup, keys = scenarios.x0s, scenarios.warmup, scenarios.keys
    check_rk4_stability(plant, x0s)  # warns only for the paper's RK4 discretisation
    run = batched_closed_loop(plant, controller, n_steps,
                              cost=economic_cost(config.learning.alpha))
    chunk = config.closed_loop.chunk_size or x0s.shape[0]
    chunk = min(chunk, x0s.shape[0])
    start = time.perf_counter()
    compiled = run.compile(params, x0s[:chunk], warmup[:chunk], keys[:chunk], guard)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    result = run_in_chunks(compiled, params, x0s, warmup, keys, guard, chunk, progress)
    return result, compile_s, time.perf_counter() - start


def metric_windows(t_final: float) -> list[tuple[float, float]]:
    """[2, 10] and [6, 10] (the paper's), plus [10, 20] for long runs."""
    windows = [(2.0, min(10.0, t_final)), (6.0, min(10.0, t_final))]
    if t_final >= 20.0:
        windows.append((10.0, 20.0))
    windows = [(a, b) for a, b in windows if b > a]
    return windows or [(0.0, t_final)]  # short runs: the whole run


def summarise(result: ClosedLoopResult, plant: Plant, config: ExperimentConfig,
              fitted: FittedSurrogate, timing: dict, data_info: dict,
              scenarios: Scenarios) -> dict:
    per_state = window_means(result.y, plant.tau, metric_windows(config.closed_loop.t_final))
    horizon = config.learning.horizon
    n_control_steps = result.y.shape[1] - horizon
    failures = failed_scenarios(result, scenarios.initial_states)
    failed = {f["scenario"] for f in failures}
    for i, row in enumerate(per_state):
        row["initial_state"] = scenarios.initial_states[i]
        row["seed"] = int(scenarios.seeds[i])
        row["mean_evals_per_step"] = float(result.n_evals[i, horizon:].mean())
        row["solver_failures"] = int(np.count_nonzero(result.solver_status[i]))
        row["plant_status"] = int(result.plant_status[i])
        row["guarded_steps"] = int(np.count_nonzero(result.guarded[i]))
        row["max_drift"] = float(np.max(result.drift[i]))
        gap = result.predicted_cost[i] - result.realised_cost[i]
        row["mean_abs_cost_gap"] = (float(np.nanmean(np.abs(gap))) if np.any(np.isfinite(gap))
                                    else None)
        row["failed"] = i in failed
    keys = [k for k in per_state[0] if k.startswith("mean_y_")]
    kept = [row for row in per_state if not row["failed"]] or per_state
    averages = {k: float(np.mean([row[k] for row in kept])) for k in keys}
    worst = {k: float(np.min([row[k] for row in kept])) for k in keys}
    gaps = [row["mean_abs_cost_gap"] for row in kept if row["mean_abs_cost_gap"] is not None]
    return {
        "name": config.name,
        "initial_states": scenarios.initial_states,
        "n_scenarios": len(per_state),
        "per_state": per_state,
        "failed_scenarios": failures,
        "guarded_steps": int(sum(row["guarded_steps"] for row in per_state)),
        "mean_abs_cost_gap": float(np.mean(gaps)) if gaps else None,
        "average": averages,
        "worst": worst,
        "y_steady_opt": CSTR_Y_STEADY_OPT,
        "y_periodic_opt": CSTR_Y_PERIODIC_OPT,
        "fraction_of_steady_opt": {k: v / CSTR_Y_STEADY_OPT for k, v in averages.items()},
        "surrogate": {
            "kind": config.surrogate.kind,
            "test_mae": fitted.metrics["mae"],
            "test_r2": fitted.metrics["r2"],
            **{f"test_{k}": v for k, v in fitted.metrics.items() if k not in ("mae", "r2")},
            **({"depth": fitted.params.depth} if fitted.kind == "forest" else {}),
        },
        "data": data_info,
        "timing": {
            **timing,
            "closed_loop_s_per_step": timing["closed_loop_s"] / n_control_steps,
        },
        "config": config.to_dict(),
    }


class LearningData(NamedTuple):
    """The open-loop record and its learning set, with how long each took."""

    y: np.ndarray
    u: np.ndarray
    learning_set: LearningSet
    simulate_s: float
    features_s: float
    rounds: tuple = ()  # one dict per round of iterative learning (see iterate_learning)

    def info(self) -> dict:
        return {"n_samples": int(self.y.shape[0]), "n_segments": n_segments_used(self.u),
                "n_windows": int(self.learning_set.features.shape[0]),
                "iterate_rounds": list(self.rounds)}


def prepare_learning_data(plant: Plant, config: ExperimentConfig,
                          progress: bool = True) -> LearningData:
    """Excite the plant and build the learning set (features and labels) for ``config``."""
    lrn = config.learning
    start = time.perf_counter()
    y, u = generate_learning_data(plant, config, progress=progress)
    simulate_s = time.perf_counter() - start
    start = time.perf_counter()
    learning_set = build_learning_set(y, u, lrn.horizon, economic_cost(lrn.alpha),
                                      lrn.n_moments, lrn.smoothing, lrn.stride,
                                      n_subwindows=lrn.n_subwindows)
    return LearningData(y, u, learning_set, simulate_s, time.perf_counter() - start)


def closed_loop_windows(result: ClosedLoopResult, config: ExperimentConfig) -> LearningSet:
    """The learning-set windows of recorded closed-loop runs (warm-up included), one
    trajectory at a time so that no window straddles two scenarios; failed plant solves are
    left out."""
    lrn = config.learning
    sets = [build_learning_set(y, u, lrn.horizon, economic_cost(lrn.alpha), lrn.n_moments,
                               lrn.smoothing, lrn.stride, n_subwindows=lrn.n_subwindows)
            for y, u, status in zip(result.y, result.u, result.plant_status)
            if int(status) == PLANT_OK]
    return LearningSet(*(np.concatenate(parts) for parts in zip(*sets)))


def iterate_learning(plant: Plant, config: ExperimentConfig, data: LearningData,
                     fitted: FittedSurrogate, progress: bool = True):
    """``config.iterate.rounds`` rounds of: closed loop with the current surrogate from the
    round's random states, its windows added to the learning set, refit (same seeds).
    Returns ``(data, fitted)``: the augmented learning set (``data.rounds`` says what each
    round ran and added) and the last fit."""
    log = print if progress else (lambda *a, **k: None)
    learning_set, rounds = data.learning_set, []
    # Refits change the parameters only, not the surrogate's predict function: one controller.
    controller = make_controller(config.controller_settings(), fitted.predict,
                                 plant.u_lo, plant.u_hi, plant.n_y)
    for r in range(config.iterate.rounds):
        collect = dataclasses.replace(config, closed_loop=config.iterate.collection(r))
        result, _, run_s = run_closed_loop(plant, controller, fitted.params, collect)
        added = closed_loop_windows(result, config)
        learning_set = LearningSet(*(np.concatenate([a, b])
                                     for a, b in zip(learning_set, added)))
        windows = metric_windows(collect.closed_loop.t_final)
        collected = window_means(result.y, plant.tau, windows)
        mean_y = {k: float(np.mean([row[k] for row in collected])) for k in collected[0]}
        fitted = fit_surrogate(learning_set, config, progress=progress)
        rounds.append({"round": r + 1, "collection_mean_y": mean_y,
                       "windows_added": int(added.labels.size), "closed_loop_s": run_s,
                       "refit_s": fitted.fit_s, "test_mae": fitted.metrics["mae"]})
        log(f"iterate round {r + 1}: collection mean y {mean_y}, "
            f"+{added.labels.size} windows, refit test MAE {fitted.metrics['mae']:.3e}")
    return data._replace(learning_set=learning_set, rounds=tuple(rounds)), fitted


def learn_surrogate(plant: Plant, config: ExperimentConfig, data: LearningData,
                    progress: bool = True):
    """Fit the surrogate on ``data`` and, if ``[iterate]`` asks, refine it by iterative
    learning; returns ``(data, fitted)``."""
    fitted = fit_surrogate(data.learning_set, config, progress=progress)
    if config.iterate.rounds:
        data, fitted = iterate_learning(plant, config, data, fitted, progress)
    return data, fitted


def run_experiment(config: ExperimentConfig, out_dir: str | Path, progress: bool = True,
                   plots: bool = True, data: LearningData | None = None,
                   fitted: FittedSurrogate | None = None) -> dict:
    """Run the whole pipeline for ``config`` and write ``metrics.json`` and figures to
    ``out_dir``. ``data`` reuses a learning record made for the same plant, excitation and
    learning settings, ``fitted`` a surrogate fitted on it with the same surrogate settings
    (as the surrogate comparison does). Returns the metrics dict (``"fitted"`` not included)."""
    from jaxmpc import plots as figures  # matplotlib only where figures are made

    enable_x64()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = print if progress else (lambda *a, **k: None)
    plant = make_plant(config)
    if data is None:
        data = prepare_learning_data(plant, config, progress=progress)
    y, u, learning_set = data.y, data.u, data.learning_set
    log(f"learning set: {learning_set.features.shape[0]} windows x "
        f"{learning_set.features.shape[1]} features")

    sc = config.surrogate
    log(f"fitting {sc.kind} "
        + (f"({sc.n_estimators} trees, {sc.max_leaf_nodes} leaves) ..." if sc.kind == "forest"
           else f"(widths {tuple(sc.widths)}, {sc.activation}, {sc.n_members} members) ..."))
    if fitted is None:
        data, fitted = learn_surrogate(plant, config, data, progress)
        learning_set = data.learning_set
    log(f"test MAE {fitted.metrics['mae']:.3e}, R2 {fitted.metrics['r2']:.4f}, "
        f"fit {fitted.fit_s:.1f} s")

    controller = make_controller(config.controller_settings(), fitted.predict,
                                 plant.u_lo, plant.u_hi, plant.n_y)
    scenarios = closed_loop_inputs(plant, config)
    log(f"closed loop: {scenarios.x0s.shape[0]} scenarios x {config.closed_loop.t_final} time "
        f"units on {jax.device_count()} device(s) (compiling, then batched runs) ...")
    guard = make_guard(config, plant, learning_set.features)
    result, compile_s, run_s = run_closed_loop(plant, controller, fitted.params, config, guard,
                                               progress=progress, scenarios=scenarios)
    timing = {"simulate_s": data.simulate_s, "features_s": data.features_s,
              "fit_s": fitted.fit_s, "compile_s": compile_s, "closed_loop_s": run_s}
    metrics = summarise(result, plant, config, fitted, timing, data.info(), scenarios)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    np.savez_compressed(out / "closed_loop.npz", x=result.x, y=result.y, u=result.u,
                        predicted_cost=result.predicted_cost, n_evals=result.n_evals,
                        realised_cost=result.realised_cost, drift=result.drift,
                        feature_drift=result.feature_drift, guarded=result.guarded,
                        solver_status=result.solver_status, plant_status=result.plant_status)
    if plots:
        figures.plot_learning_data(y, u, plant.tau, out / "learning_data.png")
        figures.plot_fit(fitted.test_true, fitted.test_predicted, fitted.metrics,
                         out / "fit.png", title=config.surrogate.kind)
        # At most 12 panels: a large sweep shows its first scenarios (all are in the files).
        shown = slice(0, min(12, scenarios.x0s.shape[0]))
        shown_result = jax.tree_util.tree_map(lambda a: a[shown], result)
        shown_states = scenarios.initial_states[shown]
        figures.plot_closed_loop_grid(
            shown_result.y, shown_result.u, plant.tau, shown_states,
            CSTR_Y_STEADY_OPT, out / "closed_loop.png",
            title=f"{config.name}: {sc.kind}, {config.controller.solver}, knots "
                  f"{tuple(config.controller.knots)}, {config.controller.n_starts} start(s), "
                  + (f"{config.controller.gradient_steps} gradient steps"
                     if config.controller.solver == "gradient"
                     else f"{config.controller.n_iterations} iterations"),
        )
        figures.plot_diagnostics(shown_result, plant.tau, shown_states,
                                 config.guard.drift_threshold, out / "diagnostics.png")
    for failure in metrics["failed_scenarios"]:
        log(f"scenario {failure['scenario']} {failure['initial_state']} failed: "
            f"{failure['reason']} (the other scenarios are kept)")
    log(f"mean y [6,10]: average {metrics['average'].get('mean_y_6_10', float('nan')):.4f} "
        f"({metrics['fraction_of_steady_opt'].get('mean_y_6_10', float('nan')):.3f} of steady "
        f"optimum); closed loop {run_s:.2f} s after {compile_s:.1f} s compile; wrote {out}")
    return metrics


def run_sweep(config: ExperimentConfig, out_dir: str | Path, progress: bool = True,
              plots: bool = True) -> list[dict]:
    """Run ``config`` once per value of its ``[sweep]`` (each a batched closed loop in
    ``out_dir/<name>_<key>=<value>/``), reusing the learning data and the fitted surrogate
    where the swept parameter does not change them; write ``sweep.json`` and ``sweep.md``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results, data, fitted, previous = [], None, None, None
    for cfg in config.sweep_configs():
        # Iterative learning makes the data depend on the whole config: nothing is reused.
        same_data = previous is not None and cfg.iterate.rounds == 0 and all(
            getattr(previous, s) == getattr(cfg, s) for s in ("plant", "excitation", "learning"))
        same_fit = same_data and previous.surrogate == cfg.surrogate
        data = data if same_data else None
        fitted = fitted if same_fit else None
        if data is None:
            enable_x64()
            data = prepare_learning_data(make_plant(cfg), cfg, progress=progress)
        if fitted is None:
            data, fitted = learn_surrogate(make_plant(cfg), cfg, data, progress)
        metrics = run_experiment(cfg, out / cfg.name, progress, plots, data, fitted)
        results.append(metrics)
        previous = cfg
    sw = config.sweep
    summary = [{"value": v, "name": m["name"], "average": m["average"], "worst": m["worst"],
                "fraction_of_steady_opt": m["fraction_of_steady_opt"],
                "closed_loop_s": m["timing"]["closed_loop_s"]}
               for v, m in zip(sw.values, results)]
    (out / "sweep.json").write_text(json.dumps(summary, indent=2))
    keys = [k for k in results[0]["average"]]
    rows = [f"| {sw.parameter} | " + " | ".join(f"{k} (avg / worst)" for k in keys)
            + " | closed loop (s) |", "|---" * (len(keys) + 2) + "|"]
    for v, m in zip(sw.values, results):
        rows.append(f"| {v} | " + " | ".join(f"{m['average'][k]:.4f} / {m['worst'][k]:.4f}"
                                             for k in keys)
                    + f" | {m['timing']['closed_loop_s']:.2f} |")
    (out / "sweep.md").write_text("\n".join(rows) + "\n")
    return results
