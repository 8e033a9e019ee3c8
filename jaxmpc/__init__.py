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

# The names below are imported when first used (PEP 562): ``import jaxmpc`` and the command
# line's ``--version``, ``--help``, ``list`` and ``new`` load no numerical library; the
# first use of, say, ``jaxmpc.train`` imports its module (and JAX) then.
import importlib
import sys
import types

from jaxmpc._version import __version__

#: ``{module: names}`` of the front door, each imported from its module on first use: a
#: config and the pipeline, a plant and a cost, a controller and how it runs, the settings a
#: library user builds by hand, and the registries. The rest lives in namespaces:
#: [`jaxmpc.controllers`][jaxmpc.controllers] (the control layer), [`jaxmpc.search`][jaxmpc.search] (the searches),
#: [`jaxmpc.surrogates`][jaxmpc.surrogates], [`jaxmpc.plants`][jaxmpc.plants] (the example plants), and the modules
#: themselves ([`jaxmpc.learning_set`][jaxmpc.learning_set], [`jaxmpc.features`][jaxmpc.features], ...).
_EXPORTS = {
    "jaxmpc.config": ("ExperimentConfig", "config_from_dict", "load_config"),
    "jaxmpc.pipeline": ("Evaluation", "Trained", "evaluate", "train"),
    "jaxmpc.experiment": ("run_experiment", "run_sweep"),
    "jaxmpc.study": ("run_study",),
    "jaxmpc.plant": ("Plant", "PlantSpec", "simulate", "vector_field_plant"),
    "jaxmpc.plants": ("chemostat_spec", "cstr_spec"),
    "jaxmpc.registry": ("CostRef", "PlantRef"),
    "jaxmpc.costs": ("check_cost", "economic_cost", "tracking_cost"),
    "jaxmpc.controller": ("Controller", "ControllerSettings", "make_controller"),
    "jaxmpc.closed_loop": ("batched_closed_loop", "closed_loop"),
    "jaxmpc.live": ("LiveController", "load_recording"),
    "jaxmpc.persistence": ("load_controller", "save_controller"),
    "jaxmpc.features": ("MomentFeatures",),
    "jaxmpc.parameterisation": ("InputProfile",),
    "jaxmpc.excitation": ("Excitation",),
    "jaxmpc.optimisers": ("Search", "register_solver"),
    "jaxmpc.surrogates": ("SurrogateKind", "register_surrogate"),
    "jaxmpc.methods": ("register_method",),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_MODULE_OF]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:  # a namespace (jaxmpc.plants, jaxmpc.optimisers, ...)?
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"{__name__}.{name}":
                raise
        raise AttributeError(f"module 'jaxmpc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package, whose public names win over submodules of the same name: importing the
    module ``jaxmpc.closed_loop`` binds it on the package, and would hide the function
    ``jaxmpc.closed_loop`` (an eager ``from ... import`` rebinds the name afterwards; a lazy
    one has to refuse the binding)."""

    def __setattr__(self, name, value):
        if name in _MODULE_OF and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
