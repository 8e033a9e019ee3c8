"""What a run leaves: its metrics, its figures and its output folder, written atomically
(`jaxmpc.persistence.atomic_folder`: a folder with ``metrics.json`` in it is complete).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np

from jaxmpc._version import code_version
from jaxmpc.closed_loop import failed_scenarios
from jaxmpc.diagnostics import window_means
from jaxmpc.persistence import atomic_folder, save_controller
from jaxmpc.pipeline import Evaluation, Trained
from jaxmpc.results import RunMetrics
from jaxmpc.scenario_runs import window_values


def run_metrics(trained: Trained, evaluation: Evaluation, timing: dict) -> RunMetrics:
    """The metrics of a run (``metrics.json``): per scenario and averaged over scenarios
    (failed ones left out), with fractions of every reference value the plant spec names,
    the fit's test scores, the data's size, the timings and the settings as resolved."""
    setup, fitted, data_info = trained.setup, trained.fitted, trained.data.info()
    result, scenarios = evaluation.result, evaluation.scenarios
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
    # What was learned: the surrogate (cost identification) or the method's own settings.
    method_settings = config.method.settings
    learned = ({"surrogate": {"kind": fitted.kind.name,
                              **dataclasses.asdict(config.surrogate.settings)}}
               if fitted.kind is not None else
               {"method": {"name": config.method.name,
                           **(dataclasses.asdict(method_settings) if method_settings is not None else {})}})
    # Through JSON, so that the record equals what metrics.json says.
    return RunMetrics.from_json(json.loads(json.dumps({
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
        "reference_metric": spec.reference_metric,
        "fraction_of": {name: {k: v / value for k, v in (
            averages if spec.reference_metric == "mean_y" else average_value).items()}
                        for name, value in spec.references.items()},
        "surrogate": {
            "kind": trained.learner,
            # Which fit the controller uses; the test scores are always the scored fit's.
            "deployed": fitted.deployed,
            # The deployed fit's own error on every row it learned from (all_rows only).
            "deployed_train_mae": fitted.train_mae,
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
        "settings": {"controller": dataclasses.asdict(config.controller), **learned},
        # The search in words, as its solver counts it (what a report shows of it).
        "search": f"{config.controller.search.solver}, {config.controller.search.n_starts} "
                  f"start(s) x {config.controller.search.budget}",
    })))


def write_figures(out: Path, trained: Trained, evaluation: Evaluation) -> None:
    """The run's figures: the learning record, the fit, the closed loops (the first 12
    scenarios) and their diagnostics."""
    from jaxmpc import plots as figures  # matplotlib only where figures are made

    setup, data, fitted = trained.setup, trained.data, trained.fitted
    result, scenarios = evaluation.result, evaluation.scenarios
    config, plant = setup.config, setup.plant
    search = config.controller.search
    figures.plot_learning_data(data.y, data.u, plant.tau, out / "learning_data.png", setup.spec)
    if fitted.test_true.size and np.all(np.isfinite(fitted.test_predicted)):
        figures.plot_fit(np.ravel(fitted.test_true), np.ravel(fitted.test_predicted),
                         fitted.metrics, out / "fit.png", title=trained.learner)
    # At most 12 panels: a large sweep shows its first scenarios (all are in the files).
    shown = slice(0, min(12, scenarios.x0s.shape[0]))
    shown_result = jax.tree_util.tree_map(lambda a: a[shown], result)
    shown_states = scenarios.initial_states[shown]
    figures.plot_closed_loop_grid(
        shown_result.y, shown_result.u, plant.tau, shown_states,
        setup.spec.references if setup.spec.reference_metric == "mean_y" else {},
        out / "closed_loop.png", setup.spec,
        title=f"{config.name}: {trained.learner}, {search.solver}, knots "
              f"{tuple(config.controller.profile.knots)}, {search.n_starts} start(s), {search.budget}",
    )
    figures.plot_diagnostics(shown_result, plant.tau, shown_states,
                             config.guard.drift_threshold, out / "diagnostics.png", setup.spec)


#: What each file of a run folder is (its ``README.txt``).
RUN_FILES = {
    "metrics.json": "what the run measured: per scenario and averaged over the report "
                    "windows, as fractions of the plant's reference values; the fit's test "
                    "scores, the data, the phase timings, the config and the settings as "
                    "resolved (written last: a folder with it is complete)",
    "closed_loop.npz": "every closed loop: outputs y (B, T, n_y), inputs u (B, T, n_u), "
                       "predicted and realised horizon costs, drift, guard and solver status",
    "controller.npz": "the trained controller (jaxmpc.load_controller, LiveController)",
    "learning_data.png": "the excitation record the cost was learned from",
    "fit.png": "the learned cost against the true one on the held-out test windows",
    "closed_loop.png": "the first scenarios' output and input over time, with the plant's "
                       "reference levels",
    "diagnostics.png": "predicted against realised horizon cost, and the drift score with "
                       "the guarded steps",
}


def run_readme(name: str, files) -> str:
    """The ``README.txt`` of a run folder: a line per file of ``files`` it holds."""
    lines = [f"jaxmpc run {name}: what each file is", ""]
    lines += [f"{file:<18} {RUN_FILES[file]}" for file in RUN_FILES if file in files]
    return "\n".join(lines) + "\n"


def save_trained(path: Path, trained: Trained) -> None:
    """[`save_controller`][jaxmpc.persistence.save_controller] of a trained controller, with the
    config's cost and model references (the model: ``[controller.model] plant``, or the
    config's plant)."""
    config = trained.setup.config
    model = getattr(config.method.settings, "plant", None)
    if model is None or not (model.name or model.factory):
        model = config.plant
    save_controller(path, trained.controller, trained.params, cost=config.cost, model=model,
                    base_dir=config.base_dir)


def write_run(out: Path, trained: Trained, evaluation: Evaluation, metrics: RunMetrics,
              plots: bool = True) -> None:
    """Write ``closed_loop.npz``, ``controller.npz`` (for `jaxmpc.load_controller`),
    the figures, ``README.txt`` (what each file is) and, last, ``metrics.json`` into
    ``out``, as one atomic folder."""
    with atomic_folder(out) as folder:
        np.savez_compressed(folder / "closed_loop.npz", **evaluation.result._asdict())
        if not getattr(trained.controller, "host", False):  # DeePC's QPs are not saved
            save_trained(folder / "controller.npz", trained)
        if plots:
            write_figures(folder, trained, evaluation)
        written = {p.name for p in folder.iterdir()} | {"metrics.json"}
        (folder / "README.txt").write_text(run_readme(metrics["name"], written))
        # Last: a folder with metrics.json in it is a complete run.
        (folder / "metrics.json").write_text(json.dumps(metrics.to_json(), indent=2))
