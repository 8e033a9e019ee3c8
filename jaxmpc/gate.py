"""The check runs that judge a fit on the plant (``[iterate.check]``): closed loops from
their own random states, scored on their long-run mean output, so that iterative learning
keeps a refit only when it does not do worse, and starts from the best of several fits.

The check states are apart from the evaluation's states. They are held out from the
learning set unless ``learn_from_checks``, which trains on them: the records then call them
what they are, check states (:attr:`jaxmpc.iterate.RoundRecord.check_states_held_out`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from jaxmpc._checks import finite_positive, positive_int
from jaxmpc.controller import Controller
from jaxmpc.diagnostics import window_means
from jaxmpc.learning_set import LearningSet
from jaxmpc.scenarios import ClosedLoopConfig, run_closed_loop
from jaxmpc.steps import (
    LearningData,
    Setup,
    build_controller,
    closed_loop_windows,
    fit_surrogate,
)


@dataclasses.dataclass(frozen=True)
class CheckSettings:
    """``[iterate.check]``: the check runs on the plant that judge every fit. The table's
    presence is the switch: with it, a round of iterative learning is kept only when its
    refit does not lower the check runs' quality, the long-run mean of output 0 over the
    last two thirds of ``t_final`` (so that a transient cannot pass for a gain). Their
    samples count in the data's ``plant_samples``.

    Attributes:
        n_states: check runs per judged fit, from random states in ``[iterate]``'s box.
            Constraint: >= 1.
        seed: seeds the check runs' states and keys. Constraint: >= 0.
        t_final: length of each check run, in time units. Constraint: finite, > 0.
        candidates: fit this many surrogates on the open-loop set (seeds ``seed + 1000 j``
            of the surrogate's own) and start from the one whose check runs are best (1: the
            config's one fit). Constraint: >= 1; > 1 needs a surrogate with a ``seed``.
        pool_dropped_windows: a dropped round drops its fit but not its windows: they stay in
            the pool that later refits learn from.
        learn_from_checks: every fit's check runs (already paid for) are windows of the
            later rounds' refits too; a dropped fit's check runs stay with the windows still
            to learn from. The check states stay apart from the evaluation's states, but are
            no longer held out from the learning set.
    """

    n_states: int = 9
    seed: int = 500
    t_final: float = 30.0
    candidates: int = 1
    pool_dropped_windows: bool = False
    learn_from_checks: bool = False

    def __post_init__(self):
        positive_int(self.n_states, "n_states")
        positive_int(self.seed, "seed", minimum=0)
        finite_positive(self.t_final, "t_final")
        positive_int(self.candidates, "candidates")
        for flag in ("pool_dropped_windows", "learn_from_checks"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"{flag} must be true or false; got {getattr(self, flag)!r}")

    def scenarios(self, state_lo=(), state_hi=()) -> ClosedLoopConfig:
        """The check runs (the same for every judged fit)."""
        t = self.t_final
        return ClosedLoopConfig(t_final=t, seed=self.seed, n_random_states=self.n_states,
                                state_lo=state_lo, state_hi=state_hi, windows=((t / 3, t),))


class CheckRun(NamedTuple):
    """What the check runs of one fit gave: ``quality`` (the mean of output 0 over their
    long-run window), the ``plant_samples`` they used, and, when asked for, the ``windows``
    of their records (a :class:`LearningSet`; ``None`` otherwise)."""

    quality: float
    plant_samples: int
    windows: LearningSet | None = None


def run_checks(setup: Setup, controller: Controller, params,
               keep_windows: bool = False) -> CheckRun:
    """The check runs of ``setup``'s ``[iterate.check]`` on the plant with ``params``: their
    quality and plant samples, and with ``keep_windows`` their learning-set windows."""
    check = setup.config.iterate.check_scenarios()
    result, _, _ = run_closed_loop(setup, controller, params, scenario_config=check)
    rows = window_means(result.y, setup.plant.tau, check.report_windows(setup.spec)[-1:])
    key = next(iter(rows[0]))
    return CheckRun(float(np.mean([row[key] for row in rows])),
                    int(result.y.shape[0] * result.y.shape[1]),
                    closed_loop_windows(result, setup) if keep_windows else None)


def checked_quality(check: CheckRun, what: str) -> float:
    """``check.quality``; ``RuntimeError`` naming ``what`` when it is NaN (a check run's
    plant solve failed): a NaN starting quality would make every later round fail its
    comparison silently."""
    if math.isnan(check.quality):
        raise RuntimeError(f"iterate.check: the check runs of {what} gave a NaN quality (a "
                           f"check run failed); no fit can be judged against it")
    return check.quality


def select_candidate(setup: Setup, data: LearningData, progress: bool = True):
    """``[iterate.check] candidates`` fits on ``data``'s learning set, their surrogate seeds
    ``seed + 1000 j``, each judged by the check runs on the plant (:func:`run_checks`);
    returns ``(candidates, fitted, check)``: one ``{"seed", "check", "test_mae"}`` per
    candidate, and the best fit (the first on a tie; a fit whose check is NaN never wins)
    with its :class:`CheckRun`."""
    config = setup.config
    log = print if progress else (lambda *a, **k: None)
    kind, base_seed = config.surrogate.kind, config.surrogate.settings.seed
    keep_windows = config.iterate.check.learn_from_checks
    best, judged, controller = None, [], None
    for j in range(config.iterate.check.candidates):
        seed = base_seed + 1000 * j
        candidate = setup._replace(config=config.with_value(f"surrogate.{kind}.seed", seed))
        fitted = fit_surrogate(data.learning_set, candidate, data.split, progress=progress)
        # Every candidate has the same predict function: one controller.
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

