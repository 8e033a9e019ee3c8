"""The pipeline's steps, each a function of typed values: prepare a config against its plant,
collect the learning data, fit the surrogate, build the controller.

[`jaxmpc.pipeline`][jaxmpc.pipeline] composes them into [`train`][jaxmpc.pipeline.train] and
[`evaluate`][jaxmpc.pipeline.evaluate] and exports them; [`jaxmpc.iterate`][jaxmpc.iterate] refines a fit with
closed-loop data. This module knows no plant, cost or surrogate by name: the config names
them, [`prepare`][jaxmpc.pipeline_steps.prepare] resolves them (through [`jaxmpc.registry`][jaxmpc.registry] and the surrogate
registry) and checks everything that needs the plant before any data are generated.
"""

from __future__ import annotations

import time
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxmpc._checks import MAX_RUN_SAMPLES
from jaxmpc.closed_loop import ClosedLoopResult
from jaxmpc.compile_cache import use_compilation_cache
from jaxmpc.config import ExperimentConfig
from jaxmpc.costs import Cost
from jaxmpc.diagnostics import fit_metrics
from jaxmpc.excitation import n_segments_used
from jaxmpc.learning_set import LearningSet, Split, decision_indices
from jaxmpc.methods import COST_IDENTIFICATION, Method
from jaxmpc.plant import PLANT_OK, Plant, PlantSpec, simulate
from jaxmpc.scenarios import ClosedLoopConfig
from jaxmpc.surrogates import SurrogateKind



def enable_x64() -> None:
    """Experiments run in float64: the stiff plant solve needs it at the default tolerances."""
    jax.config.update("jax_enable_x64", True)


class Setup(NamedTuple):
    """A config resolved against its plant: everything a run needs, checked: the config, the
    plant's spec, the cost, the surrogate kind (``[surrogate]``, read by cost
    identification) and the method (``[controller] method``)."""

    config: ExperimentConfig
    spec: PlantSpec
    cost: Cost
    surrogate: SurrogateKind
    method: Method = COST_IDENTIFICATION

    @property
    def plant(self) -> Plant:
        return self.spec.plant


def prepare(config: ExperimentConfig) -> Setup:
    """Resolve ``config``'s plant, cost and surrogate and check what needs the plant: the
    cost's shapes, the initial states (length, finiteness), ``t_final`` against the horizon,
    the excitation's start state and length, the guard's fallback, the iterative-learning
    box. Cheap: no data are generated. Raises ``ValueError`` naming ``section.key``. Turns
    on the persistent compilation cache ([`jaxmpc.compile_cache`][jaxmpc.compile_cache])."""
    enable_x64()
    use_compilation_cache()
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
    check_training_windows(config)
    closed_loop_checks(config.closed_loop, spec, horizon, "closed_loop")
    try:
        config.guard.check(plant.n_u, plant.u_lo, plant.u_hi)
    except ValueError as err:
        raise ValueError(f"guard.{err}") from err
    iterate = config.iterate
    if iterate.rounds and iterate.n_states:
        closed_loop_checks(iterate.collection(0), spec, horizon, "iterate")
    if iterate.check is not None:
        startups = iterate.check.startup_lo
        if iterate.check.startup_states and len(startups) != plant.n_x:
            raise ValueError(f"iterate.check.startup_lo / startup_hi must be a box of the "
                             f"plant's {plant.n_x} state coordinates; got {list(startups)!r}")
        closed_loop_checks(iterate.check_scenarios(), spec, horizon, "iterate.check")
    method = config.method.method
    what = (f"surrogate kind {config.surrogate.kind!r}" if method is COST_IDENTIFICATION
            else f"controller.method = {method.name!r}")
    if not method.learns and (iterate.rounds or iterate.check is not None):
        raise ValueError(f"[iterate] refits what a method learns, but {what} learns nothing; "
                         f"set iterate.rounds = 0 and leave out [iterate.check]")
    if iterate.rounds and iterate.warm_start and not method.can_refit(config):
        raise ValueError(f"iterate.warm_start = true continues each refit from the kept fit, "
                         f"but {what} has no refit")
    candidates = iterate.check.candidates if iterate.check is not None else 1
    if candidates > 1 and method.seed_parameter(config) is None:
        raise ValueError(f"iterate.check.candidates = {candidates} varies the fit's seed, "
                         f"but {what} has none")
    return Setup(config, spec, cost, config.surrogate.registered_kind, method)


def check_training_windows(config: ExperimentConfig) -> None:
    """``ValueError`` naming the settings unless the excitation record leaves training and
    test windows after the split, from the settings alone (before any data): the split is
    made on the decision indices the record will have (a long record, whose blocks are
    each longer than the gaps, is let through without building them)."""
    n_samples, horizon = config.excitation.n_samples, config.features.horizon
    learning = config.learning
    n_windows = len(range(horizon, n_samples - horizon, learning.stride))
    if n_windows < 2:
        raise ValueError(f"learning.stride = {learning.stride} leaves {max(n_windows, 0)} "
                         f"window(s) of the {n_samples} excitation samples (horizon "
                         f"{horizon}): need at least 2; lower the stride")
    block_span = n_samples / learning.n_blocks
    if n_windows > 2_000_000 and block_span > 8 * horizon:
        return  # every block outlasts the gaps of 3N either side: rows are left
    learning.split_indices(decision_indices(n_samples, horizon, learning.stride), horizon)


def closed_loop_checks(scenarios: ClosedLoopConfig, spec: PlantSpec, horizon: int,
                       section: str) -> None:
    """Raise ``ValueError`` naming ``section.*`` unless the scenarios fit the plant and run
    past the warm-up of ``horizon`` samples."""
    n_steps = int(round(scenarios.t_final / spec.plant.tau))
    if n_steps > MAX_RUN_SAMPLES:
        raise ValueError(f"{section}.t_final = {scenarios.t_final} is {n_steps:,} samples of "
                         f"tau = {spec.plant.tau}: more than the cap of {MAX_RUN_SAMPLES:,}")
    if n_steps <= horizon:
        raise ValueError(f"{section}.t_final = {scenarios.t_final} is {n_steps} samples of "
                         f"tau = {spec.plant.tau}: no longer than the warm-up of the horizon "
                         f"N = {horizon}; nothing would be controlled")
    try:
        scenarios.scenario_states(spec)
    except ValueError as err:
        raise ValueError(str(err).replace("closed_loop.", f"{section}.")) from err


def simulate_excitation(setup: Setup, n_chunks: int = 10, progress: bool = True):
    """The excitation of the config and the open-loop response, ``(y: (T, n_y), u: (T,
    n_u))``. Simulated in ``n_chunks`` scans (the same numbers as one scan) so that a
    progress bar can move."""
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


class LearningData(NamedTuple):
    """The open-loop record ``y: (T, n_y)``, ``u: (T, n_u)``, its learning set and the split
    of the record's windows (fixed for every later refit: rows appended by iterative
    learning train), with how long each took and what iterative learning did."""

    y: np.ndarray
    u: np.ndarray
    learning_set: LearningSet
    split: Split
    simulate_s: float
    features_s: float
    rounds: tuple = ()  # one jaxmpc.results.RoundRecord per round of iterative learning

    def info(self) -> dict:
        return {"n_samples": int(self.y.shape[0]), "n_segments": n_segments_used(self.u),
                "plant_samples": int(self.y.shape[0])
                + sum(r.plant_samples for r in self.rounds),
                "n_windows": int(self.learning_set.features.shape[0]),
                "n_train_windows": int(self.split.train.size),
                "n_test_windows": int(self.split.test.size),
                "iterate_rounds": [r.to_json() for r in self.rounds]}


def windows_of(setup: Setup, y, u) -> LearningSet:
    """The learning rows of one record ``y: (T, n_y)``, ``u: (T, n_u)`` for the setup's
    method (cost identification: the windows under the config's features, cost and stride;
    the same for the excitation and for closed-loop records)."""
    return setup.method.rows(setup, y, u)


def learning_data(setup: Setup, y, u, simulate_s: float = 0.0) -> LearningData:
    """The [`LearningData`][jaxmpc.pipeline_steps.LearningData] of a record ``y: (T, n_y)``, ``u: (T, n_u)`` (simulated or
    measured): its windows and their split (``[learning]``)."""
    start = time.perf_counter()
    learning_set = windows_of(setup, y, u)
    split = setup.config.learning.split_rows(learning_set, setup.config.features.horizon)
    return LearningData(np.asarray(y), np.asarray(u), learning_set, split, simulate_s,
                        time.perf_counter() - start)


def collect_data(setup: Setup, progress: bool = True) -> LearningData:
    """Excite the plant (``[excitation]``) and build the learning set and its split."""
    start = time.perf_counter()
    y, u = simulate_excitation(setup, progress=progress)
    return learning_data(setup, y, u, time.perf_counter() - start)


def concatenated(*sets: LearningSet | None) -> LearningSet | None:
    """The rows of the given learning sets (``None``s skipped) in one; ``None`` if none."""
    sets = [s for s in sets if s is not None]
    if not sets:
        return None
    return LearningSet(*(np.concatenate(parts) for parts in zip(*sets)))


def closed_loop_windows(result: ClosedLoopResult, setup: Setup) -> LearningSet:
    """The learning-set windows of recorded closed-loop runs (warm-up included), one
    trajectory at a time so that no window straddles two scenarios; failed plant solves are
    left out."""
    return concatenated(*(windows_of(setup, y, u) for y, u, status in
                          zip(result.y, result.u, result.plant_status)
                          if int(status) == PLANT_OK))


class FittedSurrogate(NamedTuple):
    """A fit of the setup's method: the surrogate kind (cost identification; ``None`` for
    another method), its parameters, what it was fitted from (the scikit-learn forest, or
    ``None``), its test rows' true and predicted labels, their metrics and the fit's
    duration."""

    kind: SurrogateKind | None
    params: Any
    host_model: Any
    test_true: np.ndarray
    test_predicted: np.ndarray  # by the JAX surrogate's plain mean
    metrics: dict
    fit_s: float
    #: ``"scored"``: the fit on the training rows, whose test rows gave ``metrics``;
    #: ``"all_rows"``: refit on every row with the scored fit's ``choices`` (its metrics are
    #: the scored fit's: it has no held-out rows).
    deployed: str = "scored"
    choices: dict = {}
    #: The deployed fit of ``"all_rows"``: its mean absolute error on the rows it was fitted
    #: on, every row (its training error, beside the scored fit's honest test MAE); ``None``
    #: for the scored fit.
    train_mae: float | None = None

    @property
    def predict(self) -> Callable:
        return self.kind.predict


#: The metrics of a method that learns nothing (no rows are predicted; ``None`` in JSON).
NO_METRICS = {"mae": None, "r2": None, "error_mean": None, "error_std": None,
              "error_p05": None, "error_p95": None, "n_rows": 0}


def fit_surrogate(learning_set: LearningSet, setup: Setup, split: Split,
                  progress: bool = False, init=None) -> FittedSurrogate:
    """Fit the setup's method on ``split``'s training rows (extended to ``learning_set``'s
    rows: appended rows train) and score the plain mean on its test rows. ``init``: fitted
    parameters to continue from (the method's refit) instead of a fresh fit."""
    method = setup.method
    kind = setup.surrogate if method is COST_IDENTIFICATION else None
    if not method.learns:
        return FittedSurrogate(kind, None, None, np.zeros(0), np.zeros(0), dict(NO_METRICS),
                               0.0)
    split = split.extended(len(learning_set.labels))
    start = time.perf_counter()
    params, host_model, choices = method.fit(setup, learning_set, split.train, init, progress)
    fit_s = time.perf_counter() - start
    if method.predict_rows is None:  # no labels to score (DeePC)
        return FittedSurrogate(kind, params, host_model, np.zeros(0), np.zeros(0),
                               dict(NO_METRICS), fit_s, choices=choices)
    predicted = method.predict_rows(setup, params, learning_set.features[split.test])
    true = np.asarray(learning_set.labels)[split.test]
    return FittedSurrogate(kind, params, host_model, true, predicted,
                           fit_metrics(true.ravel(), np.asarray(predicted).ravel()), fit_s,
                           choices=choices)


def fit_all_rows(learning_set: LearningSet, setup: Setup, scored: FittedSurrogate,
                 progress: bool = False, init=None) -> FittedSurrogate:
    """Refit on every row of ``learning_set`` (the test blocks and the gaps included) with
    the choices the held-out rows made for ``scored`` (scikit-learn's ``refit=True``):
    the deployed fit of ``[learning] deploy = "all_rows"``. Its test labels and metrics are
    ``scored``'s, the honest score; ``deployed`` says which fit it is."""
    start = time.perf_counter()
    every_row = np.arange(len(learning_set.labels))
    params, host_model, _ = setup.method.fit(setup, learning_set, every_row, init, progress,
                                            choices=scored.choices)
    fit_s = time.perf_counter() - start
    train_mae = None
    if setup.method.predict_rows is not None:
        predicted = setup.method.predict_rows(setup, params, learning_set.features)
        train_mae = float(np.mean(np.abs(np.asarray(predicted).ravel()
                                         - np.asarray(learning_set.labels).ravel())))
    return scored._replace(params=params, host_model=host_model, deployed="all_rows",
                           fit_s=fit_s, train_mae=train_mae)


def build_controller(setup: Setup, fitted: FittedSurrogate):
    """The receding-horizon controller of the setup's method over ``fitted``'s parameters
    (a [`RecedingHorizon`][jaxmpc.protocol.RecedingHorizon])."""
    return setup.method.controller(setup, fitted.params)
