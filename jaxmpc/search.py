"""The searches in one namespace: a `Search` value (the solver by name, its budget)
and the registry of solvers, and each solver's pure ``init``/``step`` pieces, written for one
instance and ``vmap``-ed from outside.

    from jaxmpc.search import Search, torczon, projected_gradient
"""

from jaxmpc.optimisers import SOLVERS, Search, SearchResult, multistart, register_solver
from jaxmpc.optimisers.gradient import multistart_gradient, projected_gradient, refine
from jaxmpc.optimisers.mppi import MPPIState, mppi_init, mppi_search, mppi_step
from jaxmpc.optimisers.torczon import (
    TorczonResult,
    TorczonState,
    multistart_torczon,
    torczon,
    torczon_init,
    torczon_step,
)

__all__ = ["MPPIState", "SOLVERS", "Search", "SearchResult", "TorczonResult", "TorczonState",
           "mppi_init", "mppi_search", "mppi_step", "multistart", "multistart_gradient",
           "multistart_torczon", "projected_gradient", "refine", "register_solver", "torczon",
           "torczon_init", "torczon_step"]
