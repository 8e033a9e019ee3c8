"""The experiment end to end: excite, learn, fit, close the loop, report.

This is the top layer: it reads configs, shows progress, times phases and writes files. It
knows no plant, cost or surrogate by name: the config names them, :func:`prepare` resolves
them (through :mod:`jaxmpc.registry` and the surrogate registry) and checks everything that
needs the plant before any data are generated.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxmpc._version import code_version
from jaxmpc.closed_loop import (
    ClosedLoopResult,
    batched_closed_loop,
    default_device_batch,
    failed_scenarios,
    run_in_chunks,
)
from jaxmpc.config import ClosedLoopConfig, ExperimentConfig
from jaxmpc.controller import Controller, make_controller
from jaxmpc.costs import Cost
from jaxmpc.diagnostics import fit_metrics, window_key, window_means
from jaxmpc.excitation import n_segments_used, random_piecewise_constant
from jaxmpc.guard import Guard
from jaxmpc.learning_set import LearningSet, build_learning_set
from jaxmpc.persistence import atomic_folder, save_controller
from jaxmpc.plant import PLANT_OK, Plant, PlantSpec, check_rk4_stability, simulate
from jaxmpc.surrogates import SurrogateKind


def enable_x64() -> None:
    """Experiments run in float64: the stiff plant solve needs it at the default tolerances."""
    jax.config.update("jax_enable_x64", True)


class Setup(NamedTuple):
    """A config resolved against its plant: everything a run needs, checked."""

    config: ExperimentConfig
    spec: PlantSpec
    cost: Cost
    surrogate: SurrogateKind

    @property
    def plant(self) -> Plant:
        return self.spec.plant


def prepare(config: ExperimentConfig) -> Setup:
    """Resolve ``config``'s plant, cost and surrogate and check what needs the plant: the
    cost's shapes, the initial states (length, finiteness), ``t_final`` against the horizon,
    the excitation's start state and length, the guard's fallback, the iterative-learning
    box. Cheap: no data are generated. Raises ``ValueError`` naming ``section.key``."""
    enable_x64()
    spec = config.plant.build(config.base_dir)
    plant, horizon = spec.plant, config.features.horizon
    cost = config.cost.build(horizon, plant.n_y, plant.n_u, config.base_dir)
    x0 = config.excitation.x0 or spec.excitation_x0
    if not x0:
        raise ValueError("excitation.x0: the plant spec gives no excitation start state; "
                         "set [excitation] x0")
    plant.check_state(x0, "excitation.x0")
    if config.excitation.n_samples < 2 * horizon + 1:
        raise ValueError(f"excitation.n_samples = {config.excitation.n_samples} is too short "
                         f"for horizon N = {horizon}: need at least 2N + 1 = {2 * horizon + 1}")
    closed_loop_checks(config.closed_loop, spec, horizon, "closed_loop")
    try:
        config.guard.check(plant.n_u, plant.u_lo, plant.u_hi)
    except ValueError as err:
        raise ValueError(f"guard.{err}") from err
    if config.iterate.rounds and config.iterate.n_states:
        closed_loop_checks(config.iterate.collection(0), spec, horizon, "iterate")
    checked = config.iterate.rounds or config.iterate.candidates > 1
    if checked and config.iterate.keep_if_not_worse:
        closed_loop_checks(config.iterate.check_scenarios(), spec, horizon, "iterate")
    if (config.iterate.rounds and config.iterate.warm_start
            and config.surrogate.surrogate.refit is None):
        raise ValueError(f"iterate.warm_start = true continues each refit from the kept fit, "
                         f"but surrogate kind {config.surrogate.kind!r} has no refit")
    seeded = "seed" in {f.name for f in dataclasses.fields(config.surrogate.settings)}
    if config.iterate.candidates > 1 and not seeded:
        raise ValueError(f"iterate.candidates = {config.iterate.candidates} varies the "
                         f"surrogate's seed, but "
                         f"{type(config.surrogate.settings).__name__} has none")
    return Setup(config, spec, cost, config.surrogate.surrogate)


def closed_loop_checks(scenarios: ClosedLoopConfig, spec: PlantSpec, horizon: int,
                       section: str) -> None:
    """Raise ``ValueError`` naming ``section.*`` unless the scenarios fit the plant and run
    past the warm-up of ``horizon`` samples."""
    n_steps = int(round(scenarios.t_final / spec.plant.tau))
    if n_steps <= horizon:
        raise ValueError(f"{section}.t_final = {scenarios.t_final} is {n_steps} samples of "
                         f"tau = {spec.plant.tau}: no longer than the warm-up of the horizon "
                         f"N = {horizon}; nothing would be controlled")
    try:
        scenarios.scenario_states(spec)
    except ValueError as err:
        raise ValueError(str(err).replace("closed_loop.", f"{section}.")) from err


def generate_learning_data(setup: Setup, n_chunks: int = 10, progress: bool = True):
    """The excitation of the config and the open-loop response, ``(y, u)``.

    Simulated in ``n_chunks`` scans (same numbers as one scan) so that a progress bar can move.
    """
    plant, ex = setup.plant, setup.config.excitation
    x0 = plant.check_state(ex.x0 or setup.spec.excitation_x0, "excitation.x0")[0]
    plant.check(x0)
    u = ex.signal(plant.u_lo, plant.u_hi)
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
    kind: SurrogateKind
    params: Any
    reference: Any  # what the kind fitted from (the scikit-learn forest), or None
    test_true: np.ndarray
    test_predicted: np.ndarray  # by the JAX surrogate's plain mean
    metrics: dict
    fit_s: float

    @property
    def predict(self) -> Callable:
        return self.kind.predict


def fit_surrogate(learning_set: LearningSet, setup: Setup, progress: bool = False,
                  init=None) -> FittedSurrogate:
    """Fit on the train split, evaluate the plain mean on the test split (66/33 default).
    ``init``: fitted parameters to continue from (the kind's ``refit``) instead of a fresh
    fit."""
    config, kind = setup.config, setup.surrogate
    train, test = config.learning.split(len(learning_set.labels))
    start = time.perf_counter()
    rows = (learning_set.features[train], learning_set.labels[train],
            config.surrogate.settings, progress)
    fitted = kind.fit(*rows) if init is None else kind.refit(init, *rows)
    fit_s = time.perf_counter() - start
    mean_params = kind.mean_params(fitted.params)
    predict_rows = jax.jit(jax.vmap(lambda f: kind.predict(mean_params, f)))
    predicted = np.asarray(predict_rows(jnp.asarray(learning_set.features[test])))
    true = learning_set.labels[test]
    return FittedSurrogate(kind, fitted.params, fitted.reference, true, predicted,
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


def closed_loop_inputs(setup: Setup, scenarios: ClosedLoopConfig | None = None) -> Scenarios:
    """Initial states ``(B, n_x)``, warm-up inputs ``(B, N, n_u)`` and search keys ``(B,)``:
    every initial state once per seed (one seed: the states in order)."""
    config, plant = setup.config, setup.plant
    scenarios = scenarios or config.closed_loop
    states = scenarios.scenario_states(setup.spec)
    ex, n, horizon = config.excitation, states.shape[0], config.features.horizon
    draw = jax.jit(jax.vmap(lambda k: random_piecewise_constant(
        k, horizon, plant.u_lo, plant.u_hi, ex.min_duration, ex.max_duration)))
    x0s, warmups, search, seeds = [], [], [], []
    for seed in scenarios.scenario_seeds():
        keys = jax.random.split(jax.random.PRNGKey(seed), 2 * n)
        x0s.append(states)
        warmups.append(draw(keys[:n]))
        search.append(keys[n:])
        seeds.append(np.full(n, seed))
    return Scenarios(jnp.asarray(np.concatenate(x0s)), jnp.concatenate(warmups),
                     jnp.concatenate(search), np.concatenate(seeds))


#: Compiled closed loops of this process, newest last: the check runs of every round of
#: iterative learning are the same computation on other parameter values (a refit changes the
#: numbers, not the shapes), so one compilation serves them all. The key holds the objects
#: themselves (compared by identity) and the shapes of every argument.
_COMPILED: list = []
_COMPILED_KEEP = 8


def _shapes(tree) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return (treedef, tuple((np.shape(a), str(np.asarray(a).dtype) if not hasattr(a, "dtype")
                            else str(a.dtype)) for a in leaves))


def _compiled_loop(setup: Setup, controller: Controller, params, n_steps: int, wave: int,
                   inputs, guard):
    """The compiled batched closed loop for these objects and shapes, compiled once."""
    objects = (setup.plant, controller, setup.cost)
    shapes = (n_steps, wave, _shapes(params), _shapes(inputs), _shapes(guard),
              tuple(jax.devices()))
    for cached_objects, cached_shapes, compiled in _COMPILED:
        if all(a is b for a, b in zip(cached_objects, objects)) and cached_shapes == shapes:
            return compiled
    run = batched_closed_loop(setup.plant, controller, n_steps, cost=setup.cost,
                              device_batch=wave)
    compiled = run.compile(params, *inputs, guard)
    _COMPILED.append((objects, shapes, compiled))
    del _COMPILED[:-_COMPILED_KEEP]
    return compiled


def run_closed_loop(setup: Setup, controller: Controller, params, guard: Guard | None = None,
                    progress: bool = False, scenarios: Scenarios | None = None,
                    scenario_config: ClosedLoopConfig | None = None):
    """Compile and run the batched closed loop over all scenarios, in waves of
    ``device_batch`` scenarios (default: :func:`~jaxmpc.closed_loop.default_device_batch` of
    all of them) dealt to the JAX devices, ``chunk_size`` (rounded up to whole waves) at a
    time if set; returns ``(result, compile_s, run_s)`` with NumPy arrays. A scenario's
    numbers depend on the wave size only: not on the device count, nor on the chunks."""
    scenario_config = scenario_config or setup.config.closed_loop
    n_steps = int(round(scenario_config.t_final / setup.plant.tau))
    if scenarios is None:
        scenarios = closed_loop_inputs(setup, scenario_config)
    x0s, warmup, keys = scenarios.x0s, scenarios.warmup, scenarios.keys
    check_rk4_stability(setup.plant, x0s)  # warns only for the paper's RK4 discretisation
    n = x0s.shape[0]
    # The check and collection runs of [iterate] take [closed_loop]'s device_batch too.
    wave = (scenario_config.device_batch or setup.config.closed_loop.device_batch
            or default_device_batch(n))
    waves_per_chunk = -(-(scenario_config.chunk_size or n) // wave)
    chunk = min(waves_per_chunk * wave, -(-n // wave) * wave)
    start = time.perf_counter()
    compiled = _compiled_loop(setup, controller, params, n_steps, wave,
                              (x0s[:chunk], warmup[:chunk], keys[:chunk]), guard)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    result = run_in_chunks(compiled, params, x0s, warmup, keys, guard, chunk, progress)
    return result, compile_s, time.perf_counter() - start


def window_values(result: ClosedLoopResult, setup: Setup, windows) -> list[dict]:
    """Per scenario, the economic value ``-cost(y, u)`` of each window's whole record
    (``{"value_<a>_<b>": float}``): the plant-independent score of a window, for any cost
    (for a mean-type cost, the mean rate over the window; a terminal term of the cost then
    weighs the window's last sample)."""
    tau, out = setup.plant.tau, [dict() for _ in range(result.y.shape[0])]
    times = np.arange(result.y.shape[1]) * tau
    score = jax.jit(jax.vmap(lambda y, u: -setup.cost(y, u)))
    for a, b in windows:
        mask = (times >= a - 1e-9) & (times < b - 1e-9)
        values = np.asarray(score(jnp.asarray(result.y[:, mask]), jnp.asarray(result.u[:, mask])))
        for row, value in zip(out, values):
            row[window_key("value", (a, b))] = float(value)
    return out


def summarise(result: ClosedLoopResult, setup: Setup, fitted: FittedSurrogate, timing: dict,
              data_info: dict, scenarios: Scenarios) -> dict:
    """The metrics of a run: per scenario and averaged over scenarios (failed ones left out),
    with fractions of every reference value the plant spec names."""
    config, spec = setup.config, setup.spec
    windows = config.closed_loop.report_windows(spec)
    per_state = window_means(result.y, setup.plant.tau, windows)
    for row, values in zip(per_state, window_values(result, setup, windows)):
        row.update(values)
    horizon = config.features.horizon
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
        # Decisions the consistency guard confined to a trust box smaller than the input box.
        row["trust_shrunk_steps"] = int(np.count_nonzero(result.trust_radius[i] < 1.0))
        row["max_drift"] = float(np.max(result.drift[i]))
        gap = result.predicted_cost[i] - result.realised_cost[i]
        finite = np.any(np.isfinite(gap))
        row["mean_abs_cost_gap"] = float(np.nanmean(np.abs(gap))) if finite else None
        # Signed, realised minus predicted: > 0 when the controller realises worse than it
        # predicts (the winner's curse of a searched learned cost).
        row["mean_cost_gap"] = float(np.nanmean(-gap)) if finite else None
        row["failed"] = i in failed
    keys = [k for k in per_state[0] if k.startswith("mean_y_")]
    kept = [row for row in per_state if not row["failed"]] or per_state
    averages = {k: float(np.mean([row[k] for row in kept])) for k in keys}
    worst = {k: float(np.min([row[k] for row in kept])) for k in keys}
    value_keys = [k for k in per_state[0] if k.startswith("value_")]
    average_value = {k: float(np.mean([row[k] for row in kept])) for k in value_keys}
    gaps = [row["mean_abs_cost_gap"] for row in kept if row["mean_abs_cost_gap"] is not None]
    return {
        "name": config.name,
        "plant": setup.plant.name,
        "integrator": setup.plant.integrator,
        "tau": setup.plant.tau,
        "initial_states": scenarios.initial_states,
        "n_scenarios": len(per_state),
        "windows": [list(w) for w in windows],
        "per_state": per_state,
        "failed_scenarios": failures,
        "guarded_steps": int(sum(row["guarded_steps"] for row in per_state)),
        "trust_shrunk_steps": int(sum(row["trust_shrunk_steps"] for row in per_state)),
        "mean_abs_cost_gap": float(np.mean(gaps)) if gaps else None,
        "average": averages,
        "worst": worst,
        "average_value": average_value,
        "references": dict(spec.references),
        "fraction_of": {name: {k: v / value for k, v in averages.items()}
                        for name, value in spec.references.items()},
        "surrogate": {
            "kind": fitted.kind.name,
            "test_mae": fitted.metrics["mae"],
            "test_r2": fitted.metrics["r2"],
            **{f"test_{k}": v for k, v in fitted.metrics.items() if k not in ("mae", "r2")},
        },
        "data": data_info,
        "timing": {
            **timing,
            "closed_loop_s_per_step": timing["closed_loop_s"] / n_control_steps,
        },
        "config": config.to_dict(),
        "code": code_version(),  # which code measured it (a study reuses a run only if same)
        # The settings as resolved (defaults filled in), beside the config as written.
        # (through JSON, so that the returned dict equals what metrics.json says)
        "settings": json.loads(json.dumps({
            "controller": dataclasses.asdict(config.controller),
            "surrogate": {"kind": fitted.kind.name,
                          **dataclasses.asdict(config.surrogate.settings)}})),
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
                "plant_samples": int(self.y.shape[0])
                + sum(r["plant_samples"] for r in self.rounds),
                "n_windows": int(self.learning_set.features.shape[0]),
                "iterate_rounds": list(self.rounds)}


def windows_of(setup: Setup, y, u) -> LearningSet:
    """The learning set of one record ``y: (T, n_y)``, ``u: (T, n_u)`` under the config's
    features, cost and stride (the same for the excitation and for closed-loop records)."""
    config = setup.config
    return build_learning_set(y, u, config.features, setup.cost,
                              stride=config.learning.stride)


def prepare_learning_data(setup: Setup, progress: bool = True) -> LearningData:
    """Excite the plant and build the learning set (features and labels)."""
    start = time.perf_counter()
    y, u = generate_learning_data(setup, progress=progress)
    simulate_s = time.perf_counter() - start
    start = time.perf_counter()
    learning_set = windows_of(setup, y, u)
    return LearningData(y, u, learning_set, simulate_s, time.perf_counter() - start)


def closed_loop_windows(result: ClosedLoopResult, setup: Setup) -> LearningSet:
    """The learning-set windows of recorded closed-loop runs (warm-up included), one
    trajectory at a time so that no window straddles two scenarios; failed plant solves are
    left out."""
    sets = [windows_of(setup, y, u) for y, u, status in
            zip(result.y, result.u, result.plant_status) if int(status) == PLANT_OK]
    return LearningSet(*(np.concatenate(parts) for parts in zip(*sets)))


def make_experiment_controller(setup: Setup, fitted: FittedSurrogate) -> Controller:
    return make_controller(setup.config.controller, fitted.predict, setup.plant.u_lo,
                           setup.plant.u_hi, setup.plant.n_y)


class HeldOutCheck(NamedTuple):
    """What the held-out check runs of one fit gave: ``quality`` (the mean of output 0 over
    their long-run window), the ``plant_samples`` they used, and, when asked for, the
    ``windows`` of their records (a :class:`LearningSet`; ``None`` otherwise)."""

    quality: float
    plant_samples: int
    windows: LearningSet | None = None


def held_out_quality(setup: Setup, controller: Controller, params,
                     keep_windows: bool = False) -> HeldOutCheck:
    """The held-out check runs (``iterate.check_scenarios()``: their own random states and
    seed, ``check_t_final`` long, window its last two thirds) on the plant with ``params``:
    their quality and plant samples, and with ``keep_windows`` their learning-set windows
    (``iterate.learn_from_checks``)."""
    check = setup.config.iterate.check_scenarios()
    result, _, _ = run_closed_loop(setup, controller, params, scenario_config=check)
    rows = window_means(result.y, setup.plant.tau, check.report_windows(setup.spec)[-1:])
    key = next(iter(rows[0]))
    return HeldOutCheck(float(np.mean([row[key] for row in rows])),
                        int(result.y.shape[0] * result.y.shape[1]),
                        closed_loop_windows(result, setup) if keep_windows else None)


def _concatenated(*sets: LearningSet | None) -> LearningSet | None:
    """The rows of the given learning sets (``None``s skipped) in one; ``None`` if none."""
    sets = [s for s in sets if s is not None]
    if not sets:
        return None
    return LearningSet(*(np.concatenate(parts) for parts in zip(*sets)))


def select_candidate(setup: Setup, data: LearningData, progress: bool = True):
    """``iterate.candidates`` fits on ``data``'s learning set, their surrogate seeds
    ``seed + 1000 j``, each judged by the held-out check runs on the plant
    (:func:`held_out_quality`); returns ``(data, fitted, check)``: ``data.rounds`` gains a
    round-0 record (every candidate's seed and quality, the check runs' plant samples), and
    the best fit with its :class:`HeldOutCheck` (the first on a tie)."""
    config = setup.config
    log = print if progress else (lambda *a, **k: None)
    kind = config.surrogate.kind
    base_seed = config.surrogate.settings.seed
    best, judged, samples = None, [], 0
    controller = None
    for j in range(config.iterate.candidates):
        seed = base_seed + 1000 * j
        candidate = setup._replace(config=config.with_value(f"surrogate.{kind}.seed", seed))
        fitted = fit_surrogate(data.learning_set, candidate, progress=progress)
        # Every candidate has the same predict function: one controller.
        controller = controller or make_experiment_controller(setup, fitted)
        check = held_out_quality(setup, controller, fitted.params,
                                 keep_windows=config.iterate.learn_from_checks)
        samples += check.plant_samples
        judged.append({"seed": seed, "held_out": check.quality,
                       "test_mae": fitted.metrics["mae"]})
        if best is None or check.quality > best[1].quality:
            best = (fitted, check, j)
        log(f"candidate {j + 1} (seed {seed}): held-out {check.quality:.4f}")
    fitted, check, chosen = best
    record = {"round": 0, "candidates": judged, "chosen": chosen, "plant_samples": samples,
              "kept": True}
    return data._replace(rounds=data.rounds + (record,)), fitted, check


def iterate_learning(setup: Setup, data: LearningData, fitted: FittedSurrogate,
                     progress: bool = True, check: HeldOutCheck | None = None):
    """``iterate.rounds`` rounds of: closed loop with the current surrogate from the round's
    random states, its windows added to the learning set, refit (same seeds; with
    ``iterate.warm_start``, continued from the kept fit's parameters). With
    ``iterate.keep_if_not_worse``, a round is kept only when the refitted surrogate does not
    lower the quality of held-out closed-loop runs on the plant (:func:`held_out_quality`);
    otherwise its fit is dropped, and its windows too unless ``iterate.pool_dropped_windows``
    (then they stay in the pool later refits learn from). With ``iterate.learn_from_checks``
    every fit's check runs are windows of the later rounds too (a dropped fit's as well).
    ``check``: the held-out check of ``fitted`` when already run (by
    :func:`select_candidate`, whose record counts those samples). Returns ``(data, fitted)``: the learning set (``data.rounds`` says what
    each round ran, added and decided) and the kept fit."""
    config = setup.config
    iterate = config.iterate
    log = print if progress else (lambda *a, **k: None)
    learning_set, rounds = data.learning_set, list(data.rounds)
    # What the refits learn from: the kept fit's windows, plus, with pool_dropped_windows,
    # those of dropped rounds (the returned learning set stays the kept fit's own).
    pool = learning_set
    # Refits change the parameters only, not the surrogate's predict function: one controller.
    controller = make_experiment_controller(setup, fitted)
    gated = iterate.keep_if_not_worse
    check_samples = 0
    if gated and check is None:
        check = held_out_quality(setup, controller, fitted.params,
                                 keep_windows=iterate.learn_from_checks)
        check_samples = check.plant_samples
    quality = check.quality if gated else None
    # learn_from_checks: the windows of check runs not yet in the pool (those of the kept
    # fit and of the fits dropped since). The check runs stay held out from the evaluation's
    # initial states; they are not held out from the learning set.
    unlearned = check.windows if gated else None
    for r in range(iterate.rounds):
        collected, mean_y, samples, run_s = None, None, 0, 0.0
        if iterate.n_states:
            collection = iterate.collection(r)
            result, _, run_s = run_closed_loop(setup, controller, fitted.params,
                                               scenario_config=collection)
            collected = closed_loop_windows(result, setup)
            samples = int(result.y.shape[0] * result.y.shape[1])
            rows = window_means(result.y, setup.plant.tau, collection.report_windows(setup.spec))
            mean_y = {k: float(np.mean([row[k] for row in rows])) for k in rows[0]}
        added = _concatenated(collected, unlearned)
        candidate = _concatenated(pool, added)
        refit = fit_surrogate(candidate, setup, progress=progress,
                              init=fitted.params if iterate.warm_start else None)
        # Every sample of the collection (and check) runs is a sample of the plant.
        record = {"round": r + 1, "collection_mean_y": mean_y,
                  "windows_added": int(added.labels.size),
                  "check_windows_added": int(unlearned.labels.size if unlearned else 0),
                  "plant_samples": samples, "closed_loop_s": run_s, "refit_s": refit.fit_s,
                  "test_mae": refit.metrics["mae"], "kept": True}
        if gated:
            start = time.perf_counter()
            new_check = held_out_quality(setup, controller, refit.params,
                                         keep_windows=iterate.learn_from_checks)
            record.update({"held_out_before": quality, "held_out_after": new_check.quality,
                           "kept": new_check.quality >= quality,
                           "check_s": time.perf_counter() - start})
            record["plant_samples"] += new_check.plant_samples + (check_samples if r == 0 else 0)
        if record["kept"]:
            learning_set, fitted = candidate, refit
            if gated:
                quality = new_check.quality
        if record["kept"] or iterate.pool_dropped_windows:
            pool = candidate
            if gated:
                unlearned = new_check.windows
        elif iterate.learn_from_checks:
            # A dropped fit's check runs are new plant data all the same: learned from later
            # (without them the next round would refit on the very same windows).
            unlearned = _concatenated(unlearned, new_check.windows)
        record["windows_pooled"] = int(pool.labels.size)
        rounds.append(record)
        log(f"iterate round {r + 1}: collection mean y {mean_y}, "
            f"+{added.labels.size} windows, refit test MAE {refit.metrics['mae']:.3e}"
            + (f", held-out {record['held_out_before']:.4f} -> {record['held_out_after']:.4f}"
               f" ({'kept' if record['kept'] else 'dropped'})" if gated else ""))
    return data._replace(learning_set=learning_set, rounds=tuple(rounds)), fitted


def learn_surrogate(setup: Setup, data: LearningData, progress: bool = True):
    """Fit the surrogate on ``data`` and, if ``[iterate]`` asks, refine it by iterative
    learning; returns ``(data, fitted)``."""
    check = None
    if setup.config.iterate.candidates > 1:
        data, fitted, check = select_candidate(setup, data, progress)
    else:
        fitted = fit_surrogate(data.learning_set, setup, progress=progress)
    if setup.config.iterate.rounds:
        data, fitted = iterate_learning(setup, data, fitted, progress, check)
    return data, fitted


def check_output_dir(out_dir: str | Path, force: bool = False) -> Path:
    """``out_dir`` as a path whose parent is writable (created if missing); ``ValueError``
    if it is a file, not writable, or (with ``force=False``) already holds a run."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file, not a folder")
    if out.exists() and not force and any(out.iterdir()):
        raise ValueError(f"--out {str(out)!r} already holds files; pass --force to replace "
                         f"it")
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {str(out)!r}: cannot create {str(parent)!r} ({err})") from err
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {str(out)!r}: {str(parent)!r} is not writable")
    return out


def _figures(out: Path, setup: Setup, data: LearningData, fitted: FittedSurrogate,
             result: ClosedLoopResult, scenarios: Scenarios) -> None:
    from jaxmpc import plots as figures  # matplotlib only where figures are made

    config, plant = setup.config, setup.plant
    search = config.controller.search
    figures.plot_learning_data(data.y, data.u, plant.tau, out / "learning_data.png")
    figures.plot_fit(fitted.test_true, fitted.test_predicted, fitted.metrics,
                     out / "fit.png", title=fitted.kind.name)
    # At most 12 panels: a large sweep shows its first scenarios (all are in the files).
    shown = slice(0, min(12, scenarios.x0s.shape[0]))
    shown_result = jax.tree_util.tree_map(lambda a: a[shown], result)
    shown_states = scenarios.initial_states[shown]
    budget = (f"{search.gradient_steps} gradient steps" if search.solver == "gradient"
              else f"{search.n_iterations} iterations")
    figures.plot_closed_loop_grid(
        shown_result.y, shown_result.u, plant.tau, shown_states, setup.spec.references,
        out / "closed_loop.png",
        title=f"{config.name}: {fitted.kind.name}, {search.solver}, knots "
              f"{tuple(config.controller.profile.knots)}, {search.n_starts} start(s), {budget}",
    )
    figures.plot_diagnostics(shown_result, plant.tau, shown_states,
                             config.guard.drift_threshold, out / "diagnostics.png")


def run_experiment(config: ExperimentConfig | Setup, out_dir: str | Path,
                   progress: bool = True, plots: bool = True, data: LearningData | None = None,
                   fitted: FittedSurrogate | None = None, force: bool = False) -> dict:
    """Run the whole pipeline for ``config`` and write ``metrics.json``, ``closed_loop.npz``,
    ``controller.npz`` (the trained controller, for :func:`jaxmpc.load_controller`) and the
    figures to ``out_dir``, atomically. ``data`` reuses a learning record made for the same
    plant, cost, excitation, features and learning settings, ``fitted`` a surrogate fitted on
    it with the same surrogate settings. ``force``: replace an ``out_dir`` that already holds
    files (otherwise a ``ValueError``, before any work). Returns the metrics dict."""
    setup = config if isinstance(config, Setup) else prepare(config)
    config = setup.config
    out = check_output_dir(out_dir, force=force)
    log = print if progress else (lambda *a, **k: None)
    if data is None:
        data = prepare_learning_data(setup, progress=progress)
    log(f"learning set: {data.learning_set.features.shape[0]} windows x "
        f"{data.learning_set.features.shape[1]} features")
    if fitted is None:
        log(f"fitting {setup.surrogate.name} {config.surrogate.settings} ...")
        data, fitted = learn_surrogate(setup, data, progress)
    log(f"test MAE {fitted.metrics['mae']:.3e}, R2 {fitted.metrics['r2']:.4f}, "
        f"fit {fitted.fit_s:.1f} s")

    controller = make_experiment_controller(setup, fitted)
    scenarios = closed_loop_inputs(setup)
    log(f"closed loop: {scenarios.x0s.shape[0]} scenarios x {config.closed_loop.t_final} time "
        f"units on {jax.device_count()} device(s) (compiling, then batched runs) ...")
    guard = config.guard.build(data.learning_set.features, setup.plant.n_u)
    result, compile_s, run_s = run_closed_loop(setup, controller, fitted.params, guard,
                                               progress=progress, scenarios=scenarios)
    timing = {"simulate_s": data.simulate_s, "features_s": data.features_s,
              "fit_s": fitted.fit_s, "compile_s": compile_s, "closed_loop_s": run_s}
    metrics = summarise(result, setup, fitted, timing, data.info(), scenarios)
    with atomic_folder(out) as folder:
        np.savez_compressed(folder / "closed_loop.npz", **result._asdict())
        save_controller(folder / "controller.npz", controller, fitted.params)
        if plots:
            _figures(folder, setup, data, fitted, result, scenarios)
        # Last: a folder with metrics.json in it is a complete run.
        (folder / "metrics.json").write_text(json.dumps(metrics, indent=2))
    for failure in metrics["failed_scenarios"]:
        log(f"scenario {failure['scenario']} {failure['initial_state']} failed: "
            f"{failure['reason']} (the other scenarios are kept)")
    summary = ", ".join(f"{k} {v:.4f}" for k, v in metrics["average"].items())
    fractions = "; ".join(f"{v.get(key, float('nan')):.3f} of {name}"
                          for name, v in metrics["fraction_of"].items()
                          for key in list(metrics["average"])[-1:])
    log(f"average {summary}{' (' + fractions + ')' if fractions else ''}; closed loop "
        f"{run_s:.2f} s after {compile_s:.1f} s compile; wrote {out}")
    return metrics


DATA_SECTIONS = ("plant", "cost", "excitation", "features", "learning")


def run_sweep(config: ExperimentConfig, out_dir: str | Path, progress: bool = True,
              plots: bool = True, force: bool = False) -> list[dict]:
    """Run ``config`` once per value of its ``[sweep]`` (each a batched closed loop in
    ``out_dir/<name>_<key>=<value>/``), reusing the learning data and the fitted surrogate
    where the swept parameter does not change them; write ``sweep.json`` and ``sweep.md``.
    The whole sweep is one atomic folder: it replaces ``out_dir`` (with ``force``) only when
    every run is complete, so no earlier sub-run survives in it."""
    out = check_output_dir(out_dir, force=force)
    configs = config.sweep_configs()
    setups = [prepare(cfg) for cfg in configs]  # every value checked before any run
    results, data, fitted, previous = [], None, None, None
    with atomic_folder(out) as folder:
        for setup in setups:
            cfg = setup.config
            # Iterative learning makes the data depend on the whole config: nothing reused.
            same_data = (previous is not None and cfg.iterate.rounds == 0
                         and cfg.same(previous, DATA_SECTIONS))
            same_fit = same_data and previous.surrogate == cfg.surrogate
            data = data if same_data else None
            fitted = fitted if same_fit else None
            if data is None:
                data = prepare_learning_data(setup, progress=progress)
            if fitted is None:
                data, fitted = learn_surrogate(setup, data, progress)
            results.append(run_experiment(setup, folder / cfg.name, progress, plots, data,
                                          fitted))
            previous = cfg
        sw = config.sweep
        summary = [{"value": v, "name": m["name"], "average": m["average"], "worst": m["worst"],
                    "fraction_of": m["fraction_of"],
                    "closed_loop_s": m["timing"]["closed_loop_s"]}
                   for v, m in zip(sw.values, results)]
        (folder / "sweep.json").write_text(json.dumps(summary, indent=2))
        keys = list(results[0]["average"])
        rows = [f"| {sw.parameter} | " + " | ".join(f"{k} (avg / worst)" for k in keys)
                + " | closed loop (s) |", "|---" * (len(keys) + 2) + "|"]
        for v, m in zip(sw.values, results):
            rows.append(f"| {v} | " + " | ".join(f"{m['average'][k]:.4f} / {m['worst'][k]:.4f}"
                                                 for k in keys)
                        + f" | {m['timing']['closed_loop_s']:.2f} |")
        (folder / "sweep.md").write_text("\n".join(rows) + "\n")
    return results
