"""The methods a config can choose (``[controller] method``), as values in one registry.

A [`Method`][jaxmpc.methods.Method] says what differs between cost identification, learned-dynamics MPC, a
known model and DeePC, and nothing else: the rows it learns from in a record, how it fits
its parameters on training rows, how its test rows are predicted (for the fit diagnostics)
and the controller it builds. The pipeline ([`jaxmpc.pipeline`][jaxmpc.pipeline]) gives every method the
same excitation, the same iterative rounds judged by check runs on the plant, the same
scenarios and the same closed loop; a method's learning step is its ``fit``.

Each method's own settings are the table ``[controller.<name>]`` (its ``settings``
dataclass); the planning settings (``[controller.profile]``, ``[controller.search]``,
``move_penalty``) are shared. A user's method, once registered ([`register_method`][jaxmpc.methods.register_method]),
is chosen, trained, evaluated and studied as the built-in ones are.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np

from jaxmpc._lazy import jax, jnp
from jaxmpc.controller import make_controller
from jaxmpc.learned_dynamics import (
    NarxSettings,
    fit_narx,
    make_learned_dynamics_controller,
    narx_learning_set,
    narx_predict_rows,
)
from jaxmpc.learning_set import LearningSet, build_learning_set
from jaxmpc.model_controller import ModelControllerSettings, make_model_controller
from jaxmpc.planner import make_planner
from jaxmpc.registry import PlantRef


@dataclasses.dataclass(frozen=True, eq=False)
class Method:
    """A control method, as values (every callable takes the prepared setup first:
    [`jaxmpc.pipeline_steps.Setup`][jaxmpc.pipeline_steps.Setup], with its ``config``, ``plant`` and ``cost``).

    Attributes:
        name: the registry name (``[controller] method``).
        settings: the dataclass of its table ``[controller.<name>]`` (``None``: no table).
        rows: ``rows(setup, y: (T, n_y), u: (T, n_u)) -> LearningSet``: what it learns from
            in one record (``decision_index`` the sample of each row, for the split).
        fit: ``fit(setup, rows, train: (n,), init, progress, choices=None) -> (params,
            host_model, choices)`` on the training rows ``train`` (``init``: parameters to
            continue from, or ``None``). A scored fit returns the ``choices`` its held-out
            rows made (e.g. the epochs); given ``choices``, it is a fit on every row that
            reuses them (``[learning] deploy = "all_rows"``). ``None``: the method learns
            nothing (its ``params`` are ``None``).
        predict_rows: ``predict_rows(setup, params, features) -> (n, ...)``, the labels of
            rows as the fit predicts them (test diagnostics); ``None``: the method predicts
            no labels (no test scores).
        controller: ``controller(setup, params) -> RecedingHorizon``.
        seed_parameter: ``seed_parameter(config) -> ("dotted.path", value) | None``: the
            fit's seed and where the config sets it (``[iterate.check] candidates`` vary
            it).
        can_refit: ``can_refit(config) -> bool``: ``fit`` continues from ``init``
            (``[iterate] warm_start``).
        differentiable: ``differentiable(config) -> bool``: the objective has useful
            gradients (gradient searches allowed).
        host: the controller runs on the host, outside jit (one decision at a time).
    """

    name: str
    settings: type | None
    rows: Callable[..., LearningSet]
    fit: Callable[..., tuple] | None
    predict_rows: Callable[..., Any] | None
    controller: Callable[..., Any]
    seed_parameter: Callable[[Any], tuple[str, int] | None] = lambda config: None
    can_refit: Callable[[Any], bool] = lambda config: False
    differentiable: Callable[[Any], bool] = lambda config: True
    host: bool = False

    @property
    def learns(self) -> bool:
        return self.fit is not None


#: The methods by name; add one with [`register_method`][jaxmpc.methods.register_method].
METHODS: dict[str, Method] = {}


def register_method(method: Method) -> Method:
    """Register ``method`` under ``method.name`` (replacing one of the same name)."""
    if not isinstance(method, Method):
        raise ValueError(f"register_method needs a Method; got {method!r}")
    if method.settings is not None and not dataclasses.is_dataclass(method.settings):
        raise ValueError(f"method {method.name!r}: settings must be a dataclass; got "
                         f"{method.settings!r}")
    METHODS[method.name] = method
    return method


def get_method(name: str) -> Method:
    """The registered method ``name``; ``ValueError`` naming the known ones otherwise."""
    if name not in METHODS:
        raise ValueError(f"controller.method must be one of {sorted(METHODS)}; got {name!r}")
    return METHODS[name]


@dataclasses.dataclass(frozen=True)
class MethodChoice:
    """``[controller] method`` and its settings (a value of ``METHODS[name].settings``,
    from the table ``[controller.<name>]``; ``None`` for a method without one)."""

    name: str = "cost_identification"
    settings: Any = None

    def __post_init__(self):
        method = get_method(self.name)
        if method.settings is None:
            if self.settings is not None:
                raise ValueError(f"method {self.name!r} has no settings; got "
                                 f"{self.settings!r}")
            return
        if self.settings is None:
            object.__setattr__(self, "settings", method.settings())
        if not isinstance(self.settings, method.settings):
            raise ValueError(f"controller.{self.name} must be {method.settings.__name__}; "
                             f"got {self.settings!r}")

    @property
    def method(self) -> Method:
        return get_method(self.name)


def planner_of(setup, cold_start: bool = False):
    """The planner of ``[controller]`` (profile, search, move penalty) in the plant's box."""
    c = setup.config.controller
    return make_planner(c.profile, c.search, setup.plant.u_lo, setup.plant.u_hi,
                        c.move_penalty, cold_start)


# ---- cost identification (the paper's method): a learned cost over moment features ----

def _windows(setup, y, u) -> LearningSet:
    config = setup.config
    return build_learning_set(y, u, config.features, setup.cost,
                              stride=config.learning.stride)


def time_of(setup, rows: LearningSet, train) -> dict:
    """The ``decision_index`` and ``gap`` keywords of a time-aware fit: the training rows'
    decision indices and the split's gap of ``3 N`` samples."""
    return {"decision_index": np.asarray(rows.decision_index)[train],
            "gap": 3 * setup.config.features.horizon}


def _fit_surrogate(setup, rows: LearningSet, train, init, progress, choices=None):
    kind, settings = setup.surrogate, setup.config.surrogate.settings
    if choices is not None and kind.deploy_settings is not None:
        settings = kind.deploy_settings(settings, choices)
    data = (rows.features[train], rows.labels[train], settings, progress)
    extra = time_of(setup, rows, train) if kind.time_aware else {}
    fitted = kind.fit(*data, **extra) if init is None else kind.refit(init, *data, **extra)
    return fitted.params, fitted.host_model, dict(fitted.choices)


def _predict_costs(setup, params, features):
    kind = setup.surrogate
    mean_params = kind.mean_params(params)
    predict_rows = jax.jit(jax.vmap(lambda f: kind.predict(mean_params, f)))
    return np.asarray(predict_rows(jnp.asarray(features)))


def _cost_controller(setup, params):
    plant = setup.plant
    return make_controller(setup.config.controller, setup.surrogate.predict, plant.u_lo,
                           plant.u_hi, plant.n_y)


def _surrogate_seed(config):
    choice = config.surrogate
    fields = {f.name for f in dataclasses.fields(choice.settings)}
    return ((f"surrogate.{choice.kind}.seed", choice.settings.seed) if "seed" in fields
            else None)


COST_IDENTIFICATION = register_method(Method(
    name="cost_identification", settings=None, rows=_windows, fit=_fit_surrogate,
    predict_rows=_predict_costs, controller=_cost_controller, seed_parameter=_surrogate_seed,
    can_refit=lambda config: config.surrogate.registered_kind.refit is not None,
    differentiable=lambda config: config.surrogate.registered_kind.differentiable))


# ---- learned dynamics: a NARX ensemble rolled out over the horizon ----

def _narx_settings(setup) -> NarxSettings:
    return setup.config.method.settings


def _narx_rows(setup, y, u) -> LearningSet:
    s = _narx_settings(setup)
    return narx_learning_set(y, u, s.y_lags, s.u_lags)


def _fit_narx(setup, rows: LearningSet, train, init, progress, choices=None):
    plant = setup.plant
    return (fit_narx(rows, train, _narx_settings(setup), plant.n_y, plant.n_u, progress),
            None, {})


def _narx_controller(setup, params):
    return make_learned_dynamics_controller(_narx_settings(setup), planner_of(setup),
                                            setup.cost, setup.plant.n_y)


LEARNED_DYNAMICS = register_method(Method(
    name="learned_dynamics", settings=NarxSettings, rows=_narx_rows, fit=_fit_narx,
    predict_rows=lambda setup, params, features: np.asarray(
        narx_predict_rows(params, features)),
    controller=_narx_controller,
    seed_parameter=lambda config: ("controller.learned_dynamics.mlp.seed",
                                   config.method.settings.mlp.seed)))


# ---- a known model: the true plant or a user's ----

@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """``[controller.model]``: the model the controller plans on.

    Attributes:
        plant: the model (``[controller.model.plant]``, a plant reference as ``[plant]``);
            empty: the config's plant itself (the perfect-model reference).
        cold_start: a second start from the box centre at every decision (needs
            ``controller.search.n_starts >= 2``).
    """

    plant: PlantRef = PlantRef()
    cold_start: bool = False

    def model(self, setup):
        """The model plant: ``plant`` built (from the config's folder) or the setup's."""
        if not (self.plant.name or self.plant.factory):
            return setup.plant
        return self.plant.build(setup.config.base_dir).plant


def _model_controller(setup, params):
    c, s = setup.config.controller, setup.config.method.settings
    settings = ModelControllerSettings(c.profile, c.search, s.cold_start, c.move_penalty)
    return make_model_controller(settings, s.model(setup), setup.cost)


MODEL = register_method(Method(
    name="model", settings=ModelSettings,
    rows=lambda setup, y, u: narx_learning_set(y, u, 1, 1), fit=None, predict_rows=None,
    controller=_model_controller))


# ---- economic DeePC: the data themselves as the predictor (host-side, cvxpy) ----

def _samples(setup, y, u) -> LearningSet:
    """One row ``[y[k], u[k]]`` per sample: DeePC's Hankel columns are cut from runs of
    consecutive training rows."""
    y, u = np.asarray(y, float), np.asarray(u, float)
    return LearningSet(np.concatenate([y, u], axis=1), np.zeros(y.shape[0]),
                       np.arange(y.shape[0]))


def _fit_deepc(setup, rows: LearningSet, train, init, progress, choices=None):
    from jaxmpc.deepc import DeePC

    train = np.sort(np.asarray(train))
    k = np.asarray(rows.decision_index)[train]
    breaks = np.flatnonzero(np.diff(k) != 1) + 1
    n_y = setup.plant.n_y
    segments = [rows.features[run] for run in np.split(train, breaks)]
    plant, controller = setup.plant, setup.config.controller
    deepc = DeePC(setup.config.method.settings, [seg[:, :n_y] for seg in segments],
                  [seg[:, n_y:] for seg in segments], controller.profile, setup.cost,
                  plant.u_lo, plant.u_hi)
    return deepc, None, {}


def _deepc_controller(setup, params):
    from jaxmpc.deepc import DeePCController

    plant = setup.plant
    return DeePCController(setup.config.controller.profile, plant.u_lo, plant.u_hi, plant.n_y)


def _deepc_settings():
    from jaxmpc.deepc import DeePCSettings

    return DeePCSettings


DEEPC = register_method(Method(
    name="deepc", settings=_deepc_settings(), rows=_samples, fit=_fit_deepc,
    predict_rows=None, controller=_deepc_controller, host=True))


__all__ = ["COST_IDENTIFICATION", "DEEPC", "LEARNED_DYNAMICS", "METHODS", "MODEL", "Method",
           "MethodChoice", "ModelSettings", "get_method", "planner_of", "register_method"]
