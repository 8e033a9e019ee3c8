"""Example plants. Each is an instance of :class:`jaxmpc.plant.Plant`; none is special-cased."""

from jaxmpc.plants.cstr import (
    CSTR_INITIAL_STATES,
    CSTR_TAU,
    CSTR_U_HI,
    CSTR_U_LO,
    CSTR_Y_PERIODIC_OPT,
    CSTR_Y_STEADY_OPT,
    bailey_cstr,
    cstr_output,
    cstr_spec,
    cstr_vector_field,
)
from jaxmpc.plants.chemostat import (
    CHEMOSTAT_INITIAL_STATES,
    chemostat,
    chemostat_spec,
    chemostat_vector_field,
)

#: Built-in plants by name (``[plant] name`` in a config): factories of a
#: :class:`~jaxmpc.plant.PlantSpec`, whose keyword arguments are ``[plant.options]``.
BUILTIN_PLANTS = {"cstr": cstr_spec, "chemostat": chemostat_spec}

__all__ = [
    "BUILTIN_PLANTS",
    "chemostat_spec",
    "cstr_spec",
    "CHEMOSTAT_INITIAL_STATES",
    "CSTR_INITIAL_STATES",
    "CSTR_TAU",
    "CSTR_U_HI",
    "CSTR_U_LO",
    "CSTR_Y_PERIODIC_OPT",
    "CSTR_Y_STEADY_OPT",
    "bailey_cstr",
    "chemostat",
    "chemostat_vector_field",
    "cstr_output",
    "cstr_vector_field",
]
