"""Box-constrained searches: Torczon (derivative-free), projected gradient, refinement, and the
sampling planners MPPI and CEM.

Importing the package registers the built-in solvers of [`Search`][jaxmpc.optimisers.search.Search].
"""

from jaxmpc.optimisers import cem, gradient, mppi, torczon  # noqa: F401  (register the built-in solvers)
from jaxmpc.optimisers.search import SOLVERS, Search, SearchResult, multistart, register_solver

__all__ = ["SOLVERS", "Search", "SearchResult", "multistart", "register_solver"]
