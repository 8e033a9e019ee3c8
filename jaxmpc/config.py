"""Experiment configuration: a TOML file validated into the library's own settings values.

Every section is built straight from the dataclass that the library uses, so each setting is
declared, defaulted and checked in exactly one place:

=====================  ======================================================
``[plant]``            [`jaxmpc.registry.PlantRef`][jaxmpc.registry.PlantRef] (``[plant.options]``)
``[cost]``             [`jaxmpc.registry.CostRef`][jaxmpc.registry.CostRef] (``[cost.options]``)
``[excitation]``       [`jaxmpc.excitation.Excitation`][jaxmpc.excitation.Excitation]
``[features]``         [`jaxmpc.features.MomentFeatures`][jaxmpc.features.MomentFeatures] (learning set and controller)
``[learning]``         [`jaxmpc.learning_set.LearningSettings`][jaxmpc.learning_set.LearningSettings]
``[surrogate]``        ``kind`` and one table ``[surrogate.<kind>]``: the registered kind's
                       settings (`ForestSettings`,
                       `MLPTrainSettings`, or a user's)
``[controller]``       ``method`` ([`jaxmpc.methods`][jaxmpc.methods]; default ``cost_identification``) and
                       its table ``[controller.<method>]``, beside the planning settings
                       [`jaxmpc.controller.ControllerSettings`][jaxmpc.controller.ControllerSettings] with
                       ``[controller.profile]`` ([`InputProfile`][jaxmpc.parameterisation.InputProfile])
                       and ``[controller.search]`` ([`Search`][jaxmpc.optimisers.search.Search])
``[guard]``            [`jaxmpc.guard.GuardSettings`][jaxmpc.guard.GuardSettings]
``[closed_loop]``      [`jaxmpc.scenarios.ClosedLoopConfig`][jaxmpc.scenarios.ClosedLoopConfig] (the scenarios)
``[iterate]``          [`jaxmpc.settings.IterateConfig`][jaxmpc.settings.IterateConfig] with ``[iterate.check]``
                       ([`CheckSettings`][jaxmpc.settings.CheckSettings]; its presence is the switch)
``[sweep]``            [`SweepConfig`][jaxmpc.settings.SweepConfig]
``[study]``            [`StudyConfig`][jaxmpc.settings.StudyConfig] (a setting as a distribution,
                       [`jaxmpc.study`][jaxmpc.study])
=====================  ======================================================

The horizon is ``[features] horizon``, shared by the learning set, the profile and the
controller. A config is validated when it is built, before anything is traced; an unknown
section or key, or a bad value, raises ``ValueError`` naming ``section.key``. What needs the
plant (initial states' length, a cost's shapes, the guard's fallback) is checked by
`jaxmpc.pipeline.prepare`, still before any data are generated.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from pathlib import Path


from jaxmpc._checks import path_name
from jaxmpc.outputs import folder_name
from jaxmpc.config_files import (  # noqa: F401  (the config's file side, re-exported)
    BUILTIN_DIR,
    builtin_settings,
    config_chain,
    config_path,
    describe,
    factory_files,
    merge,
    read_config_table,
)
from jaxmpc.controller import ControllerSettings
from jaxmpc.excitation import Excitation
from jaxmpc.features import MomentFeatures
from jaxmpc.guard import GuardSettings
from jaxmpc.learning_set import LearningSettings
from jaxmpc.methods import METHODS, MethodChoice
from jaxmpc.parameterisation import InputProfile
from jaxmpc.registry import CostRef, PlantRef
from jaxmpc.settings import IterateConfig, StudyConfig, SweepConfig
from jaxmpc.scenarios import ClosedLoopConfig
from jaxmpc.table_builder import build_from_table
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
    def registered_kind(self):
        """The registered `SurrogateKind` named by ``kind``."""
        return get_surrogate(self.kind)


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
    module docstring). ``source`` is the table it was read from, ``base_dir`` the config
    file's folder (relative factory paths of a table built in Python start there) and
    ``files`` the config files read (the file and its ``base`` chain). Build with
    [`config_from_dict`][jaxmpc.config.config_from_dict] or [`load_config`][jaxmpc.config.load_config]."""

    name: str
    plant: PlantRef
    cost: CostRef
    excitation: Excitation
    features: MomentFeatures
    learning: LearningSettings
    surrogate: SurrogateChoice
    controller: ControllerSettings
    method: MethodChoice
    guard: GuardSettings
    closed_loop: ClosedLoopConfig
    iterate: IterateConfig
    sweep: SweepConfig
    study: StudyConfig
    source: dict
    base_dir: str = "."
    files: tuple[str, ...] = ()

    def __post_init__(self):
        if self.controller.search.needs_gradient and not self.method.method.differentiable(self):
            what = (f"surrogate; surrogate.kind = {self.surrogate.kind!r}"
                    if self.method.name == "cost_identification"
                    else f"objective; controller.method = {self.method.name!r}")
            raise ValueError(f"controller.search.solver = {self.controller.search.solver!r} "
                             f"needs a differentiable {what} is not")

    def input_files(self) -> list[Path]:
        """Every file this config reads: its config files and its factory files (absolute);
        an output folder may not be or contain any of them ([`jaxmpc.outputs`][jaxmpc.outputs])."""
        return ([Path(f).resolve() for f in self.files]
                + factory_files(self.source, Path(self.base_dir)))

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
        return config_from_dict(data, self.base_dir, self.files)

    def sweep_configs(self) -> list["ExperimentConfig"]:
        """One config per sweep value (named ``<name>_<key>=<value>``), without the sweep."""
        sw = self.sweep
        key = sw.parameter.rpartition(".")[2]
        configs = []
        for value in sw.values:
            label = folder_name("-".join(map(str, value)) if isinstance(value, (list, tuple))
                                else str(value))  # a run's name is a folder name
            data = self.with_value(sw.parameter, value).to_dict()
            data.pop("sweep", None)
            data["name"] = f"{self.name}_{key}={label}"
            configs.append(config_from_dict(data, self.base_dir, self.files))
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
    settings = build_from_table(SURROGATES[kind].settings, table.get(kind, {}), f"surrogate.{kind}",
                      features_inject)
    return SurrogateChoice(kind, settings)


def _controller(table, inject) -> tuple[ControllerSettings, MethodChoice]:
    """``[controller]``: the planning settings, and ``method`` with its table
    ``[controller.<method>]``."""
    if not isinstance(table, dict):
        raise ValueError(f"[controller] must be a table; got {table!r}")
    table = dict(table)
    name = table.pop("method", "cost_identification")
    if not isinstance(name, str) or name not in METHODS:
        raise ValueError(f"controller.method must be one of {sorted(METHODS)}; got {name!r}")
    for other in sorted(set(table) & (set(METHODS) - {name})):
        raise ValueError(f"[controller.{other}] is the table of method {other!r}, but "
                         f"controller.method = {name!r}; rename it [controller.{name}] or "
                         f"set method = {other!r}")
    own = table.pop(name, {})
    method = METHODS[name]
    if method.settings is None:
        if own:
            raise ValueError(f"method {name!r} has no table [controller.{name}]")
        choice = MethodChoice(name)
    else:
        choice = MethodChoice(name, build_from_table(method.settings, own,
                                                     f"controller.{name}", inject))
    return build_from_table(ControllerSettings, table, "controller", inject), choice


def config_from_dict(data: dict, base_dir: str | Path = ".",
                     files=()) -> ExperimentConfig:
    """Validate a nested dict (as read from TOML) into an [`ExperimentConfig`][jaxmpc.config.ExperimentConfig]
    (``files``: the config files it was read from, if any).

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
    built = {key: build_from_table(cls, data.get(key, {}), key) for key, cls in SECTIONS.items()}
    features = built["features"]
    inject = {InputProfile: {"horizon": features.horizon},
              ControllerSettings: {"features": features}}
    controller, method = _controller(data.get("controller", {}), inject)
    surrogate = _surrogate(data.get("surrogate", {}), inject)
    source = {k: copy.deepcopy(v) for k, v in data.items() if k != "name"}
    return ExperimentConfig(name=name, surrogate=surrogate, controller=controller, method=method,
                            source=source, base_dir=str(base_dir),
                            files=tuple(map(str, files)), **built)


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a TOML config file, or a built-in setting by name
    ([`builtin_settings`][jaxmpc.config_files.builtin_settings]), with its ``base`` chain
    ([`config_chain`][jaxmpc.config_files.config_chain]). A relative factory path starts at the folder
    of the file that names it. ``ValueError`` naming the file and ``section.key`` for a bad
    config."""
    path = config_path(path)
    data, files = config_chain(path)
    try:
        return config_from_dict(data, path.resolve().parent, files=files)
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from err
