import os
import tempfile

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
# One XLA compilation cache for the run, shared with the processes the tests start (they
# inherit the environment): many tests build the same small programs afresh (a new
# controller, a new CLI process), and a cached executable is the same program, so the numbers
# do not change. Empty at the start of each run, as in CI.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="jaxmpc-tests-xla-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
jax.config.update("jax_numpy_rank_promotion", "allow")


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def headline(request):
    """``headline("text")`` records a measured figure of this test for the run's summary.
    The figure travels with the test's report (its ``user_properties``), so the summary
    gathers it on pytest-xdist's controller as in one process."""
    def record(text: str) -> None:
        request.node.user_properties.append(("headline", text))
    return record


def pytest_terminal_summary(terminalreporter):
    lines = [(report.nodeid.rpartition("::")[2], value)
             for outcome in ("passed", "failed")
             for report in terminalreporter.stats.get(outcome, [])
             if getattr(report, "when", None) == "call"
             for key, value in getattr(report, "user_properties", ()) if key == "headline"]
    if lines:
        terminalreporter.section("headline figures")
        for name, text in sorted(lines):
            terminalreporter.write_line(f"{name}: {text}")
