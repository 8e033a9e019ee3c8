"""The check runs that judge a fit on the plant (``[iterate.check]``): closed loops from
their own random states, scored over their long-run window by what the plant's references
measure (the mean of output 0, or the economic value ``-cost``: `PlantSpec.reference_metric`),
so that iterative learning keeps a refit only when it does not do worse, and starts from the
best of several fits.

The check states are apart from the evaluation's states. They are held out from the
learning set unless ``learn_from_checks``, which trains on them: the records then call them
what they are, check states (`jaxmpc.results.RoundRecord.check_states_held_out`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from jaxmpc.protocol import RecedingHorizon
from jaxmpc.diagnostics import window_means
from jaxmpc.learning_set import LearningSet
from jaxmpc.scenario_runs import run_closed_loop, window_values
from jaxmpc.pipeline_steps import (
    FittedSurrogate,
    LearningData,
    Setup,
    build_controller,
    closed_loop_windows,
    fit_all_rows,
    fit_surrogate,
)


class CheckRun(NamedTuple):
    """What the check runs of one fit gave: ``quality`` (over their long-run window, the
    mean of output 0 or the economic value, as the plant spec's ``reference_metric``), the
    ``plant_samples`` they used, and, when asked for, the ``windows`` of their records (a [`LearningSet`][jaxmpc.learning_set.LearningSet]; ``None`` otherwise).
    With ``[iterate.check] judge_startups_apart``, ``quality`` is the whole box's runs' mean
    and ``startup_quality`` the start-up runs' (``None`` otherwise)."""

    quality: float
    plant_samples: int
    windows: LearningSet | None = None
    startup_quality: float | None = None

    @property
    def failed(self) -> bool:
        """A check run's plant solve failed: a scored quality is NaN."""
        return math.isnan(self.quality) or (self.startup_quality is not None
                                            and math.isnan(self.startup_quality))

    def holds_against(self, kept: CheckRun) -> bool:
        """Whether a fit with these check runs may replace the fit of ``kept``'s: no NaN,
        and no quality lower than ``kept``'s (the start-ups' judged apart, when scored)."""
        pairs = [(self.quality, kept.quality)]
        if kept.startup_quality is not None:
            pairs.append((self.startup_quality, kept.startup_quality))
        return not self.failed and all(new >= old for new, old in pairs)


def run_checks(setup: Setup, controller: RecedingHorizon, params,
               keep_windows: bool = False) -> CheckRun:
    """The check runs of ``setup``'s ``[iterate.check]`` on the plant with ``params``: their
    quality and plant samples, and with ``keep_windows`` their learning-set windows."""
    check = setup.config.iterate.check_scenarios()
    result, _, _ = run_closed_loop(setup, controller, params, scenario_config=check)
    window = check.report_windows(setup.spec)[-1:]
    # Scored as the study scores the plant: a chemostat's biomass alone would reward a
    # dilution rate too low to produce (its references measure the productivity, -cost).
    rows = (window_values(result, setup, window) if setup.spec.reference_metric == "value"
            else window_means(result.y, setup.plant.tau, window))
    key = next(iter(rows[0]))
    values = np.array([row[key] for row in rows])
    samples = int(result.y.shape[0] * result.y.shape[1])
    windows = closed_loop_windows(result, setup) if keep_windows else None
    gate = setup.config.iterate.check
    if not gate.judge_startups_apart:
        return CheckRun(float(np.mean(values)), samples, windows)
    # The start-up states come first (CheckSettings.scenarios).
    startups = gate.startup_states
    return CheckRun(float(np.mean(values[startups:])), samples, windows,
                    float(np.mean(values[:startups])))


def checked_quality(check: CheckRun, what: str) -> float:
    """``check.quality``; ``RuntimeError`` naming ``what`` when it is NaN (a check run's
    plant solve failed): a NaN starting quality would make every later round fail its
    comparison silently."""
    if check.failed:
        raise RuntimeError(f"iterate.check: the check runs of {what} gave a NaN quality (a "
                           f"check run failed); no fit can be judged against it")
    return check.quality


def select_candidate(setup: Setup, data: LearningData, progress: bool = True):
    """``[iterate.check] candidates`` fits on ``data``'s learning set, their fit seeds
    ``seed + 1000 j`` (the method's ``seed_parameter``), each judged by the check runs on the plant ([`run_checks`][jaxmpc.check_runs.run_checks]);
    returns ``(candidates, fitted, check)``: one ``{"seed", "check", "test_mae"}`` per
    candidate, and the best fit (the first on a tie; a fit whose check is NaN never wins)
    with its [`CheckRun`][jaxmpc.check_runs.CheckRun]."""
    config = setup.config
    log = print if progress else (lambda *a, **k: None)
    seed_path, base_seed = setup.method.seed_parameter(config)
    keep_windows = config.iterate.check.learn_from_checks
    best, judged, controller = None, [], None
    for j in range(config.iterate.check.candidates):
        seed = base_seed + 1000 * j
        candidate = setup._replace(config=config.with_value(seed_path, seed))
        fitted = fit_surrogate(data.learning_set, candidate, data.split, progress=progress)
        # Every candidate has the same objective function: one controller.
        controller = controller or build_controller(setup, fitted)
        check = run_checks(setup, controller, fitted.params, keep_windows=keep_windows)
        judged.append({"seed": seed, "check": check.quality,
                       "test_mae": fitted.metrics["mae"], "plant_samples": check.plant_samples})
        if best is None or check.quality > best[1].quality or math.isnan(best[1].quality):
            best = (fitted, check, j)
        log(f"candidate {j + 1} (seed {seed}): check {check.quality:.4f}")
    fitted, check, chosen = best
    checked_quality(check, "every candidate")
    return judged, chosen, fitted, check



def deploy_fit(setup: Setup, learning_set: LearningSet, scored: FittedSurrogate,
               controller, scored_check: CheckRun | None, progress: bool = False, init=None):
    """``[learning] deploy = "all_rows"``: refit on every row of ``learning_set`` with the
    choices ``scored``'s held-out rows made ([`fit_all_rows`][jaxmpc.pipeline_steps.fit_all_rows]; ``init``:
    to continue from). Under ``[iterate.check]`` it is one more candidate: its check runs
    against the scored fit's (``scored_check``, run here when ``None``), kept when it does
    not lose. Returns ``(fitted, check, judged)``: the fit to use, its check (``None``
    without ``[iterate.check]``, or when ``scored_check`` was ``None`` and no judging was
    needed) and ``{"check_scored", "check_all_rows", "plant_samples"}`` of the judging
    (``None`` when nothing was judged). With ``deploy = "scored"`` it returns ``scored``
    as it is."""
    if setup.config.learning.deploy != "all_rows" or not setup.method.learns:
        return scored, scored_check, None
    full = fit_all_rows(learning_set, setup, scored, progress, init)
    gate = setup.config.iterate.check
    if gate is None or not gate.judge_deployed:  # judged (if at all) as the round's fit
        return full, None, None
    samples = 0
    if scored_check is None:
        scored_check = run_checks(setup, controller, scored.params,
                                  keep_windows=gate.learn_from_checks)
        samples += scored_check.plant_samples
    full_check = run_checks(setup, controller, full.params, keep_windows=gate.learn_from_checks)
    samples += full_check.plant_samples
    judged = {"check_scored": scored_check.quality, "check_all_rows": full_check.quality,
              "plant_samples": samples}
    keep = full_check.holds_against(scored_check) or (not full_check.failed
                                                      and scored_check.failed)
    return (full, full_check, judged) if keep else (scored, scored_check, judged)
