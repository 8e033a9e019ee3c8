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
    cstr_vector_field,
)
from jaxmpc.plants.chemostat import (
    CHEMOSTAT_INITIAL_STATES,
    chemostat,
    chemostat_vector_field,
)

__all__ = [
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
