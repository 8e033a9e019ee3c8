"""Experiment configuration: typed, frozen dataclasses with defaults; TOML files only override.

Everything that fixes a shape or a loop length (horizon, knots, starts, iterations, forest
size) is static config. A config is validated when it is built, before anything is traced;
an unknown section or key, or a bad value, raises ``ValueError`` naming it.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path

import numpy as np

from jaxmpc._checks import positive_int
from jaxmpc.controller import ControllerSettings
from jaxmpc.plants.cstr import CSTR_INITIAL_STATES

PLANTS = ("cstr",)
SURROGATES = ("forest", "mlp")


def _shared_fields(section, target) -> dict:
    """The fields of config ``section`` that ``target`` (a library settings dataclass) takes,
    so each config section maps onto its library settings by name, with nothing to forget."""
    names = {f.name for f in dataclasses.fields(target)}
    return {f.name: getattr(section, f.name) for f in dataclasses.fields(section)
            if f.name in names}


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """Which plant and how it is integrated (``integrator``: kvaerno5 | tsit5 | rk4)."""

    name: str = "cstr"
    integrator: str = "kvaerno5"
    rtol: float = 1e-6
    atol: float = 1e-9

    def __post_init__(self):
        if self.name not in PLANTS:
            raise ValueError(f"plant.name must be one of {PLANTS}; got {self.name!r}")
        if self.integrator not in ("kvaerno5", "tsit5", "rk4"):
            raise ValueError(f"plant.integrator must be kvaerno5, tsit5 or rk4; "
                             f"got {self.integrator!r}")
        for key in ("rtol", "atol"):
            if not getattr(self, key) > 0:
                raise ValueError(f"plant.{key} must be > 0; got {getattr(self, key)!r}")


@dataclasses.dataclass(frozen=True)
class ExcitationConfig:
    """The open-loop learning experiment: random piecewise-constant input over the whole box."""

    n_samples: int = 50_000
    min_duration: int = 1
    max_duration: int = 100
    bound_probability: float = 0.0  # pulse-rich: share of segments at a bound of the box
    # "segments" (the paper's) or "pulses" (random_pulse_train: gaps of min..max_duration
    # samples alternating with pulses of pulse_min_width..pulse_max_width samples)
    kind: str = "segments"
    pulse_min_width: int = 5
    pulse_max_width: int = 30
    seed: int = 0
    x0: tuple[float, ...] = (0.1, 0.1, 0.15)

    def __post_init__(self):
        positive_int(self.n_samples, "excitation.n_samples")
        positive_int(self.min_duration, "excitation.min_duration")
        positive_int(self.max_duration, "excitation.max_duration")
        if self.max_duration < self.min_duration:
            raise ValueError(f"excitation.max_duration ({self.max_duration}) must be >= "
                             f"excitation.min_duration ({self.min_duration})")
        if not 0.0 <= self.bound_probability <= 1.0:
            raise ValueError(f"excitation.bound_probability must be in [0, 1]; "
                             f"got {self.bound_probability!r}")
        if self.kind not in ("segments", "pulses"):
            raise ValueError(f"excitation.kind must be 'segments' or 'pulses'; "
                             f"got {self.kind!r}")
        positive_int(self.pulse_min_width, "excitation.pulse_min_width")
        positive_int(self.pulse_max_width, "excitation.pulse_max_width")
        if self.pulse_max_width < self.pulse_min_width:
            raise ValueError(f"excitation.pulse_max_width ({self.pulse_max_width}) must be >= "
                             f"excitation.pulse_min_width ({self.pulse_min_width})")


@dataclasses.dataclass(frozen=True)
class LearningConfig:
    """Windows, features and label. ``alpha`` is the terminal weight (see ``economic_cost``)."""

    horizon: int = 100
    n_moments: int = 3
    smoothing: int = 1
    n_subwindows: int = 1
    stride: int = 1
    alpha: float = 0.0
    test_fraction: float = 0.33
    split_seed: int = 0

    def __post_init__(self):
        positive_int(self.horizon, "learning.horizon")
        positive_int(self.n_moments, "learning.n_moments")
        positive_int(self.smoothing, "learning.smoothing")
        positive_int(self.n_subwindows, "learning.n_subwindows")
        positive_int(self.stride, "learning.stride")
        if not np.isfinite(self.alpha):
            raise ValueError(f"learning.alpha must be finite; got {self.alpha!r}")
        if not 0.0 < self.test_fraction < 1.0:
            raise ValueError(f"learning.test_fraction must be in (0, 1); "
                             f"got {self.test_fraction!r}")


@dataclasses.dataclass(frozen=True)
class SurrogateConfig:
    """The cost model: ``kind = "forest"`` (scikit-learn, evaluated in JAX; ``n_clusters > 1``
    is the paper's piecewise KMeans variant) or ``"mlp"`` (flax, trained with optax)."""

    kind: str = "forest"
    seed: int = 0
    # both: predict mean + spread_weight * std over trees / ensemble members
    spread_weight: float = 0.0
    # forest
    n_estimators: int = 100
    max_leaf_nodes: int = 1200
    n_clusters: int = 1
    # mlp
    widths: tuple[int, ...] = (64, 64)
    activation: str = "swish"
    learning_rate: float = 3e-3
    batch_size: int = 256
    max_epochs: int = 300
    patience: int = 25
    validation_fraction: float = 0.15
    weight_decay: float = 1e-5
    n_members: int = 5
    dtype: str = "float32"

    def mlp_settings(self):
        """The MLP training settings: this section's fields of the same names."""
        from jaxmpc.surrogates.mlp import MLPTrainSettings

        return MLPTrainSettings(**_shared_fields(self, MLPTrainSettings))

    def __post_init__(self):
        if not (np.isfinite(self.spread_weight) and self.spread_weight >= 0):
            raise ValueError(f"surrogate.spread_weight must be finite and >= 0; "
                             f"got {self.spread_weight!r}")
        if self.kind not in SURROGATES:
            raise ValueError(f"surrogate.kind must be one of {SURROGATES}; got {self.kind!r}")
        positive_int(self.n_estimators, "surrogate.n_estimators")
        positive_int(self.max_leaf_nodes, "surrogate.max_leaf_nodes", minimum=2)
        positive_int(self.n_clusters, "surrogate.n_clusters")
        try:
            self.mlp_settings()
        except ValueError as err:
            raise ValueError(f"surrogate: {err}") from err


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Parameterisation and search budget (the paper's settings A and B)."""

    knots: tuple[int, ...] = (0, 10)
    profile: str = "linear"
    n_starts: int = 1
    n_iterations: int = 30
    initial_step: float = 0.25
    move_penalty: float = 0.0
    solver: str = "torczon"
    gradient_steps: int = 30
    gradient_learning_rate: float = 0.02


@dataclasses.dataclass(frozen=True)
class GuardConfig:
    """Trust guard (see :class:`jaxmpc.closed_loop.Guard`): a decision whose regressor lies
    more than ``drift_threshold`` (in units of each feature's training range) outside the
    training features, or whose predicted cost is not finite, is replaced by ``fallback``
    (empty: the last trusted input). ``drift_threshold = inf`` only guards non-finite costs."""

    drift_threshold: float = float("inf")
    fallback: tuple[float, ...] = ()

    def __post_init__(self):
        if not self.drift_threshold >= 0:
            raise ValueError(f"guard.drift_threshold must be >= 0; got {self.drift_threshold!r}")


@dataclasses.dataclass(frozen=True)
class ClosedLoopConfig:
    """Closed-loop scenarios: ``t_final`` time units from each initial state.

    The initial states are ``initial_states``, plus a grid of ``state_grid[i]`` points per
    state coordinate over the box ``[state_lo, state_hi]``, plus ``n_random_states`` uniform
    draws from that box (seeded by ``seed``). Every state runs once per seed of ``seeds``
    (default: ``seed`` alone); the seed draws the warm-up input and the search keys.
    ``chunk_size > 0`` runs the scenarios that many at a time (memory); 0 runs all at once.
    """

    t_final: float = 10.0
    seed: int = 1
    initial_states: tuple[tuple[float, ...], ...] = CSTR_INITIAL_STATES
    state_grid: tuple[int, ...] = ()
    n_random_states: int = 0
    state_lo: tuple[float, ...] = ()
    state_hi: tuple[float, ...] = ()
    seeds: tuple[int, ...] = ()
    chunk_size: int = 0

    def __post_init__(self):
        if not self.t_final > 0:
            raise ValueError(f"closed_loop.t_final must be > 0; got {self.t_final!r}")
        positive_int(self.n_random_states, "closed_loop.n_random_states", minimum=0)
        positive_int(self.chunk_size, "closed_loop.chunk_size", minimum=0)
        for i, n in enumerate(self.state_grid):
            positive_int(n, f"closed_loop.state_grid[{i}]")
        if self.state_grid or self.n_random_states:
            lo, hi = np.asarray(self.state_lo, float), np.asarray(self.state_hi, float)
            if lo.shape != hi.shape or lo.size == 0 or not np.all(lo <= hi):
                raise ValueError(f"closed_loop.state_lo / state_hi must be a box (lo <= hi) for "
                                 f"a grid or random states; got {self.state_lo!r}, "
                                 f"{self.state_hi!r}")
            if self.state_grid and len(self.state_grid) != lo.size:
                raise ValueError(f"closed_loop.state_grid needs one count per state "
                                 f"coordinate ({lo.size}); got {self.state_grid!r}")
        if len(self.initial_states) == 0 and not self.state_grid and not self.n_random_states:
            raise ValueError("closed_loop: no initial states (initial_states is empty and no "
                             "state_grid or n_random_states is given)")

    def scenario_states(self) -> np.ndarray:
        """All initial states ``(S, n_x)``: the listed ones, then the grid, then the draws."""
        parts = [np.asarray(self.initial_states, float)] if self.initial_states else []
        lo, hi = np.asarray(self.state_lo, float), np.asarray(self.state_hi, float)
        if self.state_grid:
            axes = [np.linspace(a, b, n) for a, b, n in zip(lo, hi, self.state_grid)]
            parts.append(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, lo.size))
        if self.n_random_states:
            rng = np.random.default_rng(self.seed)
            parts.append(rng.uniform(lo, hi, size=(self.n_random_states, lo.size)))
        parts = [p for p in parts if p.size]
        widths = {p.shape[1] for p in parts}
        if len(widths) != 1:
            raise ValueError(f"closed_loop: initial states of different lengths {sorted(widths)}")
        return np.concatenate(parts)

    def scenario_seeds(self) -> tuple[int, ...]:
        return self.seeds or (self.seed,)


@dataclasses.dataclass(frozen=True)
class IterateConfig:
    """Iterative learning: ``rounds`` times, run the closed loop with the current surrogate from
    ``n_states`` random initial states in ``[state_lo, state_hi]`` for ``t_final`` (round ``r``
    draws states and search keys from ``seed + r``), add the windows of the recorded
    closed-loop ``(y, u)`` to the learning set and refit. The surrogate then sees the profiles
    its own optimiser picks, where an open-loop excitation rarely goes. ``rounds = 0``: off.
    The collection states should differ from the evaluation states (random draws do)."""

    rounds: int = 0
    n_states: int = 9
    state_lo: tuple[float, ...] = (0.0, 0.0, 0.05)
    state_hi: tuple[float, ...] = (0.5, 0.3, 0.4)
    t_final: float = 10.0
    seed: int = 100

    def __post_init__(self):
        positive_int(self.rounds, "iterate.rounds", minimum=0)
        positive_int(self.n_states, "iterate.n_states")
        if not self.t_final > 0:
            raise ValueError(f"iterate.t_final must be > 0; got {self.t_final!r}")
        self.collection(0)  # validates the box

    def collection(self, round_index: int) -> ClosedLoopConfig:
        """The closed-loop scenarios of round ``round_index``."""
        try:
            return ClosedLoopConfig(t_final=self.t_final, seed=self.seed + round_index,
                                    initial_states=(), n_random_states=self.n_states,
                                    state_lo=self.state_lo, state_hi=self.state_hi)
        except ValueError as err:
            raise ValueError(f"iterate: {err}".replace("closed_loop.", "iterate.")) from err


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep: run the experiment once per value of ``parameter`` (``"section.key"``, e.g.
    ``"learning.alpha"`` or ``"controller.knots"``). Empty ``parameter``: no sweep. Runs that
    share data (same plant, excitation and learning sections) reuse it, and the same fitted
    surrogate where the surrogate section is the same too."""

    parameter: str = ""
    values: tuple[typing.Any, ...] = ()

    def __post_init__(self):
        if bool(self.parameter) != bool(self.values):
            raise ValueError(f"sweep needs both parameter and values; got "
                             f"parameter={self.parameter!r}, values={self.values!r}")
        if self.parameter:
            section, _, key = self.parameter.partition(".")
            if not key or section in ("sweep", "name"):
                raise ValueError(f"sweep.parameter must be 'section.key'; got {self.parameter!r}")


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    name: str = "paper_dof2"
    plant: PlantConfig = PlantConfig()
    excitation: ExcitationConfig = ExcitationConfig()
    learning: LearningConfig = LearningConfig()
    surrogate: SurrogateConfig = SurrogateConfig()
    controller: ControllerConfig = ControllerConfig()
    closed_loop: ClosedLoopConfig = ClosedLoopConfig()
    guard: GuardConfig = GuardConfig()
    iterate: IterateConfig = IterateConfig()
    sweep: SweepConfig = SweepConfig()

    def __post_init__(self):
        # Cross-section checks: build the controller settings once to validate knots etc.
        self.controller_settings()
        if "gradient" in self.controller.solver and self.surrogate.kind != "mlp":
            raise ValueError(f"controller.solver = {self.controller.solver!r} needs a smooth "
                             f"surrogate (surrogate.kind = 'mlp'); got {self.surrogate.kind!r}")

    def controller_settings(self) -> ControllerSettings:
        """The controller's static settings: [controller] plus the horizon and moment
        settings of [learning], which must be the same at training and at control time."""
        lrn = self.learning
        return ControllerSettings(
            horizon=lrn.horizon, n_moments=lrn.n_moments, smoothing=lrn.smoothing,
            n_subwindows=lrn.n_subwindows, **_shared_fields(self.controller, ControllerSettings),
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def with_value(self, parameter: str, value) -> "ExperimentConfig":
        """This config with ``parameter`` (``"section.key"``) set to ``value``, validated."""
        section, _, key = parameter.partition(".")
        data = self.to_dict()
        if section not in data or not isinstance(data[section], dict):
            raise ValueError(f"unknown config section {section!r} in {parameter!r}")
        data[section] = {**data[section], key: value}
        return config_from_dict(data)

    def sweep_configs(self) -> list["ExperimentConfig"]:
        """One config per sweep value (named ``<name>_<key>=<value>``), without the sweep."""
        sw = self.sweep
        key = sw.parameter.partition(".")[2]
        configs = []
        for value in sw.values:
            cfg = self.with_value(sw.parameter, value)
            label = "-".join(map(str, value)) if isinstance(value, (list, tuple)) else value
            configs.append(dataclasses.replace(cfg, name=f"{self.name}_{key}={label}",
                                               sweep=SweepConfig()))
        return configs


def _coerce(value, annotation, where: str):
    """Check / convert one TOML value against a dataclass field annotation."""
    origin = typing.get_origin(annotation)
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


def _build(cls, table: dict, where: str):
    if not isinstance(table, dict):
        raise ValueError(f"[{where}] must be a table; got {table!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - fields)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in [{where}]; known keys: {sorted(fields)}")
    kwargs = {}
    for key, value in table.items():
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            kwargs[key] = _build(hint, value, key)
        else:
            kwargs[key] = _coerce(value, hint, f"{where}.{key}" if where else key)
    return cls(**kwargs)


def config_from_dict(data: dict) -> ExperimentConfig:
    """Validate a nested dict (as read from TOML) into an :class:`ExperimentConfig`."""
    return _build(ExperimentConfig, data, "")


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a TOML config file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file not found: {str(path)!r}")
    with path.open("rb") as handle:
        try:
            data = tomllib.load(handle)
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"config {str(path)!r} is not valid TOML: {err}") from err
    return config_from_dict(data)
