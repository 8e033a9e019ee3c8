"""Cost surrogates. Each is a pytree of parameters and a pure ``predict(params, features)``
returning the predicted horizon cost (scalar) for one regressor ``features: (n_features,)``."""

from jaxmpc.surrogates.forest import (
    ClusteredForest,
    ForestParams,
    fit_forest,
    forest_predict,
    forest_to_jax,
)

__all__ = ["ClusteredForest", "ForestParams", "fit_forest", "forest_predict", "forest_to_jax"]
from jaxmpc.surrogates.mlp import (  # noqa: E402
    MLPParams,
    MLPTrainSettings,
    check_mlp_params,
    fit_mlp,
    mlp_predict,
)

__all__ += ["MLPParams", "MLPTrainSettings", "check_mlp_params", "fit_mlp", "mlp_predict"]
