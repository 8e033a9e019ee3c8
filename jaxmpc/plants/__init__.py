"""Example plants. Each is an instance of [`jaxmpc.plant.Plant`][jaxmpc.plant.Plant]; none is special-cased."""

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
    ChemostatParameters,
    chemostat,
    chemostat_family,
    chemostat_spec,
    chemostat_vector_field,
)
from jaxmpc.plants.van_de_vusse import (
    VDV_Y_STEADY_OPT,
    van_de_vusse,
    van_de_vusse_spec,
    van_de_vusse_vector_field,
)

#: Built-in plants by name (``[plant] name`` in a config): factories of a
#: [`PlantSpec`][jaxmpc.plant.PlantSpec], whose keyword arguments are ``[plant.options]``.
BUILTIN_PLANTS = {"cstr": cstr_spec, "chemostat": chemostat_spec,
                  "van_de_vusse": van_de_vusse_spec}

#: Plant families by name (``[study.family] kind``): ``(n_members, seed) -> {member name:
#: [plant.options] table}`` of the built-in plant of the same name.
PLANT_FAMILIES = {"chemostat": chemostat_family}

__all__ = [
    "BUILTIN_PLANTS",
    "PLANT_FAMILIES",
    "ChemostatParameters",
    "chemostat_family",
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
    "van_de_vusse",
    "van_de_vusse_spec",
    "van_de_vusse_vector_field",
    "VDV_Y_STEADY_OPT",
    "cstr_output",
    "cstr_vector_field",
]
