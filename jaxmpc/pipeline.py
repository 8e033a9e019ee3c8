"""The public pipeline: a controller trained from a config in one call, and run.

    trained = jaxmpc.train(jaxmpc.load_config("configs/mlp_dof2.toml"))
    evaluation = jaxmpc.evaluate(trained)          # the config's [closed_loop] scenarios
    evaluation.result.y                            # (B, T, n_y)

[`train`][jaxmpc.pipeline.train] is prepare -> collect data -> fit (and iterative learning) -> controller;
[`evaluate`][jaxmpc.pipeline.evaluate] builds the scenarios and runs the batched closed loop. Each step is exported
here too, as a function of typed values, for a caller who replaces one (their own recording:
[`learning_data`][jaxmpc.pipeline_steps.learning_data]; their own scenarios: [`build_scenarios`][jaxmpc.scenario_runs.build_scenarios]).
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

from jaxmpc.closed_loop import ClosedLoopResult
from jaxmpc.config import ExperimentConfig
from jaxmpc.protocol import RecedingHorizon
from jaxmpc.guard import Guard
from jaxmpc.iterate import iterate_learning, learn_surrogate
from jaxmpc.results import RoundRecord
from jaxmpc.scenario_runs import build_scenarios, run_closed_loop, window_values
from jaxmpc.scenarios import ClosedLoopConfig, Scenarios
from jaxmpc.pipeline_steps import (
    FittedSurrogate,
    LearningData,
    Setup,
    build_controller,
    closed_loop_checks,
    collect_data,
    enable_x64,
    fit_surrogate,
    learning_data,
    prepare,
)



class Trained(NamedTuple):
    """A controller trained from a config: the resolved ``setup``, the learning ``data``
    (record ``y: (T, n_y)``, ``u: (T, n_u)``, learning set, split, iterative rounds), the
    ``fitted`` surrogate, the ``controller`` over it and the consistency ``guard`` built from
    the learning set's features (``None`` when ``[guard]`` is off); ``timing``: seconds per
    phase (``simulate_s``, ``features_s``, ``learn_s`` (every fit and round),
    ``first_fit_s``, ``refits_s``, ``check_runs_s``, ``collection_s``)."""

    setup: Setup
    data: LearningData
    fitted: FittedSurrogate
    controller: RecedingHorizon
    guard: Guard | None
    timing: dict

    @property
    def params(self) -> Any:
        """The fitted parameters: the controller's ``params`` (``None`` for a known model)."""
        return self.fitted.params

    @property
    def learner(self) -> str:
        """What was learned: the surrogate kind's name for cost identification, the
        method's name otherwise."""
        kind = self.fitted.kind
        return kind.name if kind is not None else self.setup.method.name

    def summary(self) -> dict:
        """The learning set and the fit in numbers: windows, plant samples, test metrics."""
        return {**self.data.info(), "surrogate": self.learner,
                "test": dict(self.fitted.metrics), "fit_s": self.fitted.fit_s}


def train(config: ExperimentConfig | Setup, *, data: LearningData | None = None,
          fitted: FittedSurrogate | None = None, progress: bool = False) -> Trained:
    """Train the controller that ``config`` describes.

    Args:
        config: an [`ExperimentConfig`][jaxmpc.config.ExperimentConfig] (or its [`prepare`][jaxmpc.pipeline_steps.prepare]-d
            ``Setup``); checked against its plant before any data are generated.
        data: a learning record made for the same plant, cost, excitation, features and
            learning settings (for instance by [`learning_data`][jaxmpc.pipeline_steps.learning_data] from a recording);
            default: excite the plant (``[excitation]``).
        fitted: a surrogate already fitted on ``data`` with the same surrogate settings;
            default: fit it (and run ``[iterate]``'s rounds).
        progress: print progress and show progress bars.
    """
    setup = config if isinstance(config, Setup) else prepare(config)
    if data is None:
        data = collect_data(setup, progress=progress)
    start, rounds_before = time.perf_counter(), len(data.rounds)
    if fitted is None:
        data, fitted = learn_surrogate(setup, data, progress)
    learn_s, rounds = time.perf_counter() - start, data.rounds[rounds_before:]
    phases = {"refits_s": sum(r.refit_s for r in rounds),
              "check_runs_s": sum(r.check_s for r in rounds),
              "collection_s": sum(r.closed_loop_s for r in rounds)}
    # The candidates' fits and checks (round 0) count as the first fit.
    timing = {"simulate_s": data.simulate_s, "features_s": data.features_s,
              "learn_s": learn_s, "first_fit_s": learn_s - sum(phases.values()), **phases}
    controller = build_controller(setup, fitted)
    # A method that learns nothing has no data to drift from: the guard keeps its fallback
    # and consistency check, with no drift range.
    rows = data.learning_set.features if setup.method.learns else None
    guard = setup.config.guard.build(rows, setup.plant.n_u, controller.n_features)
    return Trained(setup, data, fitted, controller, guard, timing)


class Evaluation(NamedTuple):
    """A trained controller's closed loops: ``result`` (NumPy arrays, ``y: (B, T, n_y)``,
    ``u: (B, T, n_u)``, ...), the ``scenarios`` they ran, and the compile and run times."""

    result: ClosedLoopResult
    scenarios: Scenarios
    compile_s: float
    run_s: float


def evaluate(trained: Trained, scenarios: Scenarios | ClosedLoopConfig | None = None,
             progress: bool = False) -> Evaluation:
    """Run ``trained``'s controller (with its guard) in closed loop on the plant.

    ``scenarios``: built [`Scenarios`][jaxmpc.scenarios.Scenarios] (``x0s: (B, n_x)``, ...), or a
    [`ClosedLoopConfig`][jaxmpc.scenarios.ClosedLoopConfig] to build them from; default: the config's
    ``[closed_loop]``. Batched in waves of ``device_batch`` scenarios; a scenario's numbers
    do not depend on the device count or the chunks."""
    setup = trained.setup
    scenario_config = scenarios if isinstance(scenarios, ClosedLoopConfig) else None
    if not isinstance(scenarios, Scenarios):
        if scenario_config is not None:
            closed_loop_checks(scenario_config, setup.spec, setup.config.features.horizon,
                               "scenarios")
        scenarios = build_scenarios(setup, scenario_config)
    result, compile_s, run_s = run_closed_loop(
        setup, trained.controller, trained.params, trained.guard, progress=progress,
        scenarios=scenarios, scenario_config=scenario_config)
    return Evaluation(result, scenarios, compile_s, run_s)


__all__ = [
    "ClosedLoopConfig", "Evaluation", "FittedSurrogate", "LearningData", "RoundRecord",
    "Scenarios", "Setup", "Trained", "build_controller", "build_scenarios", "collect_data",
    "enable_x64", "evaluate", "fit_surrogate", "iterate_learning", "learn_surrogate",
    "learning_data", "prepare", "run_closed_loop", "train", "window_values",
]
