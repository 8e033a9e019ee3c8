"""Iterative learning (``[iterate]``): run the closed loop with the current surrogate, add the
windows of its recorded ``(y, u)`` to the learning set and refit, so that the surrogate sees
the profiles its own optimiser picks, where an open-loop excitation rarely goes.

With ``[iterate.check]`` ([`CheckSettings`][jaxmpc.settings.CheckSettings]) every refit is judged by check
runs on the plant and kept only when it does not do worse. Each round leaves a
[`RoundRecord`][jaxmpc.results.RoundRecord]. The test rows of every refit are the open-loop record's
([`Split`][jaxmpc.learning_set.Split]): appended windows train, so no refit is scored on rows
that it or its starting weights saw.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from jaxmpc.diagnostics import window_means
from jaxmpc.results import RoundRecord
from jaxmpc.check_runs import CheckRun, checked_quality, deploy_fit, run_checks, select_candidate
from jaxmpc.scenario_runs import run_closed_loop
from jaxmpc.pipeline_steps import (
    FittedSurrogate,
    LearningData,
    Setup,
    build_controller,
    closed_loop_windows,
    concatenated,
    fit_surrogate,
)


def iterate_learning(setup: Setup, data: LearningData, fitted: FittedSurrogate,
                     progress: bool = True, check: CheckRun | None = None,
                     scored: FittedSurrogate | None = None):
    """``iterate.rounds`` rounds of: closed loop with the current surrogate from the round's
    random states, its windows added to the learning set, refit (same seeds and test rows;
    with ``warm_start``, continued from the kept fit's parameters). With ``[iterate.check]``
    a round is kept only when the refit does not lower the check runs' quality; otherwise
    its fit is dropped, and its windows too unless ``pool_dropped_windows``. With
    ``learn_from_checks`` every fit's check runs are windows of the later rounds too (a
    dropped fit's as well). ``check``: the check of ``fitted`` when already run (by
    [`select_candidate`][jaxmpc.check_runs.select_candidate], whose record counts those samples). Returns
    ``(data, fitted)``: the learning set (``data.rounds`` gains a [`RoundRecord`][jaxmpc.results.RoundRecord] per
    round) and the kept fit."""
    iterate = setup.config.iterate
    gate = iterate.check
    log = print if progress else (lambda *a, **k: None)
    learning_set, rounds = data.learning_set, list(data.rounds)
    # The scored lineage: each round's scored refit continues from the kept scored fit, so
    # that no scored fit, nor its starting weights, has seen the test rows (the deployed
    # fit of [learning] deploy = "all_rows" has).
    scored = scored or fitted
    # What the refits learn from: the kept fit's windows, plus, with pool_dropped_windows,
    # those of dropped rounds (the returned learning set stays the kept fit's own).
    pool = learning_set
    # Refits change the parameters only, not the surrogate's predict function: one controller.
    controller = build_controller(setup, fitted)
    learn_checks = gate is not None and gate.learn_from_checks
    first_check_samples = 0
    if gate is not None and check is None:
        check = run_checks(setup, controller, fitted.params, keep_windows=learn_checks)
        first_check_samples = check.plant_samples
    if gate is not None:
        checked_quality(check, "the first fit")
    kept_check = check  # the kept fit's check runs: what a refit is judged against
    # learn_from_checks: the windows of check runs not yet in the pool (those of the kept
    # fit and of the fits dropped since).
    unlearned = check.windows if gate is not None else None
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
        added = concatenated(collected, unlearned)
        candidate = concatenated(pool, added)
        scored_refit = fit_surrogate(candidate, setup, data.split, progress=progress,
                                     init=scored.params if iterate.warm_start else None)
        start = time.perf_counter()
        refit, new_check, judged = deploy_fit(
            setup, candidate, scored_refit, controller, None, progress,
            init=fitted.params if iterate.warm_start else None)
        deploy_s = time.perf_counter() - start
        # Every sample of the collection (and check) runs is a sample of the plant.
        record = dict(round=r + 1, collection_mean_y=mean_y,
                      windows_added=len(added.labels),
                      check_windows_added=len(unlearned.labels) if unlearned else 0,
                      plant_samples=samples, closed_loop_s=run_s,
                      refit_s=scored_refit.fit_s + (refit.fit_s if refit is not scored_refit
                                                    else 0.0),
                      test_mae=scored_refit.metrics["mae"], kept=True,
                      deployed=(refit.deployed if setup.config.learning.deploy == "all_rows"
                                else None))
        if judged:
            record.update(check_scored=judged["check_scored"],
                          check_all_rows=judged["check_all_rows"])
        if gate is not None:
            start = time.perf_counter()
            if new_check is None:
                new_check = run_checks(setup, controller, refit.params,
                                       keep_windows=learn_checks)
            else:  # judged by deploy_fit: both fits' check runs are plant samples
                record["plant_samples"] += judged["plant_samples"] - new_check.plant_samples
            failed = new_check.failed
            record.update(check_before=kept_check.quality, check_after=new_check.quality,
                          check_startup_before=kept_check.startup_quality,
                          check_startup_after=new_check.startup_quality,
                          check_failed=failed, kept=new_check.holds_against(kept_check),
                          check_s=time.perf_counter() - start + (deploy_s if judged else 0.0),
                          check_states_held_out=not learn_checks)
            record["plant_samples"] += new_check.plant_samples + (first_check_samples
                                                                  if r == 0 else 0)
        if record["kept"]:
            learning_set, fitted, scored = candidate, refit, scored_refit
            if gate is not None:
                kept_check = new_check
        if record["kept"] or (gate is not None and gate.pool_dropped_windows):
            pool = candidate
            if gate is not None:
                unlearned = new_check.windows
        elif learn_checks:
            # A dropped fit's check runs are new plant data all the same: learned from later
            # (without them the next round would refit on the very same windows).
            unlearned = concatenated(unlearned, new_check.windows)
        record["windows_pooled"] = int(pool.labels.size)
        rounds.append(RoundRecord(**record))
        mae = refit.metrics.get("mae")  # None for a method that predicts no labels (DeePC)
        log(f"iterate round {r + 1}: collection mean y {mean_y}, "
            f"+{added.labels.size} windows"
            + (f", refit test MAE {mae:.3e}" if mae is not None else "")
            + (f", check {record['check_before']:.4f} -> {record['check_after']:.4f}"
               f" ({'kept' if record['kept'] else 'dropped'})" if gate is not None else ""))
    return data._replace(learning_set=learning_set, rounds=tuple(rounds)), fitted


def learn_surrogate(setup: Setup, data: LearningData, progress: bool = True):
    """Fit the surrogate on ``data`` (the best of ``[iterate.check] candidates`` fits when
    more than one) and, if ``[iterate]`` asks, refine it by iterative learning; returns
    ``(data, fitted)``."""
    gate, check, record = setup.config.iterate.check, None, None
    if gate is not None and gate.candidates > 1:
        judged, chosen, fitted, check = select_candidate(setup, data, progress)
        record = RoundRecord(round=0, kept=True, candidates=tuple(judged), chosen=chosen,
                             plant_samples=sum(c["plant_samples"] for c in judged),
                             test_mae=fitted.metrics["mae"],
                             check_states_held_out=not gate.learn_from_checks)
    else:
        fitted = fit_surrogate(data.learning_set, setup, data.split, progress=progress)
    scored = fitted
    if setup.config.learning.deploy == "all_rows" and setup.method.learns:
        controller = build_controller(setup, fitted)
        fitted, check, deployed = deploy_fit(setup, data.learning_set, fitted, controller,
                                             check, progress)
        if deployed:  # judged by check runs: round 0 records the choice and its samples
            record = record or RoundRecord(round=0, kept=True, plant_samples=0,
                                           test_mae=scored.metrics["mae"],
                                           check_states_held_out=not gate.learn_from_checks)
            record = dataclasses.replace(
                record, plant_samples=record.plant_samples + deployed["plant_samples"],
                deployed=fitted.deployed, check_scored=deployed["check_scored"],
                check_all_rows=deployed["check_all_rows"])
    if record is not None:
        data = data._replace(rounds=data.rounds + (record,))
    if setup.config.iterate.rounds:
        data, fitted = iterate_learning(setup, data, fitted, progress, check, scored)
    return data, fitted
