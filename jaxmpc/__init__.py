"""jaxmpc: data-driven economic NMPC by cost-function identification (Alamir), in JAX.

Notation (used throughout):

* ``y: (T, n_y)`` outputs, ``u: (T, n_u)`` inputs; ``y[k]`` measured at time ``k tau``, then
  ``u[k]`` held on ``[k tau, (k+1) tau)``.
* ``N`` horizon; a decision at ``k`` sees ``y[k-N+1..k]``, ``u[k-N..k-1]`` and chooses
  ``u[k..k+N-1]``, scored on ``y[k+1..k+N]``.
* ``m`` moments per signal; features ``(m * (n_y + 2 n_u),)``.
* ``p: (n_knots, n_u)`` knot values of the piecewise-linear future input.
* ``key``: a ``jax.random`` key; every random draw takes one.
"""

from jaxmpc.closed_loop import BatchedClosedLoop, ClosedLoopResult, batched_closed_loop, closed_loop
from jaxmpc.controller import Controller, ControllerSettings, Decision, make_controller
from jaxmpc.costs import check_cost, economic_cost, tracking_cost, with_output_bounds
from jaxmpc.excitation import Excitation, random_piecewise_constant, random_pulse_train
from jaxmpc.features import MomentFeatures, moment_features, moment_matrix
from jaxmpc.guard import Guard, GuardSettings
from jaxmpc.optimisers import SOLVERS, Search, SearchResult, multistart, register_solver
from jaxmpc.parameterisation import InputProfile
from jaxmpc.plant import PlantSpec
from jaxmpc.receding_horizon import PlanState, receding_horizon_step
from jaxmpc.registry import CostRef, PlantRef, resolve_factory
from jaxmpc.surrogates import (
    SURROGATES,
    ForestSettings,
    SurrogateKind,
    get_surrogate,
    register_surrogate,
)
from jaxmpc.live import LiveController, load_recording
from jaxmpc.learning_set import (
    SPLITS,
    LearningSet,
    LearningSettings,
    Split,
    build_learning_set,
    regressor,
    shuffled_window_split,
    time_block_split,
    train_test_split,
)
from jaxmpc.optimisers.torczon import (
    TorczonResult,
    TorczonState,
    multistart_torczon,
    torczon,
    torczon_init,
    torczon_step,
)
from jaxmpc.parameterisation import interpolation_matrix, piecewise_linear_profile
from jaxmpc.persistence import load_controller, save_controller
from jaxmpc.plant import PLANT_OK, PLANT_SOLVE_FAILED, Plant, simulate, step_plant, vector_field_plant
from jaxmpc.plants import bailey_cstr, chemostat, chemostat_spec, cstr_spec
from jaxmpc.optimisers.gradient import multistart_gradient, projected_gradient, refine
from jaxmpc.surrogates import ClusteredForest, ForestParams, fit_forest, forest_predict, forest_to_jax
from jaxmpc.surrogates.mlp import MLPParams, MLPTrainSettings, check_mlp_params, fit_mlp, mlp_predict

from jaxmpc._version import __version__

# The layer above the library: configs, and a controller trained from one in one call.
from jaxmpc.config import ExperimentConfig, config_from_dict, load_config
from jaxmpc.gate import CheckSettings
from jaxmpc.iterate import IterateConfig, RoundRecord
from jaxmpc.pipeline import Evaluation, Trained, evaluate, train
from jaxmpc.scenarios import ClosedLoopConfig, Scenarios
from jaxmpc.experiment import run_experiment, run_sweep

__all__ = [
    "CheckSettings",
    "ClosedLoopConfig",
    "Evaluation",
    "ExperimentConfig",
    "IterateConfig",
    "RoundRecord",
    "SPLITS",
    "Scenarios",
    "Split",
    "Trained",
    "config_from_dict",
    "evaluate",
    "load_config",
    "run_experiment",
    "run_sweep",
    "shuffled_window_split",
    "time_block_split",
    "train",
    "SOLVERS",
    "SURROGATES",
    "CostRef",
    "Excitation",
    "ForestSettings",
    "Guard",
    "GuardSettings",
    "InputProfile",
    "LearningSettings",
    "MomentFeatures",
    "PlanState",
    "PlantRef",
    "PlantSpec",
    "Search",
    "SearchResult",
    "SurrogateKind",
    "chemostat_spec",
    "cstr_spec",
    "get_surrogate",
    "multistart",
    "receding_horizon_step",
    "register_solver",
    "register_surrogate",
    "resolve_factory",
    "PLANT_OK",
    "PLANT_SOLVE_FAILED",
    "BatchedClosedLoop",
    "ClosedLoopResult",
    "ClusteredForest",
    "Controller",
    "ControllerSettings",
    "Decision",
    "ForestParams",
    "LearningSet",
    "LiveController",
    "MLPParams",
    "MLPTrainSettings",
    "Plant",
    "TorczonResult",
    "TorczonState",
    "__version__",
    "bailey_cstr",
    "chemostat",
    "batched_closed_loop",
    "build_learning_set",
    "check_cost",
    "check_mlp_params",
    "closed_loop",
    "economic_cost",
    "tracking_cost",
    "with_output_bounds",
    "fit_forest",
    "fit_mlp",
    "forest_predict",
    "forest_to_jax",
    "interpolation_matrix",
    "load_controller",
    "load_recording",
    "make_controller",
    "mlp_predict",
    "moment_features",
    "moment_matrix",
    "multistart_gradient",
    "multistart_torczon",
    "piecewise_linear_profile",
    "projected_gradient",
    "random_piecewise_constant",
    "random_pulse_train",
    "refine",
    "regressor",
    "save_controller",
    "simulate",
    "step_plant",
    "torczon",
    "torczon_init",
    "torczon_step",
    "train_test_split",
    "vector_field_plant",
]
