"""Experiment configuration: a TOML file validated into the library's own settings values.

Every section is built straight from the dataclass that the library uses, so each setting is
declared, defaulted and checked in exactly one place:

=====================  ======================================================
``[plant]``            :class:`jaxmpc.registry.PlantRef` (``[plant.options]``)
``[cost]``             :class:`jaxmpc.registry.CostRef` (``[cost.options]``)
``[excitation]``       :class:`jaxmpc.excitation.Excitation`
``[features]``         :class:`jaxmpc.features.MomentFeatures` (learning set and controller)
``[learning]``         :class:`jaxmpc.learning_set.LearningSettings`
``[surrogate]``        ``kind`` and one table ``[surrogate.<kind>]``: the registered kind's
                       settings (:class:`~jaxmpc.surrogates.ForestSettings`,
                       :class:`~jaxmpc.surrogates.MLPTrainSettings`, or a user's)
``[controller]``       :class:`jaxmpc.controller.ControllerSettings` with
                       ``[controller.profile]`` (:class:`~jaxmpc.parameterisation.InputProfile`)
                       and ``[controller.search]`` (:class:`~jaxmpc.optimisers.search.Search`)
``[guard]``            :class:`jaxmpc.guard.GuardSettings`
``[closed_loop]``      :class:`ClosedLoopConfig` (scenarios: the experiment layer's own)
``[iterate]``          :class:`IterateConfig`
``[sweep]``            :class:`SweepConfig`
``[study]``            :class:`StudyConfig` (a setting as a distribution, ``jaxmpc.study``)
=====================  ======================================================

The horizon is ``[features] horizon``, shared by the learning set, the profile and the
controller. A config is validated when it is built, before anything is traced; an unknown
section or key, or a bad value, raises ``ValueError`` naming ``section.key``. What needs the
plant (initial states' length, a cost's shapes, the guard's fallback) is checked by
:func:`jaxmpc.experiment.prepare`, still before any data are generated.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
import types
import typing
from pathlib import Path

import numpy as np

from jaxmpc._checks import finite_box, finite_positive, path_name, positive_int
from jaxmpc.controller import ControllerSettings
from jaxmpc.excitation import Excitation
from jaxmpc.features import MomentFeatures
from jaxmpc.guard import GuardSettings
from jaxmpc.learning_set import LearningSettings
from jaxmpc.parameterisation import InputProfile
from jaxmpc.registry import CostRef, PlantRef
from jaxmpc.surrogates import SURROGATES, get_surrogate


@dataclasses.dataclass(frozen=True)
class SurrogateChoice:
    """``[surrogate]``: the registered ``kind`` and its fit settings (a value of
    ``SURROGATES[kind].settings``, from the table ``[surrogate.<kind>]``)."""

    kind: str = "forest"
    settings: typing.Any = None

    def __post_init__(self):
        surrogate = get_surrogate(self.kind)
        if self.settings is None:
            object.__setattr__(self, "settings", surrogate.settings())
        if not isinstance(self.settings, surrogate.settings):
            raise ValueError(f"surrogate settings must be {surrogate.settings.__name__}; "
                             f"got {self.settings!r}")

    @property
    def surrogate(self):
        return get_surrogate(self.kind)


@dataclasses.dataclass(frozen=True)
class ClosedLoopConfig:
    """Closed-loop scenarios (``[closed_loop]``): ``t_final`` time units from each initial
    state, once per seed.

    The initial states are ``initial_states`` (empty: the plant spec's), plus a grid over the
    box ``[state_lo, state_hi]``, plus ``n_random_states`` uniform draws from that box.

    Attributes:
        t_final: length of each closed loop, in time units. Constraint: finite, longer than
            the horizon's warm-up.
        seed: draws the warm-up input and the search keys (and the random states unless
            ``state_seed``). Constraint: >= 0.
        initial_states: listed initial states ``(S, n_x)``; empty: the plant spec's (when no
            grid or random states are asked for).
        state_grid: points per state coordinate of a grid over the box. Constraint: one
            count >= 1 per coordinate.
        n_random_states: uniform draws from the box. Constraint: >= 0.
        state_lo: the box's lower corner (empty: the plant spec's). Constraint: finite,
            <= state_hi.
        state_hi: the box's upper corner (empty: the plant spec's). Constraint: finite.
        seeds: run every state once per seed (empty: ``seed`` alone).
        chunk_size: run the scenarios this many at a time (memory); 0: all at once.
            Constraint: >= 0.
        windows: the ``[start, end]`` time windows the report averages over (empty: the
            spec's, else the second half of the run). Constraint: start < end.
        state_seed: seeds the random states alone (``None``: ``seed``), so that a study keeps
            its states while the run's seeds change. Constraint: >= 0.
        cpu_devices: JAX CPU devices the scenarios are dealt to (0: one per core;
            :func:`jaxmpc.closed_loop.use_cpu_cores`), set by ``jaxmpc run`` and ``jaxmpc
            study`` before the process's first JAX computation (a library caller does it the
            same way). The decisions do not depend on it. Constraint: >= 0.
        device_batch: scenarios per wave, the shape each device computes at a time (0: the
            scenarios split in one wave per CPU core,
            :func:`jaxmpc.closed_loop.default_device_batch`). The decisions depend on it,
            not on ``cpu_devices`` or ``chunk_size``. Constraint: >= 0.
    """

    t_final: float = 10.0
    seed: int = 1
    initial_states: tuple[tuple[float, ...], ...] = ()
    state_grid: tuple[int, ...] = ()
    n_random_states: int = 0
    state_lo: tuple[float, ...] = ()
    state_hi: tuple[float, ...] = ()
    seeds: tuple[int, ...] = ()
    chunk_size: int = 0
    windows: tuple[tuple[float, ...], ...] = ()
    state_seed: int | None = None
    cpu_devices: int = 0
    device_batch: int = 0

    def __post_init__(self):
        finite_positive(self.t_final, "t_final")
        positive_int(self.seed, "seed", minimum=0)
        for i, seed in enumerate(self.seeds):
            positive_int(seed, f"seeds[{i}]", minimum=0)
        finite_box(self.state_lo, "state_lo")
        finite_box(self.state_hi, "state_hi")
        positive_int(self.cpu_devices, "cpu_devices", minimum=0)
        positive_int(self.device_batch, "device_batch", minimum=0)
        positive_int(self.n_random_states, "n_random_states", minimum=0)
        if self.state_seed is not None:
            positive_int(self.state_seed, "state_seed", minimum=0)
        positive_int(self.chunk_size, "chunk_size", minimum=0)
        for i, n in enumerate(self.state_grid):
            positive_int(n, f"state_grid[{i}]")
        for window in self.windows:
            if len(window) != 2 or not window[0] < window[1]:
                raise ValueError(f"windows must be [start, end] pairs with start < end; "
                                 f"got {window!r}")

    def scenario_states(self, spec) -> np.ndarray:
        """All initial states ``(S, n_x)`` for the plant ``spec``: the listed ones (or the
        spec's), then the grid, then the draws; ``ValueError`` naming ``closed_loop.*``."""
        n_x = spec.plant.n_x
        listed = self.initial_states or (spec.initial_states
                                         if not (self.state_grid or self.n_random_states)
                                         else ())
        parts = [spec.plant.check_state(listed, "closed_loop.initial_states")] if listed else []
        if self.state_grid or self.n_random_states:
            lo = np.asarray(self.state_lo or spec.state_lo, float)
            hi = np.asarray(self.state_hi or spec.state_hi, float)
            if lo.shape != (n_x,) or hi.shape != (n_x,) or not np.all(lo <= hi):
                raise ValueError(f"closed_loop.state_lo / state_hi must be a box of {n_x} "
                                 f"coordinates (lo <= hi) for a grid or random states (the "
                                 f"plant spec gives none); got {lo.tolist()}, {hi.tolist()}")
            if self.state_grid:
                if len(self.state_grid) != n_x:
                    raise ValueError(f"closed_loop.state_grid needs one count per state "
                                     f"coordinate ({n_x}); got {list(self.state_grid)!r}")
                axes = [np.linspace(a, b, n) for a, b, n in zip(lo, hi, self.state_grid)]
                parts.append(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, n_x))
            if self.n_random_states:
                rng = np.random.default_rng(
                    self.seed if self.state_seed is None else self.state_seed)
                parts.append(rng.uniform(lo, hi, size=(self.n_random_states, n_x)))
        if not parts:
            raise ValueError("closed_loop: no initial states (initial_states is empty, the "
                             "plant spec gives none, and no state_grid or n_random_states)")
        return np.concatenate(parts)

    def scenario_seeds(self) -> tuple[int, ...]:
        return self.seeds or (self.seed,)

    def report_windows(self, spec) -> list[tuple[float, float]]:
        """The windows clipped to the run (``[0, t_final]`` if none is left)."""
        t = self.t_final
        windows = self.windows or spec.windows or ((0.5 * t, t),)
        clipped = [(float(a), float(min(b, t))) for a, b in windows if min(b, t) > a]
        return clipped or [(0.0, t)]


@dataclasses.dataclass(frozen=True)
class IterateConfig:
    """Iterative learning (``[iterate]``): ``rounds`` times, run the closed loop with the
    current surrogate, add the windows of the recorded closed-loop ``(y, u)`` to the learning
    set and refit, so that the surrogate sees the profiles its own optimiser picks, where an
    open-loop excitation rarely goes. Round ``r`` draws its states and search keys from
    ``seed + r``. The check runs of ``keep_if_not_worse`` are closed loops on the plant
    (their own random states and seed); their samples count in the data's
    ``plant_samples``.

    Attributes:
        rounds: rounds of collect-and-refit (0: off). Constraint: >= 0.
        n_states: random initial states of each round's collection loops (0 with
            ``learn_from_checks``: no collection, learn from the check runs alone).
            Constraint: >= 1, or >= 0 with ``learn_from_checks``.
        state_lo: the box of the rounds' and check runs' states (empty: the plant spec's).
        state_hi: its upper corner (empty: the plant spec's).
        t_final: length of each collection loop, in time units. Constraint: finite, > 0.
        seed: the first round's seed. Constraint: >= 0.
        keep_if_not_worse: keep a round only when it does not lower the long-run mean output
            (over the last two thirds of ``check_t_final``, so that a transient cannot pass
            for a gain) of ``check_states`` check runs on the plant.
        check_states: check runs per judged fit. Constraint: >= 1.
        check_seed: seeds the check runs' states and keys. Constraint: >= 0.
        check_t_final: length of each check run, in time units. Constraint: finite, > 0.
        candidates: fit this many surrogates on the open-loop set (seeds ``seed + 1000 j``
            of the surrogate's own) and start from the one whose check runs are best (1: the
            config's one fit). Constraint: >= 1; > 1 needs ``keep_if_not_worse`` and a
            surrogate with a ``seed``.
        pool_dropped_windows: a dropped round drops its fit but not its windows: they stay in
            the pool that later refits learn from. Constraint: needs ``keep_if_not_worse``.
        warm_start: each refit continues from the kept fit's parameters (the kind's
            ``refit``; for the MLP ``refit_learning_rate`` and ``refit_epochs``) instead of a
            fresh initialisation.
        learn_from_checks: every fit's check runs (already paid for) are windows of the
            later rounds' refits too; a dropped fit's check runs stay with the windows still
            to learn from. The check runs stay apart from the evaluation's states, but are no
            longer held out from the learning set. Constraint: needs ``keep_if_not_worse``.
    """

    rounds: int = 0
    n_states: int = 9
    state_lo: tuple[float, ...] = ()
    state_hi: tuple[float, ...] = ()
    t_final: float = 10.0
    seed: int = 100
    keep_if_not_worse: bool = False
    check_states: int = 9
    check_seed: int = 500
    check_t_final: float = 30.0
    candidates: int = 1
    pool_dropped_windows: bool = False
    warm_start: bool = False
    learn_from_checks: bool = False

    def __post_init__(self):
        positive_int(self.rounds, "rounds", minimum=0)
        positive_int(self.candidates, "candidates")
        if self.candidates > 1 and not self.keep_if_not_worse:
            raise ValueError(f"candidates = {self.candidates} picks by the held-out check runs: "
                             f"set keep_if_not_worse = true")
        if not isinstance(self.pool_dropped_windows, bool):
            raise ValueError(f"pool_dropped_windows must be true or false; got "
                             f"{self.pool_dropped_windows!r}")
        if not isinstance(self.warm_start, bool):
            raise ValueError(f"warm_start must be true or false; got {self.warm_start!r}")
        if self.pool_dropped_windows and not self.keep_if_not_worse:
            raise ValueError("pool_dropped_windows = true keeps the windows of rounds that the "
                             "held-out check drops: set keep_if_not_worse = true")
        if not isinstance(self.learn_from_checks, bool):
            raise ValueError(f"learn_from_checks must be true or false; got "
                             f"{self.learn_from_checks!r}")
        if self.learn_from_checks and not self.keep_if_not_worse:
            raise ValueError("learn_from_checks = true learns from the held-out check runs: set "
                             "keep_if_not_worse = true")
        # Without collection loops a round learns from the check runs alone.
        positive_int(self.n_states, "n_states", minimum=0 if self.learn_from_checks else 1)
        positive_int(self.check_states, "check_states")
        finite_positive(self.check_t_final, "check_t_final")
        finite_positive(self.t_final, "t_final")
        positive_int(self.seed, "seed", minimum=0)
        positive_int(self.check_seed, "check_seed", minimum=0)
        finite_box(self.state_lo, "state_lo")
        finite_box(self.state_hi, "state_hi")

    def check_scenarios(self) -> ClosedLoopConfig:
        """The held-out check runs of ``keep_if_not_worse`` (the same every round)."""
        t = self.check_t_final
        return ClosedLoopConfig(t_final=t, seed=self.check_seed,
                                n_random_states=self.check_states, state_lo=self.state_lo,
                                state_hi=self.state_hi, windows=((t / 3, t),))

    def collection(self, round_index: int) -> ClosedLoopConfig:
        """The closed-loop scenarios of round ``round_index``."""
        return ClosedLoopConfig(t_final=self.t_final, seed=self.seed + round_index,
                                n_random_states=self.n_states, state_lo=self.state_lo,
                                state_hi=self.state_hi)


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep (``[sweep]``): run the experiment once per value of ``parameter``. Runs that
    share data (same plant, cost, excitation, features and learning sections) reuse it, and
    the same fitted surrogate where the surrogate section is the same too.

    Attributes:
        parameter: a dotted config path, e.g. ``"cost.options.alpha"`` or
            ``"controller.profile.knots"``; empty: no sweep. Constraint: ``section.key``,
            given with ``values``.
        values: the values, one run each.
    """

    parameter: str = ""
    values: tuple[typing.Any, ...] = ()

    def __post_init__(self):
        if bool(self.parameter) != bool(self.values):
            raise ValueError(f"sweep needs both parameter and values; got "
                             f"parameter={self.parameter!r}, values={self.values!r}")
        if self.parameter:
            section, _, key = self.parameter.partition(".")
            if not key or section in ("sweep", "name"):
                raise ValueError(f"parameter must be 'section.key'; got {self.parameter!r}")


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """A study (``[study]``, :func:`jaxmpc.study.run_study`): the config judged as a
    distribution over data seeds x initial states, every variant on the same seeds and
    states. Each data seed sets the excitation's, the data split's, the surrogate's and the
    iterative rounds' seeds.

    Attributes:
        data_seeds: the data seeds (empty: no study). Constraint: distinct, >= 0.
        n_random_states: states drawn from the plant spec's box. Constraint: >= 0.
        state_seed: seeds those states. Constraint: >= 0.
        spec_states: include the plant spec's initial states.
        t_final: length of each closed loop, in time units. Constraint: finite, > 0.
        windows: the ``[start, end]`` windows reported; the last one is the headline.
            Constraint: 0 <= start < end <= t_final.
        reference: the spec's reference value a collapse is judged against (empty: its
            first).
        collapse_fraction: a scenario *collapses* when its headline is below this fraction
            of the reference. Constraint: in [0, 1).
        metric: ``"mean_y"`` (the mean of output 0 over a window) or ``"value"`` (``-cost``
            of the window's record, for plants whose objective is not an output's mean).
        variants: name -> dotted overrides (``{"excitation.n_samples" = 100000}``; ``{}``:
            the config as it is). Constraint: at least one; keys outside ``[study]``.
    """

    data_seeds: tuple[int, ...] = ()
    n_random_states: int = 20
    state_seed: int = 2026
    spec_states: bool = True
    t_final: float = 30.0
    windows: tuple[tuple[float, ...], ...] = ((2.0, 10.0), (6.0, 10.0), (10.0, 30.0))
    reference: str = ""
    collapse_fraction: float = 0.5
    metric: str = "mean_y"
    variants: dict = dataclasses.field(default_factory=lambda: {"as configured": {}})

    def __post_init__(self):
        for seed in self.data_seeds:
            positive_int(seed, "data_seeds[i]", minimum=0)
        if len(set(self.data_seeds)) != len(self.data_seeds):
            raise ValueError(f"data_seeds must be distinct; got {list(self.data_seeds)!r}")
        positive_int(self.n_random_states, "n_random_states", minimum=0)
        positive_int(self.state_seed, "state_seed", minimum=0)
        if not self.spec_states and not self.n_random_states:
            raise ValueError("spec_states = false and n_random_states = 0 leave no initial "
                             "states: set n_random_states > 0 or spec_states = true")
        finite_positive(self.t_final, "t_final")
        if not self.windows:
            raise ValueError("windows must name at least one [start, end] window")
        for window in self.windows:
            if len(window) != 2 or not 0 <= window[0] < window[1] <= self.t_final:
                raise ValueError(f"windows must be [start, end] pairs with 0 <= start < end "
                                 f"<= t_final = {self.t_final:g}; got {list(window)!r}")
        if not 0 <= self.collapse_fraction < 1:
            raise ValueError(f"collapse_fraction must be in [0, 1); got "
                             f"{self.collapse_fraction!r}")
        if self.metric not in ("mean_y", "value"):
            raise ValueError(f"metric must be 'mean_y' or 'value'; got {self.metric!r}")
        if not self.variants:
            raise ValueError("variants must name at least one variant ({} for the config)")
        for name, overrides in self.variants.items():
            if not isinstance(overrides, dict):
                raise ValueError(f"variants.{name} must be a table of dotted overrides; got "
                                 f"{overrides!r}")
            for parameter in overrides:
                if "." not in parameter or parameter.split(".")[0] in ("study", "name"):
                    raise ValueError(f"variants.{name}: {parameter!r} must be a dotted "
                                     f"'section.key' path outside [study]")


#: The sections and the types they are built into (``controller`` and ``surrogate`` have
#: their own builders: they need ``[features]`` or the surrogate registry).
SECTIONS = {
    "plant": PlantRef, "cost": CostRef, "excitation": Excitation, "features": MomentFeatures,
    "learning": LearningSettings, "guard": GuardSettings, "closed_loop": ClosedLoopConfig,
    "iterate": IterateConfig, "sweep": SweepConfig, "study": StudyConfig,
}


@dataclasses.dataclass(frozen=True, eq=False)
class ExperimentConfig:
    """A validated experiment: each field is the library value its section builds (see the
    module docstring). ``source`` is the table it was read from and ``base_dir`` the config
    file's folder (relative factory paths start there). Build with :func:`config_from_dict`
    or :func:`load_config`."""

    name: str
    plant: PlantRef
    cost: CostRef
    excitation: Excitation
    features: MomentFeatures
    learning: LearningSettings
    surrogate: SurrogateChoice
    controller: ControllerSettings
    guard: GuardSettings
    closed_loop: ClosedLoopConfig
    iterate: IterateConfig
    sweep: SweepConfig
    study: StudyConfig
    source: dict
    base_dir: str = "."

    def __post_init__(self):
        if self.controller.search.needs_gradient and not self.surrogate.surrogate.differentiable:
            raise ValueError(f"controller.search.solver = {self.controller.search.solver!r} "
                             f"needs a differentiable surrogate; surrogate.kind = "
                             f"{self.surrogate.kind!r} is not")

    def to_dict(self) -> dict:
        """The config as read (a TOML-shaped table), with its name."""
        return {**copy.deepcopy(self.source), "name": self.name}

    def same(self, other: "ExperimentConfig", sections) -> bool:
        """Whether ``other`` has the same values in every section of ``sections``."""
        return all(getattr(self, s) == getattr(other, s) for s in sections)

    def with_value(self, parameter: str, value) -> "ExperimentConfig":
        """This config with ``parameter`` (a dotted path, ``"section.key"`` or deeper) set
        to ``value``, validated."""
        return self.with_values({parameter: value})

    def with_values(self, changes: dict) -> "ExperimentConfig":
        """This config with every ``{dotted parameter: value}`` of ``changes`` set, in order,
        validated once."""
        data = self.to_dict()
        for parameter, value in changes.items():
            set_dotted(data, parameter, value)
        return config_from_dict(data, self.base_dir)

    def sweep_configs(self) -> list["ExperimentConfig"]:
        """One config per sweep value (named ``<name>_<key>=<value>``), without the sweep."""
        sw = self.sweep
        key = sw.parameter.rpartition(".")[2]
        configs = []
        for value in sw.values:
            label = "-".join(map(str, value)) if isinstance(value, (list, tuple)) else value
            data = self.with_value(sw.parameter, value).to_dict()
            data.pop("sweep", None)
            data["name"] = f"{self.name}_{key}={label}"
            configs.append(config_from_dict(data, self.base_dir))
        return configs


def set_dotted(data: dict, parameter: str, value) -> None:
    """Set ``parameter`` (``"section.key"`` or deeper) in the TOML-shaped ``data``, creating
    tables on the way; ``ValueError`` for a path through a value that is not a table."""
    *path, key = parameter.split(".")
    if not path:
        raise ValueError(f"parameter must be 'section.key'; got {parameter!r}")
    table = data
    for part in path:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise ValueError(f"{parameter!r}: {part!r} is not a table")
    table[key] = list(value) if isinstance(value, tuple) else value


def strip_optional(annotation):
    """``X | None`` -> ``X``; anything else unchanged."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(members) == 1:
            return members[0]
    return annotation


def _coerce(value, annotation, where: str):
    """Check / convert one TOML value against a dataclass field annotation."""
    annotation = strip_optional(annotation)
    origin = typing.get_origin(annotation)
    if annotation is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a table; got {value!r}")
        return dict(value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false; got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} must be a number; got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer; got {value!r}")
        return value
    if annotation is typing.Any:
        return tuple(value) if isinstance(value, list) else value
    if annotation is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string; got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a list; got {value!r}")
        (item,) = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return tuple(_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    raise TypeError(f"unsupported annotation {annotation!r} for {where}")


def _build(cls, table, where: str, inject: dict | None = None):
    """``cls(**table)`` with every value checked against ``cls``'s field annotations; a
    field whose type is a dataclass is built from a sub-table (``[where.field]``).
    ``inject`` maps a dataclass type to fields the config fixes elsewhere (e.g. the
    profile's horizon, from ``[features]``); a table may not set them."""
    if not isinstance(table, dict):
        raise ValueError(f"[{where}] must be a table; got {table!r}")
    inject = inject or {}
    given = dict(inject.get(cls, {}))
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls) if f.init} - set(given)
    for key in table:
        if key in given:
            raise ValueError(f"{where}.{key} is set by the config elsewhere (the horizon is "
                             f"[features] horizon); remove it from [{where}]")
    unknown = sorted(set(table) - fields)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in [{where}]; known keys: {sorted(fields)}")
    kwargs = dict(given)
    for key, value in table.items():
        hint = strip_optional(hints[key])
        if dataclasses.is_dataclass(hint):
            kwargs[key] = _build(hint, value, f"{where}.{key}", inject)
        else:
            kwargs[key] = _coerce(value, hint, f"{where}.{key}")
    for f in dataclasses.fields(cls):  # nested dataclasses the table leaves out
        hint = strip_optional(hints[f.name])
        if f.name not in kwargs and hint in inject:
            kwargs[f.name] = _build(hint, {}, f"{where}.{f.name}", inject)
    try:
        return cls(**kwargs)
    except ValueError as err:
        raise ValueError(f"[{where}] {err}") from err


def _surrogate(table, features_inject) -> SurrogateChoice:
    if not isinstance(table, dict):
        raise ValueError(f"[surrogate] must be a table; got {table!r}")
    kind = table.get("kind", "forest")
    if kind not in SURROGATES:
        raise ValueError(f"surrogate.kind must be one of {sorted(SURROGATES)}; got {kind!r}")
    for key, value in table.items():
        if key == "kind":
            continue
        if key in SURROGATES and key != kind:
            raise ValueError(f"[surrogate.{key}] is the table of surrogate kind {key!r}, but "
                             f"surrogate.kind = {kind!r}; rename it [surrogate.{kind}] or "
                             f"set kind = {key!r}")
        if key != kind:
            raise ValueError(f"unknown key {key!r} in [surrogate]: it holds kind and the "
                             f"table [surrogate.{kind}]")
    settings = _build(SURROGATES[kind].settings, table.get(kind, {}), f"surrogate.{kind}",
                      features_inject)
    return SurrogateChoice(kind, settings)


def config_from_dict(data: dict, base_dir: str | Path = ".") -> ExperimentConfig:
    """Validate a nested dict (as read from TOML) into an :class:`ExperimentConfig`.

    Raises:
        ValueError: an unknown section or key, or a bad value, naming ``section.key``.
    """
    if not isinstance(data, dict):
        raise ValueError(f"a config must be a table; got {data!r}")
    known = set(SECTIONS) | {"name", "surrogate", "controller"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown section(s) {unknown}; known: {sorted(known)}")
    name = path_name(data.get("name", "experiment"))
    built = {key: _build(cls, data.get(key, {}), key) for key, cls in SECTIONS.items()}
    features = built["features"]
    inject = {InputProfile: {"horizon": features.horizon},
              ControllerSettings: {"features": features}}
    controller = _build(ControllerSettings, data.get("controller", {}), "controller", inject)
    surrogate = _surrogate(data.get("surrogate", {}), inject)
    source = {k: copy.deepcopy(v) for k, v in data.items() if k != "name"}
    return ExperimentConfig(name=name, surrogate=surrogate, controller=controller,
                            source=source, base_dir=str(base_dir), **built)


#: The folder of the built-in settings: package data in an installed wheel, the checkout's
#: ``configs/`` in an editable install (the same files).
_PACKAGED = Path(__file__).resolve().parent / "configs"
BUILTIN_DIR = _PACKAGED if _PACKAGED.is_dir() else Path(__file__).resolve().parent.parent / "configs"


def builtin_settings() -> dict[str, Path]:
    """``{name: path}`` of the built-in settings (``jaxmpc run NAME``, ``jaxmpc list``)."""
    return {path.stem: path for path in sorted(BUILTIN_DIR.glob("*.toml"))}


def describe(path: str | Path) -> str:
    """A config file's one-line description: its first comment line."""
    for line in Path(path).read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
        if line.strip():
            break
    return ""


def config_path(name_or_path: str | Path) -> Path:
    """The file of ``name_or_path``: an existing path, else a built-in setting's name
    (``"paper_dof2"``); ``ValueError`` naming both when it is neither."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    builtin = builtin_settings()
    if str(name_or_path) in builtin:
        return builtin[str(name_or_path)]
    raise ValueError(f"config file not found: {str(name_or_path)!r}, and no built-in setting of "
                     f"that name (built-in: {', '.join(builtin)}; `jaxmpc list`)")


#: A table an override replaces whole instead of merging into: a study's variants are a set
#: of named runs, so that an override file names exactly the runs its study made.
REPLACED_TABLES = (("study", "variants"),)


def merge(base: dict, override: dict, path: tuple = ()) -> dict:
    """``override`` laid over ``base``: tables merge key by key (except
    :data:`REPLACED_TABLES`), any other value replaces the base's."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        here = path + (key,)
        if (isinstance(value, dict) and isinstance(merged.get(key), dict)
                and here not in REPLACED_TABLES):
            merged[key] = merge(merged[key], value, here)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def read_config_table(path: str | Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The TOML table of ``path`` with its ``base`` chain resolved: ``base = "other.toml"``
    (relative to the file's folder, or a built-in setting's name) is read first and this
    file's keys are laid over it (:func:`merge`). ``ValueError`` naming the file for an
    unreadable file, invalid TOML, an unknown base or a cycle."""
    path = Path(path).resolve()
    if path in _seen:
        chain = " -> ".join(str(p) for p in _seen + (path,))
        raise ValueError(f"config {str(path)!r}: its base chain is a cycle ({chain})")
    if not path.is_file():
        raise ValueError(f"config file not found: {str(path)!r}")
    with path.open("rb") as handle:
        try:
            data = tomllib.load(handle)
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"config {str(path)!r} is not valid TOML: {err}") from err
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str) or not base:
        raise ValueError(f"config {str(path)!r}: base must be a file name or a built-in "
                         f"setting's name; got {base!r}")
    base_path = path.parent / base
    if not base_path.is_file():
        if base not in builtin_settings():
            raise ValueError(f"config {str(path)!r}: base {base!r} is neither a file beside it "
                             f"nor a built-in setting ({', '.join(builtin_settings())})")
        base_path = builtin_settings()[base]
    return merge(read_config_table(base_path, _seen + (path,)), data)


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a TOML config file, or a built-in setting by name
    (:func:`builtin_settings`), with its ``base`` chain (:func:`read_config_table`).
    Relative factory paths start at the file's folder. ``ValueError`` naming the file and
    ``section.key`` for a bad config."""
    path = config_path(path)
    data = read_config_table(path)
    try:
        return config_from_dict(data, path.resolve().parent)
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from err
