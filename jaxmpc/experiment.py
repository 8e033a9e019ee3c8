"""The experiment end to end, with files: train, evaluate, write the run folder; sweeps.

This is the top of the experiment layer: [`jaxmpc.pipeline`][jaxmpc.pipeline] trains and evaluates,
[`jaxmpc.records`][jaxmpc.records] writes; here progress is shown, phases are timed and runs are
composed into sweeps (studies: [`jaxmpc.study`][jaxmpc.study]).
"""

from __future__ import annotations

import json
from pathlib import Path

import jax

from jaxmpc.config import ExperimentConfig
from jaxmpc.outputs import check_output_folder, folder_names, output_lock
from jaxmpc.atomic import atomic_folder
from jaxmpc.pipeline import (
    FittedSurrogate,
    LearningData,
    Setup,
    Trained,
    evaluate,
    prepare,
    train,
)
from jaxmpc.records import run_metrics, write_run
from jaxmpc.report import sweep_table
from jaxmpc.results import RunMetrics


def run_experiment(config: ExperimentConfig | Setup, out_dir: str | Path,
                   progress: bool = True, plots: bool = True, data: LearningData | None = None,
                   fitted: FittedSurrogate | None = None, force: bool = False,
                   trained: Trained | None = None) -> RunMetrics:
    """Run the whole pipeline for ``config`` ([`train`][jaxmpc.pipeline.train], then
    [`evaluate`][jaxmpc.pipeline.evaluate] on ``[closed_loop]``) and write ``metrics.json``,
    ``closed_loop.npz``, ``controller.npz`` (the trained controller, for
    `jaxmpc.load_controller`) and the figures to ``out_dir``, atomically. ``data``
    reuses a learning record made for the same plant, cost, excitation, features and
    learning settings, ``fitted`` a surrogate fitted on it with the same surrogate settings.
    ``force``: replace an ``out_dir`` that already holds files (otherwise a ``ValueError``,
    before any work). ``trained``: the controller already trained from this config (a
    sweep's), evaluated and written as it is, its phase timings recorded. Returns the run's
    [`RunMetrics`][jaxmpc.results.RunMetrics]."""
    inputs = (config.config if isinstance(config, Setup) else config).input_files()
    out = check_output_folder(out_dir, inputs, replace=force)  # before any work
    setup = config if isinstance(config, Setup) else prepare(config)
    config = setup.config
    log = print if progress else (lambda *a, **k: None)
    with output_lock(out):
        if trained is None:
            if fitted is None:
                rounds = config.iterate.rounds
                log(f"learning: {config.excitation.n_samples:,} samples of excitation, the "
                    + (f"{setup.surrogate.name} surrogate" if setup.method.name ==
                       "cost_identification" else f"{setup.method.name} method")
                    + (f", {rounds} round(s) of iterative learning" if rounds else "") + " ...")
            trained = train(setup, data=data, fitted=fitted, progress=progress)
        return _evaluate_and_write(trained, out, plots, log, progress)


def _evaluate_and_write(trained: Trained, out: Path, plots: bool, log,
                        progress: bool) -> RunMetrics:
    config, data, fitted = trained.setup.config, trained.data, trained.fitted
    split = data.split
    gaps = split.n_rows - split.train.size - split.test.size
    scores = (f"; test MAE {fitted.metrics['mae']:.3e}, R2 {fitted.metrics['r2']:.4f}, fit "
              f"{fitted.fit_s:.1f} s" if fitted.metrics["mae"] is not None
              else f"; no test scores for the {trained.learner} method")
    log(f"learning set: {data.learning_set.features.shape[0]:,} rows of "
        f"{data.learning_set.features.shape[1]} features ({split.train.size:,} train, "
        f"{split.test.size:,} test, {gaps:,} dropped as gaps between them){scores}")
    log(f"closed loop: {config.closed_loop.t_final:g} time units on {jax.device_count()} "
        f"device(s): compiling, then the batched runs ...")
    evaluation = evaluate(trained, progress=progress)
    timing = {**trained.timing, "fit_s": fitted.fit_s, "compile_s": evaluation.compile_s,
              "closed_loop_s": evaluation.run_s}
    metrics = run_metrics(trained, evaluation, timing)
    write_run(out, trained, evaluation, metrics, plots)
    for failure in metrics["failed_scenarios"]:
        log(f"scenario {failure['scenario']} {failure['initial_state']} failed: "
            f"{failure['reason']} (the other scenarios are kept)")
    log(f"wrote {out} (closed loop {evaluation.run_s:.2f} s after {evaluation.compile_s:.1f} s "
        f"compile)")
    for line in headline_lines(metrics):
        log(line)
    return metrics


def headline_lines(metrics: RunMetrics) -> list[str]:
    """What a run measured, in words, one line per report window, the last one the longest
    run: the scenarios' average (of the output, or of the cost's value) over the window,
    against each reference value of the plant spec."""
    by_value = metrics["reference_metric"] == "value"
    averages = metrics["average_value"] if by_value else metrics["average"]
    what = "value (minus the cost)" if by_value else "mean output y[0]"
    lines = []
    for (a, b), (key, value) in zip(metrics["windows"], averages.items()):
        against = ", ".join(f"{metrics['fraction_of'][name][key]:.3f} of {name} {ref:.4g}"
                            for name, ref in metrics["references"].items())
        lines.append(f"{what} over [{a:g}, {b:g}], averaged over {metrics['n_scenarios']} "
                     f"scenario(s): {value:.4g}" + (f" ({against})" if against else ""))
    return lines


DATA_SECTIONS = ("plant", "cost", "excitation", "features", "learning")


def run_sweep(config: ExperimentConfig, out_dir: str | Path, progress: bool = True,
              plots: bool = True, force: bool = False) -> list[RunMetrics]:
    """Run ``config`` once per value of its ``[sweep]`` (each a batched closed loop in
    ``out_dir/<name>_<key>=<value>/``), reusing the learning data and the fitted surrogate
    where the swept parameter does not change them; write ``sweep.json`` and ``sweep.md``.
    The whole sweep is one atomic folder: it replaces ``out_dir`` (with ``force``) only when
    every run is complete, so no earlier sub-run survives in it."""
    out = check_output_folder(out_dir, config.input_files(), replace=force)
    configs = config.sweep_configs()
    folders = folder_names([cfg.name for cfg in configs], f"sweep {config.sweep.parameter}")
    setups = [prepare(cfg) for cfg in configs]  # every value checked before any run
    results, data, fitted, previous = [], None, None, None
    with output_lock(out), atomic_folder(out) as folder:
        for setup in setups:
            cfg = setup.config
            # Iterative learning makes the data depend on the whole config: nothing reused.
            same_data = (previous is not None and cfg.iterate.rounds == 0
                         and cfg.same(previous, DATA_SECTIONS))
            same_fit = same_data and previous.surrogate == cfg.surrogate
            trained = train(setup, data=data if same_data else None,
                            fitted=fitted if same_fit else None, progress=progress)
            data, fitted = trained.data, trained.fitted
            results.append(run_experiment(setup, folder / folders[cfg.name], progress, plots,
                                          trained=trained))  # trained once, timed once
            previous = cfg
        sw = config.sweep
        summary = [{"value": v, "name": m["name"], "folder": folders[m["name"]],
                    "average": m["average"], "worst": m["worst"],
                    "fraction_of": m["fraction_of"],
                    "closed_loop_s": m["timing"]["closed_loop_s"]}
                   for v, m in zip(sw.values, results)]
        (folder / "sweep.json").write_text(json.dumps(summary, indent=2))
        (folder / "sweep.md").write_text(sweep_table(sw.parameter, sw.values, results))
    return results
