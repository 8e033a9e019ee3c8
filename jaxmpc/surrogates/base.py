"""The surrogate protocol and its registry.

A surrogate kind is a value ([`SurrogateKind`][jaxmpc.surrogates.base.SurrogateKind]): how to fit it from a learning set, how
to predict one cost, and how to turn its parameters into named arrays and back (for
[`jaxmpc.persistence`][jaxmpc.persistence]). Kinds are registered by name in `SURROGATES`
([`register_surrogate`][jaxmpc.surrogates.base.register_surrogate]); a config names one (``[surrogate] kind``) and its settings
table (``[surrogate.<kind>]``) builds the kind's own settings dataclass. Nothing above this
module branches on a kind's name: a user's own surrogate, once registered, is fitted,
searched, saved and loaded like the built-in forest and MLP.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple


class Fitted(NamedTuple):
    """What a kind's ``fit`` returns: JAX ``params`` for ``predict``, the ``host_model``
    it came from (e.g. the scikit-learn forest; ``None`` if there is none), and the
    ``choices`` a held-out score made (settings overrides, e.g. the MLP's early-stopping
    epoch as ``{"max_epochs": ...}``), which a fit on every row reuses
    (``[learning] deploy = "all_rows"``)."""

    params: Any
    host_model: Any
    choices: dict = {}


@dataclasses.dataclass(frozen=True, eq=False)
class SurrogateKind:
    """A surrogate, as values.

    Attributes:
        name: the registry name (``[surrogate] kind`` in a config).
        settings: the frozen dataclass of its fit settings (``[surrogate.<name>]``).
        params_type: the type of its parameters (a pytree), to find the kind of a params
            value when saving it.
        fit: ``fit(features: (n, n_features), labels: (n,), settings, progress) -> Fitted``.
        predict: ``predict(params, features: (n_features,)) -> scalar`` (pure, jit-able).
        to_arrays: ``params -> (arrays: dict[str, np.ndarray], static: JSON-able dict)``.
        from_arrays: ``(arrays, static) -> params``; raises ``ValueError`` on a bad file.
        mean_params: ``params -> params`` predicting the plain mean (no spread penalty), for
            fit diagnostics; identity where there is no spread.
        differentiable: ``predict`` has useful gradients (gradient searches allowed).
        refit: ``refit(params, features, labels, settings, progress) -> Fitted``: continue
            from fitted ``params`` on new rows (``[iterate] warm_start``); ``None``: the kind
            can only be fitted afresh.
        smoke_settings: overrides of ``settings`` for a tiny, fast fit (smoke tests and
            quick benchmarks), e.g. ``{"n_estimators": 5}``.
        host_predict: ``host_predict(params, host_model) -> (row: (n_features,) ndarray ->
            float)``, one row on the host without JAX, as a Python stack would evaluate it
            (scikit-learn's predict, NumPy): the baseline of the speed benchmarks;
            ``None``: none.
        time_aware: ``fit`` and ``refit`` take the keywords ``decision_index`` (the rows'
            decision indices, in record order) and ``gap`` (samples), to hold out rows by
            time.
        deploy_settings: ``deploy_settings(settings, choices) -> settings`` of a fit on every
            row that reuses a scored fit's ``choices`` (``None``: the same settings).
    """

    name: str
    settings: type
    params_type: type
    fit: Callable[..., Fitted]
    predict: Callable[[Any, Any], Any]
    to_arrays: Callable[[Any], tuple[dict, dict]]
    from_arrays: Callable[[dict, dict], Any]
    mean_params: Callable[[Any], Any] = lambda params: params
    differentiable: bool = False
    refit: Callable[..., Fitted] | None = None
    smoke_settings: dict = dataclasses.field(default_factory=dict)
    host_predict: Callable[[Any, Any], Callable] | None = None
    time_aware: bool = False
    deploy_settings: Callable[[Any, dict], Any] | None = None

    def smoke_overrides(self) -> dict:
        """``smoke_settings`` as dotted config overrides (``"surrogate.<name>.<key>"``)."""
        return {f"surrogate.{self.name}.{k}": v for k, v in self.smoke_settings.items()}


#: Surrogate kinds by name; add one with [`register_surrogate`][jaxmpc.surrogates.base.register_surrogate].
SURROGATES: dict[str, SurrogateKind] = {}


def register_surrogate(kind: SurrogateKind) -> SurrogateKind:
    """Register ``kind`` under ``kind.name`` (replacing one of the same name)."""
    if not isinstance(kind, SurrogateKind):
        raise ValueError(f"register_surrogate needs a SurrogateKind; got {kind!r}")
    if not dataclasses.is_dataclass(kind.settings):
        raise ValueError(f"surrogate {kind.name!r}: settings must be a dataclass; "
                         f"got {kind.settings!r}")
    SURROGATES[kind.name] = kind
    return kind


def get_surrogate(name: str) -> SurrogateKind:
    """The registered kind ``name``; ``ValueError`` naming the known kinds otherwise."""
    if name not in SURROGATES:
        raise ValueError(f"unknown surrogate kind {name!r}; registered: {sorted(SURROGATES)}")
    return SURROGATES[name]


def kind_of(params) -> SurrogateKind:
    """The registered kind whose parameters ``params`` are (by the params' type)."""
    for kind in SURROGATES.values():
        if kind.params_type is type(params):
            return kind
    raise ValueError(f"no registered surrogate has parameters of type {type(params).__name__}")


def check_arrays(arrays: dict, names, where: str) -> None:
    """Raise ``ValueError`` unless every name is in ``arrays``."""
    missing = [n for n in names if n not in arrays]
    if missing:
        raise ValueError(f"{where}: missing array(s) {missing}")

