"""Cost surrogates. Each is a pytree of parameters and a pure ``predict(params, features)``
returning the predicted horizon cost (scalar) for one regressor ``features: (n_features,)``,
registered as a [`SurrogateKind`][jaxmpc.surrogates.base.SurrogateKind] (importing this package
registers the forest and the MLP)."""

from jaxmpc.surrogates.base import (
    SURROGATES,
    Fitted,
    SurrogateKind,
    get_surrogate,
    kind_of,
    register_surrogate,
)
from jaxmpc.surrogates.forest import (
    ClusteredForest,
    ForestParams,
    ForestSettings,
    fit_forest,
    forest_predict,
    forest_to_jax,
)
from jaxmpc.surrogates.mlp import (
    MLPParams,
    MLPTrainSettings,
    check_mlp_params,
    fit_mlp,
    mlp_predict,
)

__all__ = [
    "SURROGATES", "ClusteredForest", "Fitted", "ForestParams", "ForestSettings",
    "MLPParams", "MLPTrainSettings", "SurrogateKind", "check_mlp_params", "fit_forest",
    "fit_mlp", "forest_predict", "forest_to_jax", "get_surrogate", "kind_of", "mlp_predict",
    "register_surrogate",
]
