"""The settings of the experiment layer, below the code that uses them: ``[iterate]`` and
``[iterate.check]`` (iterative learning judged by check runs, [`jaxmpc.iterate`][jaxmpc.iterate],
[`jaxmpc.check_runs`][jaxmpc.check_runs]), ``[sweep]`` (one run per value of a parameter,
[`jaxmpc.experiment.run_sweep`][jaxmpc.experiment.run_sweep]) and ``[study]`` with ``[study.family]`` (data seeds x
initial states x plants, [`jaxmpc.study`][jaxmpc.study]). The config ([`jaxmpc.config`][jaxmpc.config]) builds its
sections from them; nothing here imports the code that runs them."""

from __future__ import annotations

import dataclasses
import json
import typing

import numpy as np

from jaxmpc._checks import (
    FINITE_BOX,
    FINITE_POSITIVE,
    SEED,
    at_least,
    check_settings,
    described,
    interval,
    one_of,
    positive_int,
    setting,
)
from jaxmpc.scenarios import ClosedLoopConfig


@dataclasses.dataclass(frozen=True)
class CheckSettings:
    """``[iterate.check]``: the check runs on the plant that judge every fit. The table's
    presence is the switch: with it, a round of iterative learning is kept only when its
    refit does not lower the check runs' quality over the last two thirds of ``t_final`` (so
    that a transient cannot pass for a gain): the mean of output 0, or the economic value
    ``-cost`` where the plant spec's references measure value (``reference_metric =
    "value"``, the chemostat's). Their samples count in the data's ``plant_samples``.

    Attributes:
        n_states: check runs per judged fit, from random states in ``[iterate]``'s box.
        seed: seeds the check runs' states and keys.
        t_final: length of each check run, in time units.
        candidates: fit this many surrogates on the open-loop set (seeds ``seed + 1000 j``
            of the surrogate's own) and start from the one whose check runs are best (1: the
            config's one fit).
        pool_dropped_windows: a dropped round drops its fit but not its windows: they stay in
            the pool that later refits learn from.
        learn_from_checks: every fit's check runs (already paid for) are windows of the
            later rounds' refits too; a dropped fit's check runs stay with the windows still
            to learn from. The check states stay apart from the evaluation's states, but are
            no longer held out from the learning set.
        judge_deployed: with ``[learning] deploy = "all_rows"``, judge the fit on every row
            against the scored fit by check runs of its own (more plant samples); false:
            the fit on every row is the fit the round's one check judges, against the kept
            fit, as the scored fit would be (no more samples).
        startup_states: check runs that start from the start-up box ``[startup_lo,
            startup_hi]`` (an empty or cold plant), beside the ``n_states`` from the whole
            box: uniform states of the whole box rarely start a plant up, so without them no
            round learns from a start-up nor is judged on one. Drawn from their own stream
            of ``seed``, so that the ``n_states`` others are the same with them or without.
        startup_lo: the start-up box's lower corner (needed with ``startup_states``).
        startup_hi: its upper corner.
        judge_startups_apart: score the start-up check runs apart from the whole box's: a
            fit is kept only when neither mean is lower (false: one mean over all check
            runs, so that a fit better from a start-up can pass while it is worse in the
            regime the whole box's runs settle into). Needs ``startup_states``.
    """

    n_states: int = setting(9, at_least(1))
    seed: int = setting(500, SEED)
    t_final: float = setting(30.0, FINITE_POSITIVE)
    # A surrogate with a seed: checked with the surrogate (jaxmpc.check_runs.select_candidate).
    candidates: int = setting(1, described(
        ">= 1; > 1 needs a surrogate with a ``seed``",
        lambda value, name, _: positive_int(value, name)))
    pool_dropped_windows: bool = False
    learn_from_checks: bool = False
    judge_deployed: bool = True
    startup_states: int = setting(0, described(
        ">= 0; > 0 needs startup_lo and startup_hi",
        lambda value, name, settings: _startup_box(value, name, settings)))
    startup_lo: tuple[float, ...] = setting((), FINITE_BOX)
    startup_hi: tuple[float, ...] = setting((), FINITE_BOX)
    judge_startups_apart: bool = False

    def __post_init__(self):
        check_settings(self)
        for flag in ("pool_dropped_windows", "learn_from_checks", "judge_startups_apart"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"{flag} must be true or false; got {getattr(self, flag)!r}")
        if self.judge_startups_apart and not self.startup_states:
            raise ValueError("judge_startups_apart = true needs start-up check runs "
                             "(startup_states > 0); got startup_states = 0")

    @property
    def n_runs(self) -> int:
        """Check runs per judged fit: ``n_states`` from the whole box plus the start-ups."""
        return self.n_states + self.startup_states

    def scenarios(self, state_lo=(), state_hi=()) -> ClosedLoopConfig:
        """The check runs (the same for every judged fit): the start-up states first, then
        ``n_states`` drawn from the box ``[state_lo, state_hi]`` (empty: the plant spec's)."""
        t = self.t_final
        startups = ()
        if self.startup_states:
            # Their own stream: the whole box's draws (from ``seed``) do not move with them.
            rng = np.random.default_rng((self.seed, 1))
            startups = tuple(map(tuple, rng.uniform(self.startup_lo, self.startup_hi,
                                                    size=(self.startup_states,
                                                          len(self.startup_lo))).tolist()))
        return ClosedLoopConfig(t_final=t, seed=self.seed, n_random_states=self.n_states,
                                initial_states=startups, state_lo=state_lo,
                                state_hi=state_hi, windows=((t / 3, t),))


def _startup_box(n_startups, name, settings) -> None:
    """``startup_states`` of ``[iterate.check]`` needs a box of matching corners."""
    positive_int(n_startups, name, minimum=0)
    lo, hi = settings.startup_lo, settings.startup_hi
    if not n_startups:
        return
    if not lo or len(lo) != len(hi) or any(a > b for a, b in zip(lo, hi)):
        raise ValueError(f"{name} = {n_startups} needs startup_lo and startup_hi, corners of "
                         f"one box (lo <= hi); got startup_lo={list(lo)!r}, "
                         f"startup_hi={list(hi)!r}")


def _collection_states(n_states, name, settings) -> None:
    """Without collection loops a round learns from the check runs alone."""
    from_checks = settings.check is not None and settings.check.learn_from_checks
    positive_int(n_states, name, minimum=0 if from_checks else 1)


@dataclasses.dataclass(frozen=True)
class IterateConfig:
    """Iterative learning (``[iterate]``): ``rounds`` times, collect closed-loop data with the
    current surrogate and refit. Round ``r`` draws its states and search keys from
    ``seed + r``.

    Attributes:
        rounds: rounds of collect-and-refit (0: off).
        n_states: random initial states of each round's collection loops (0 with
            ``check.learn_from_checks``: no collection, learn from the check runs alone).
        state_lo: the box of the rounds' and check runs' states (empty: the plant spec's).
        state_hi: its upper corner (empty: the plant spec's).
        t_final: length of each collection loop, in time units.
        seed: the first round's seed.
        warm_start: each refit continues from the kept fit's parameters (the kind's
            ``refit``; for the MLP ``refit_learning_rate`` and ``refit_epochs``) instead of a
            fresh initialisation.
        check: ``[iterate.check]``, the check runs that judge each fit
            ([`CheckSettings`][jaxmpc.settings.CheckSettings]); absent: every refit is kept.
    """

    rounds: int = setting(0, SEED)
    n_states: int = setting(9, described(">= 1, or >= 0 when learning from the check runs",
                                         _collection_states))
    state_lo: tuple[float, ...] = setting((), FINITE_BOX)
    state_hi: tuple[float, ...] = setting((), FINITE_BOX)
    t_final: float = setting(10.0, FINITE_POSITIVE)
    seed: int = setting(100, SEED)
    warm_start: bool = False
    check: CheckSettings | None = None

    def __post_init__(self):
        if not isinstance(self.warm_start, bool):
            raise ValueError(f"warm_start must be true or false; got {self.warm_start!r}")
        check_settings(self)

    def check_scenarios(self) -> ClosedLoopConfig:
        """The check runs of ``[iterate.check]`` (the same for every judged fit)."""
        return self.check.scenarios(self.state_lo, self.state_hi)

    def collection(self, round_index: int) -> ClosedLoopConfig:
        """The closed-loop scenarios of round ``round_index``."""
        return ClosedLoopConfig(t_final=self.t_final, seed=self.seed + round_index,
                                n_random_states=self.n_states, state_lo=self.state_lo,
                                state_hi=self.state_hi)


def _sweep_parameter(parameter, name, settings) -> None:
    if bool(parameter) != bool(settings.values):
        raise ValueError(f"sweep needs both parameter and values; got "
                         f"parameter={parameter!r}, values={settings.values!r}")
    if parameter:
        section, _, key = parameter.partition(".")
        if not key or section in ("sweep", "name"):
            raise ValueError(f"{name} must be 'section.key'; got {parameter!r}")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep (``[sweep]``): run the experiment once per value of ``parameter``. Runs that
    share data (same plant, cost, excitation, features and learning sections) reuse it, and
    the same fitted surrogate where the surrogate section is the same too.

    Attributes:
        parameter: a dotted config path, e.g. ``"cost.options.alpha"`` or
            ``"controller.profile.knots"``; empty: no sweep.
        values: the values, one run each.
    """

    parameter: str = setting("", described("``section.key``, given with ``values``",
                                           _sweep_parameter))
    values: tuple[typing.Any, ...] = ()

    def __post_init__(self):
        check_settings(self)
        labels = [json.dumps(v, sort_keys=True, default=repr) for v in self.values]
        doubled = sorted({label for label in labels if labels.count(label) > 1})
        if doubled:
            raise ValueError(f"values has {', '.join(doubled)} more than once: each value "
                             f"is one run")


def _registered_family(kind, name, _) -> None:
    from jaxmpc.registry import PLANT_FAMILIES

    if kind not in PLANT_FAMILIES:
        raise ValueError(f"family.{name} must be one of {sorted(PLANT_FAMILIES)}; got {kind!r}")


@dataclasses.dataclass(frozen=True)
class FamilySettings:
    """A family of plants as one more axis of a study (``[study.family]``): every variant
    runs on every member, each member a table of ``[plant.options]`` drawn by the family's
    generator (`jaxmpc.plants.PLANT_FAMILIES`) from ``seed``. Members drawn from
    another seed are held out from those of this one.

    Attributes:
        kind: a registered family (`jaxmpc.plants.PLANT_FAMILIES`), named after the
            built-in plant it draws members of.
        n_members: members drawn.
        seed: seeds the draw.
    """

    kind: str = setting("", described("registered", _registered_family))
    n_members: int = setting(10, at_least(1))
    seed: int = setting(0, SEED)

    def __post_init__(self):
        check_settings(self)

    def members(self) -> dict[str, dict]:
        """``{member name: [plant.options] table}``."""
        from jaxmpc.registry import PLANT_FAMILIES

        return PLANT_FAMILIES[self.kind](self.n_members, self.seed)


def _data_seeds(seeds, name, _) -> None:
    for seed in seeds:
        positive_int(seed, f"{name}[i]", minimum=0)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{name} must be distinct; got {list(seeds)!r}")


def _study_windows(windows, name, settings) -> None:
    if not windows:
        raise ValueError(f"{name} must name at least one [start, end] window")
    for window in windows:
        if len(window) != 2 or not 0 <= window[0] < window[1] <= settings.t_final:
            raise ValueError(f"{name} must be [start, end] pairs with 0 <= start < end "
                             f"<= t_final = {settings.t_final:g}; got {list(window)!r}")


def _variants(variants, name, _) -> None:
    if not variants:
        raise ValueError(f"{name} must name at least one variant ({{}} for the config)")
    for variant, overrides in variants.items():
        if not isinstance(overrides, dict):
            raise ValueError(f"{name}.{variant} must be a table of dotted overrides; got "
                             f"{overrides!r}")
        for parameter in overrides:
            if "." not in parameter or parameter.split(".")[0] in ("study", "name"):
                raise ValueError(f"{name}.{variant}: {parameter!r} must be a dotted "
                                 f"'section.key' path outside [study]")


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """A study (``[study]``, [`jaxmpc.study.run_study`][jaxmpc.study.run_study]): the config judged as a
    distribution over data seeds x initial states, every variant on the same seeds and
    states. Each data seed sets the excitation's, the data split's, the surrogate's and the
    iterative rounds' seeds.

    Attributes:
        data_seeds: the data seeds (empty: no study).
        n_random_states: states drawn from the plant spec's box.
        state_seed: seeds those states.
        spec_states: include the plant spec's initial states.
        t_final: length of each closed loop, in time units.
        windows: the ``[start, end]`` windows reported; the last one is the headline.
        reference: the spec's reference value a collapse is judged against (empty: its
            first).
        collapse_fraction: a scenario *collapses* when its headline is below this fraction
            of the reference.
        metric: ``"mean_y"`` (the mean of output 0 over a window) or ``"value"`` (``-cost``
            of the window's record, for plants whose objective is not an output's mean).
        variants: name -> dotted overrides (``{"excitation.n_samples" = 100000}``; ``{}``:
            the config as it is).
        family: ``[study.family]``, a family of plants every variant runs on
            ([`FamilySettings`][jaxmpc.settings.FamilySettings]); absent: the config's own plant.
    """

    data_seeds: tuple[int, ...] = setting((), described("distinct, >= 0", _data_seeds))
    n_random_states: int = setting(20, SEED)
    state_seed: int = setting(2026, SEED)
    spec_states: bool = True
    t_final: float = setting(30.0, FINITE_POSITIVE)
    windows: tuple[tuple[float, ...], ...] = setting(
        ((2.0, 10.0), (6.0, 10.0), (10.0, 30.0)),
        described("0 <= start < end <= t_final", _study_windows))
    reference: str = ""
    collapse_fraction: float = setting(0.5, interval(0, 1, "[)"))
    metric: str = setting("mean_y", one_of(("mean_y", "value"), "`mean_y` or `value`"))
    variants: dict = dataclasses.field(
        default_factory=lambda: {"as configured": {}},
        metadata={"constraint": described("at least one; keys outside ``[study]``", _variants)})
    family: FamilySettings | None = None

    def __post_init__(self):
        check_settings(self)
        if not self.spec_states and not self.n_random_states:
            raise ValueError("spec_states = false and n_random_states = 0 leave no initial "
                             "states: set n_random_states > 0 or spec_states = true")
